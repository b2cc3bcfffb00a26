"""What the SITL benchmarks (``bench_sitl.py``, ``bench_telemetry.py``) and ``check_flights.py`` share.

* :class:`BenchError`, and reading the programs' outputs: JSON summaries, the last true altitude;
* CPU accounting from ``/proc/<pid>/stat`` (:func:`proc_cpu_s`, :class:`ProcSample`, :func:`cpu_delta_s`);
* the code under test as a :class:`Tree`: this checkout, or a temporary git worktree of another
  revision (:func:`worktree`, :func:`trees`), whose programs are started from that tree (``cwd`` and
  ``PYTHONPATH``, so ``python -m sitl.cli`` imports its code), with a check that they take the options
  a benchmark gives them (:func:`check_options`);
* a warm-up flight per tree (:func:`warm_up`: numba's kernel cache);
* the side-by-side table of two trees measured alternately (:func:`print_side_by_side`).

``tools/`` is not a package: the tools put the repository root on ``sys.path`` and import this module
by name (the script's own folder is ``sys.path[0]``).
"""

from __future__ import annotations

import collections
import contextlib
import json
import math
import os
import re
import statistics
import subprocess
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import FrameType
from typing import Any

from sitl.supervisor import Child, ChildError, children, python_command

REPO = Path(__file__).resolve().parent.parent
HELP_TIMEOUT_S = 60.0  # interpreter start + imports of a program asked for its --help
WARM_UP_TIMEOUT_S = 180.0  # the warm-up flight, numba compiling the plant's kernels included
_CLK_TCK = os.sysconf("SC_CLK_TCK")


class BenchError(RuntimeError):
    """A run failed (timeout, early exit, missing output); the message says which and shows stderr."""


def on_sigterm(signum: int, frame: FrameType | None) -> None:  # noqa: ARG001 - signal handler signature
    """SIGTERM handler of the benchmarks: unwinds through every ``finally``, so the children are stopped."""
    raise SystemExit(128 + signum)


# --- the programs' outputs ------------------------------------------------------------------------


def read_json(path: Path, who: Child) -> dict[str, Any]:
    """The JSON object in ``path``, written by child ``who``."""
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise BenchError(f"{who.name}: no readable {path.name} ({exc})\n{who.tail()}") from exc
    if not isinstance(data, dict):
        raise BenchError(f"{who.name}: {path.name} is not a JSON object")
    return data


def last_truth_alt(flight_csv: Path) -> float:
    """``truth_z_enu_m`` of the last row of the autopilot's flight.csv (NaN if there is none)."""
    try:
        lines = flight_csv.read_text(encoding="utf-8").splitlines()
        header = lines[0].split(",")
        return float(lines[-1].split(",")[header.index("truth_z_enu_m")])
    except (OSError, IndexError, ValueError):
        return float("nan")


# --- /proc ------------------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class ProcSample:
    """One process in ``/proc/<pid>/stat``: parent, start time, CPU seconds of its own and of its reaped
    children (user + system; the kernel derives them from the precise per-task run time)."""

    ppid: int
    start_ticks: int
    own_s: float
    reaped_s: float


ProcTable = dict[int, ProcSample]


def proc_sample(pid: int) -> ProcSample | None:
    """``pid`` now (None once it is gone)."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text(encoding="ascii", errors="replace")
    except OSError:
        return None
    f = text.rpartition(")")[2].split()  # f[0] is field 3 (state); field n is f[n - 3]
    try:
        return ProcSample(
            ppid=int(f[1]),
            start_ticks=int(f[19]),
            own_s=(int(f[11]) + int(f[12])) / _CLK_TCK,  # utime, stime
            reaped_s=(int(f[13]) + int(f[14])) / _CLK_TCK,  # cutime, cstime
        )
    except (IndexError, ValueError):
        return None


def proc_cpu_s(pid: int) -> float | None:
    """User + system CPU seconds of ``pid`` itself (None once it is gone)."""
    sample = proc_sample(pid)
    return None if sample is None else sample.own_s


def proc_table() -> ProcTable:
    """Every process on the host, now."""
    table: ProcTable = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            sample = proc_sample(int(entry))
            if sample is not None:
                table[int(entry)] = sample
    return table


def descendants(table: ProcTable, root: int) -> set[int]:
    """``root`` and every process below it in ``table`` (empty if ``root`` is not there)."""
    kids: dict[int, list[int]] = collections.defaultdict(list)
    for pid, sample in table.items():
        kids[sample.ppid].append(pid)
    out: set[int] = set()
    todo = [root] if root in table else []
    while todo:
        pid = todo.pop()
        out.add(pid)
        todo.extend(kids.get(pid, ()))
    return out


def cpu_delta_s(t0: ProcTable, t1: ProcTable, pids: set[int]) -> float:
    """CPU seconds ``pids`` (as found in ``t1``) used between the two tables, reaped children included.

    A process absent from ``t0`` (or a reused pid, told by its start time) counts from zero. One that
    ended in between is counted through its parent's reaped-children time, less what it had used by
    ``t0`` (exact when its parent reaped it; a reparented orphan may be missed or misattributed, which
    only concerns processes that are not ours). What is taken off a parent is capped at the growth of
    its reaped-children time: a parent that ignores SIGCHLD never collects its children's time, and
    without the cap their part before ``t0`` would be taken off twice, down to a negative figure.
    """

    def same(pid: int) -> bool:
        a, b = t0.get(pid), t1.get(pid)
        return a is not None and b is not None and a.start_ticks == b.start_ticks

    total = 0.0
    for pid in pids:
        now = t1.get(pid)
        if now is None:
            continue
        then = t0[pid] if same(pid) else None
        total += now.own_s + now.reaped_s - (then.own_s + then.reaped_s if then is not None else 0.0)
    ended: dict[int, float] = {}  # per parent: the part before t0 of its children that ended since
    for pid, then in t0.items():
        if not same(pid) and then.ppid in pids and same(then.ppid):
            ended[then.ppid] = ended.get(then.ppid, 0.0) + then.own_s + then.reaped_s
    for ppid, before_s in ended.items():
        reaped_growth_s = t1[ppid].reaped_s - t0[ppid].reaped_s
        total -= min(before_s, max(0.0, reaped_growth_s))  # ended in the window: only the part after t0
    return total


# --- the code under test ----------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Tree:
    """A checkout whose plant and autopilot are measured.

    Attributes:
        label: ``"new"`` (this checkout) or ``"old"`` (``--against REF``).
        path: its root: the children's working directory and ``PYTHONPATH``.
        desc: what it is, for the report (revision and short hash).
    """

    label: str
    path: Path
    desc: str

    def env(self) -> dict[str, str]:
        """The environment of a child running this tree's code."""
        return dict(os.environ, PYTHONPATH=str(self.path))


def _git(path: Path, *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(["git", "-C", str(path), *args], capture_output=True, text=True, check=False)


def _short_head(path: Path) -> str:
    head = _git(path, "rev-parse", "--short", "HEAD").stdout.strip() or "?"
    dirty = _git(path, "status", "--porcelain", "--untracked-files=no").stdout.strip()
    return head + ("+changes" if dirty else "")


@contextlib.contextmanager
def worktree(ref: str, parent: Path) -> Iterator[Path]:
    """A temporary detached git worktree of revision ``ref`` in ``parent``, removed on the way out.

    Raises:
        BenchError: ``ref`` cannot be checked out.
    """
    path = parent / "checkout"
    added = _git(REPO, "worktree", "add", "--detach", str(path), ref)
    if added.returncode != 0:
        why = (added.stderr.strip().splitlines() or ["git worktree add failed"])[-1]
        raise BenchError(f"cannot check out {ref!r}: {why}")
    try:
        yield path
    finally:
        _git(REPO, "worktree", "remove", "--force", str(path))


@contextlib.contextmanager
def trees(against: str | None, parent: Path) -> Iterator[list[Tree]]:
    """This checkout, and with ``against`` a temporary worktree of that revision after it."""
    here = Tree("new", REPO, f"this tree {_short_head(REPO)}")
    if against is None:
        yield [here]
        return
    with worktree(against, parent) as path:
        yield [here, Tree("old", path, f"{against} {_short_head(path)}")]


def _program(cmd: Sequence[str]) -> tuple[str, ...]:
    """``-m module [subcommand]`` of a ``python -m`` command: what comes before its first option."""
    end = next((k for k, arg in enumerate(cmd) if arg.startswith("--")), len(cmd))
    return tuple(cmd[1:end])


def check_options(tree: Tree, commands: Iterable[Sequence[str]]) -> None:
    """Ask each program of ``commands`` in ``tree`` for its ``--help``; every option given must be there.

    Raises:
        BenchError: one line naming the tree, the program and the missing option.
    """
    helps: dict[tuple[str, ...], str] = {}
    for cmd in commands:
        program = _program(cmd)
        name = " ".join(program[1:])
        if program not in helps:
            with children() as kids:
                kid = Child(f"{name} --help", [cmd[0], *program, "--help"], cwd=tree.path, env=tree.env())
                kids.append(kid)
                try:
                    code = kid.exit_code(HELP_TIMEOUT_S)
                except ChildError:
                    code = -1
            if code != 0:
                last = kid.tail(1).strip() or f"exit status {code}"
                raise BenchError(f"{tree.desc}: `{name} --help` failed: {last}")
            helps[program] = "\n".join(text for _, label, text in kid.lines if label == "out")
        for opt in (arg.partition("=")[0] for arg in cmd if arg.startswith("--")):
            if not re.search(rf"(?<![\w-]){re.escape(opt)}(?![\w-])", helps[program]):
                raise BenchError(f"{tree.desc}: `{name}` has no option {opt}, which this benchmark gives it")


def warm_up(tree: Tree) -> None:
    """One short unmeasured lockstep flight with ``tree``'s programs.

    The plant's numba kernels are compiled on first use and cached next to their sources; in a fresh
    worktree (``--against``, or a new checkout) that happens inside the first measured window, which
    then shows a busy plant and a fraction of the speed. Afterwards every run loads the cache at start.

    Raises:
        BenchError: the flight failed.
    """
    env = tree.env()
    with children() as kids:
        plant_cmd = python_command(
            "sitl.cli", "plant", "--port", "0", "--speed-factor", "0", "--duration", "4"
        )
        plant = Child("warm-up plant", plant_cmd, cwd=tree.path, env=env)
        kids.append(plant)
        try:
            _, line = plant.wait_line(
                r"^plant listening on 127\.0\.0\.1:\d+$", WARM_UP_TIMEOUT_S, stream="out"
            )
            sim = line.rpartition(" ")[2]
            ap_cmd = python_command(
                "autopilot.cli", "--sim", sim, "--clock", "lockstep", "--duration", "2", "--no-mavlink",
                "--script", "0:0,0,5",
            )  # fmt: skip
            autopilot = Child("warm-up autopilot", ap_cmd, cwd=tree.path, env=env)
            kids.append(autopilot)
            code = autopilot.exit_code(WARM_UP_TIMEOUT_S)
        except ChildError as exc:
            raise BenchError(f"{tree.desc}: warm-up flight failed: {exc}") from None
        if code != 0:
            raise BenchError(f"{tree.desc}: warm-up autopilot exit status {code}\n{autopilot.tail()}")


# --- two trees side by side -------------------------------------------------------------------------


def ratio(new: float, old: float) -> float:
    """``new / old`` (NaN where it has no meaning)."""
    return new / old if old and math.isfinite(old) and math.isfinite(new) else float("nan")


@dataclass(frozen=True, slots=True)
class Column:
    """A figure shown for both trees: header, width, format (``f"{v:{width}{fmt}}"``), how to get it."""

    name: str
    width: int
    fmt: str
    get: Callable[[Any], float]


def print_side_by_side(
    label_width: int,
    rows: Sequence[tuple[str, dict[str, list[Any]]]],
    head: Column,
    others: Sequence[Column],
) -> None:
    """One line per row and pair: ``head`` of new and old with the ratio new/old, then ``others``.

    ``rows`` holds (label, {"new": [result per pair], "old": [...]}); with more than one pair each row
    ends with the medians (the ratio column then shows the median of the pairs' ratios).
    """

    def cells(col: Column, new: float, old: float) -> str:
        return f" {new:{col.width}{col.fmt}} {old:{col.width}{col.fmt}}"

    names, subs = f"{'':{label_width}s} {'':4s}", f"{'':{label_width}s} {'pair':>4s}"
    for col in (head, *others):
        span = 2 * col.width + 1 + (8 if col is head else 0)
        names += f" {col.name:^{span}s}"
        subs += f" {'new':>{col.width}s} {'old':>{col.width}s}" + (f" {'new/old':>7s}" if col is head else "")
    print(names.rstrip())
    print(subs)
    for label, by_tree in rows:
        news, olds = by_tree["new"], by_tree["old"]
        ratios = [ratio(head.get(n), head.get(o)) for n, o in zip(news, olds, strict=True)]
        for k, (new, old) in enumerate(zip(news, olds, strict=True)):
            line = f"{label:{label_width}s} {k + 1:4d}" + cells(head, head.get(new), head.get(old))
            line += f" {ratios[k]:7.2f}" + "".join(cells(c, c.get(new), c.get(old)) for c in others)
            print(line)
        if len(news) > 1:
            med = statistics.median
            line = f"{'  median':{label_width}s} {len(news):4d}"
            line += cells(head, med(head.get(n) for n in news), med(head.get(o) for o in olds))
            line += f" {med(ratios):7.2f}"
            line += "".join(
                cells(c, med(c.get(n) for n in news), med(c.get(o) for o in olds)) for c in others
            )
            print(line)


def tree_legend(tree_list: Sequence[Tree]) -> str:
    """``new = …, old = …`` for the report."""
    return ", ".join(f"{t.label} = {t.desc} ({t.path})" for t in tree_list)
