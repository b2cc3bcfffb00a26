"""Benchmark of the two-process SITL: lockstep closed-loop speed and real-time loop health.

Run: ``python tools/bench_sitl.py [--lockstep-seconds S] [--realtime-seconds D] [--frame x|+]
[--setups two-cpu-busy,one-cpu,one-cpu-asyncio,unpinned] [--json FILE] [--against REF [--pairs N]]``

Both figures come from real runs of the two console programs, ``python -m sitl.cli plant`` and
``python -m autopilot.cli``, talking UDP on 127.0.0.1, printed side by side with their targets.

**Lockstep speed** (plant ``--speed-factor 0`` with default sensor noise; autopilot ``--clock lockstep``
at 250 Hz on its estimator, script ``0:0,0,10``). Interpreter start-up and imports take seconds and must
not count, so the wall time of a run is taken *inside* the autopilot's life: from the moment its stderr
says ``simulator link …`` (logged just before its tasks start; the plant starts stepping on the first
HEARTBEAT that follows) to the moment it says ``exit (…)`` (logged when the run ends, before it writes
its logs). A reader thread stamps each line with ``time.monotonic()`` when it arrives through the pipe
(the programs' logging flushes every line). Simulated time over the same span is ``sim_time_s`` of the
autopilot's summary.json (first to last HIL_SENSOR). Two runs are made, a short one (10 s, or S/3 if
S < 30) and a long one (S s); the reported speed is the *marginal* one,
``(sim_long − sim_short) / (wall_long − wall_short)``, which also cancels whatever constant remains in
the window (UDP handshake, estimator start, first-call warm-up). Each single run's own ratio is shown too.

**Setups.** The lockstep figure is measured for several ways of running the same pair, side by side
(``--setups``; the first is the one held to the target): ``two-cpu-busy`` one CPU each with
``--busy-poll-us 2000`` (each process polls its socket instead of sleeping, so no wake-up latency, at
the price of two busy cores), what ``sitl run`` does in lockstep when two CPUs are idle, as on this
benchmark's otherwise idle machine; ``one-cpu`` both processes pinned to one CPU with the uvloop event
loop, what it does otherwise; ``one-cpu-asyncio`` the same on plain asyncio's loop; ``unpinned`` left
to the scheduler (cross-core wake-ups). ``autopilot.runtime`` explains the choice.

**Real time** (plant ``--speed-factor 1`` with ``--step-us`` = one control period; autopilot
``--clock wall --rate R`` for D simulated ≈ wall seconds, hovering at 10 m): tick lateness p50/p99/max and
overruns/stalls come from the autopilot's summary.json (``loop_health``), with the clock's final early
wake-up margin (``autopilot.clock.SpinMargin``). Rows: 250 and 500 Hz with the default parameters, and
250 Hz with ``LOOP_SPIN_US = 4000`` (a whole period: the loop never sleeps). The last row, the *timer
floor*, runs the same clock with the default settings in the benchmark's own process with no work at all,
to show what the machine's timers allow.

**CPU use** of each process is (user + system CPU seconds) / wall seconds over the same window as above,
read from ``/proc/<pid>/stat`` at the two marker lines (so start-up and log writing are excluded). Should
a process already be gone at the exit line, its whole-life ``os.wait4`` rusage is used instead and the
figure is flagged with ``*``. 1.00 = one core fully busy.

**Old code against new** (``--against REF``): the same runs are made, in the same host phases, with the
programs of a temporary git worktree of revision ``REF`` (``benchlib.worktree``): each lockstep run and
each real-time row runs here, then there, then here again (``--pairs N`` times, default 1), and the
tables show the two trees side by side with the ratio new/old per row and the host steal of every run
(``new`` = this checkout, ``old`` = ``REF``). Only the plant and the autopilot come from ``REF`` (their
``cwd`` and ``PYTHONPATH`` are its tree); this script, its setups and the interpreter are the same for
both. The options given to the two programs are first looked up in ``REF``'s ``--help``: a missing one
stops the benchmark with one line saying which. Before anything is measured, each tree flies one short
unmeasured lockstep flight (``benchlib.warm_up``): the plant's numba kernels are compiled on first use
and cached next to their sources, and a fresh worktree would otherwise compile them inside its first
measured window.

Children are run by ``sitl.supervisor``; ``benchlib.py`` has what this benchmark shares with
``bench_telemetry.py`` and ``check_flights.py``.

Every child is started with ``sys.executable`` from the root of its tree, bound to 127.0.0.1 (the plant
with ``--port 0``; its ``plant listening on HOST:PORT`` line is awaited, no fixed sleeps), every wait
has a timeout, and every child is terminated (SIGTERM, then SIGKILL) in ``finally``. The plant gets a
``--duration`` 2 s beyond the autopilot's as a backstop and is stopped with SIGTERM once the autopilot
has exited. The final true altitude (``truth_z_enu_m`` of the last flight.csv row) is shown as a sanity
check that the vehicle was hovering.
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import re
import signal
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

TOOLS = Path(__file__).resolve().parent
REPO = TOOLS.parent
sys.path[:0] = [str(REPO), str(TOOLS)]  # this checkout's packages; benchlib (also when loaded by path)

import benchlib  # noqa: E402 - after the path set-up
from benchlib import BenchError, Column, Tree, print_side_by_side, ratio, tree_legend  # noqa: E402

from autopilot import runtime  # noqa: E402
from sitl.supervisor import Child, ChildError, Mark, children, python_command  # noqa: E402

SCRIPT = "0:0,0,10"
START_MARK = "simulator link"  # autopilot stderr, just before its tasks start
END_MARK = "exit ("  # autopilot stderr: the run ended, before it writes its logs
STARTUP_TIMEOUT_S = 60.0  # interpreter start + imports of one process
STOP_TIMEOUT_S = 10.0  # SIGTERM → exit (the autopilot writes flight.csv on the way out)
LINE_TIMEOUT_S = 5.0  # an exited child's last lines still in the pipe
PLANT_MARGIN_S = 2.0  # the plant's --duration beyond the autopilot's
_CLK_TCK = os.sysconf("SC_CLK_TCK")


def proc_cpu_s(pid: int) -> float | None:
    """User + system CPU seconds of ``pid`` from ``/proc/<pid>/stat`` (None once it is gone)."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text(encoding="ascii", errors="replace")
    except OSError:
        return None
    fields = text.rpartition(")")[2].split()  # fields[0] is field 3 (state); utime/stime are 14/15
    return (int(fields[11]) + int(fields[12])) / _CLK_TCK


def _last_truth_alt(flight_csv: Path) -> float:
    try:
        lines = flight_csv.read_text(encoding="utf-8").splitlines()
        header = lines[0].split(",")
        return float(lines[-1].split(",")[header.index("truth_z_enu_m")])
    except (OSError, IndexError, ValueError):
        return float("nan")


def _read_json(path: Path, who: Child) -> dict[str, Any]:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise BenchError(f"{who.name}: no readable {path.name} ({exc})\n{who.tail()}") from exc
    if not isinstance(data, dict):
        raise BenchError(f"{who.name}: {path.name} is not a JSON object")
    return data


@dataclass(frozen=True, slots=True)
class RunResult:
    """One plant + autopilot run, measured over the autopilot's start→exit window."""

    mode: str
    rate_hz: int
    duration_s: float
    sim_s: float
    wall_s: float
    cpu_plant: float
    cpu_plant_whole_life: bool
    cpu_autopilot: float
    cpu_autopilot_whole_life: bool
    final_alt_m: float
    loop_health: dict[str, Any]
    plant: dict[str, Any]
    autopilot_exit_reason: str
    spin_margin_us: int | None = None
    steal_cores: float = 0.0  # hypervisor steal over the run, in cores (runtime.host_steal_s)

    @property
    def speed_x(self) -> float:
        """Simulated seconds per wall second of this run alone."""
        return self.sim_s / self.wall_s if self.wall_s > 0 else float("nan")

    def as_json(self) -> dict[str, Any]:
        """The fields and the speed."""
        return asdict(self) | {"speed_x": self.speed_x}


@dataclass(frozen=True, slots=True)
class Marginal:
    """The short and the long lockstep run of one setup: their marginal speed."""

    short: RunResult
    long: RunResult

    @property
    def d_sim_s(self) -> float:
        """Simulated seconds the long run has beyond the short one."""
        return self.long.sim_s - self.short.sim_s

    @property
    def d_wall_s(self) -> float:
        """Wall seconds the long run has beyond the short one."""
        return self.long.wall_s - self.short.wall_s

    @property
    def speed_x(self) -> float:
        """Δsim / Δwall."""
        return self.d_sim_s / self.d_wall_s if self.d_wall_s > 0 else float("nan")

    @property
    def step_us(self) -> float:
        """Marginal wall µs per 4 ms step."""
        return self.d_wall_s / self.d_sim_s * 4000.0 if self.d_sim_s > 0 else float("nan")


@dataclass(frozen=True, slots=True)
class Setup:
    """How a pair is run: CPUs, event loop, busy polling (see ``autopilot.runtime``), parameters."""

    label: str
    plant_cpu: int | None
    autopilot_cpu: int | None
    event_loop: str
    busy_poll_us: int = 0
    params_toml: str = ""  # parameter values given to the autopilot (``--params``)

    def args(self, who: str) -> list[str]:
        """Command-line options of ``who`` ("plant" or "autopilot") for this setup."""
        cpu = self.plant_cpu if who == "plant" else self.autopilot_cpu
        out = ["--event-loop", self.event_loop, "--busy-poll-us", str(self.busy_poll_us)]
        return out + (["--cpu", str(cpu)] if cpu is not None else [])


def lockstep_setups() -> dict[str, Setup]:
    """The lockstep setups the benchmark knows, in ``sitl run``'s order of preference: on two idle CPUs
    it busy-polls (``two-cpu-busy``), otherwise both share one CPU (``one-cpu``)."""
    one = runtime.lockstep_cpu()
    busy = runtime.busy_pair_cpus()
    setups: dict[str, Setup] = {}
    if busy is not None:
        setups["two-cpu-busy"] = Setup(
            f"CPUs {busy[0]}/{busy[1]}, busy-poll [sitl run, 2 idle CPUs]",
            busy[0],
            busy[1],
            "uvloop",
            runtime.BUSY_POLL_US,
        )
    setups["one-cpu"] = Setup(f"one CPU ({one}) [sitl run, CPUs not idle]", one, one, "uvloop")
    setups["one-cpu-asyncio"] = Setup(f"one CPU ({one}), asyncio loop", one, one, "asyncio")
    setups["unpinned"] = Setup("unpinned, uvloop", None, None, "uvloop")
    return setups


def realtime_setups() -> list[tuple[int, Setup]]:
    """The real-time rows (rate, setup): default clock at 250 and 500 Hz, and 250 Hz with a margin of a
    whole period (never sleeps); unpinned, on the default event loop."""
    loop = runtime.DEFAULT_EVENT_LOOP
    return [
        (250, Setup("250 Hz, default (adaptive spin)", None, None, loop)),
        (500, Setup("500 Hz, default (adaptive spin)", None, None, loop)),
        (250, Setup("250 Hz, LOOP_SPIN_US=4000 (no sleep)", None, None, loop, 0, "LOOP_SPIN_US = 4000\n")),
    ]


def plant_command(
    frame: str, duration_s: float, *, realtime: bool, rate_hz: int, summary_json: Path, setup: Setup
) -> list[str]:
    """``python -m sitl.cli plant …`` of one run (lockstep steps are 4 ms; real time one period)."""
    step_us = round(1e6 / rate_hz) if realtime else 4000
    return python_command(
        "sitl.cli", "plant", "--frame", frame, "--port", "0", "--speed-factor", "1" if realtime else "0",
        "--step-us", str(step_us), "--duration", f"{duration_s + PLANT_MARGIN_S:g}",
        "--summary-json", str(summary_json), *setup.args("plant"),
    )  # fmt: skip


def autopilot_command(
    frame: str, endpoint: str, duration_s: float, *, realtime: bool, rate_hz: int, log_dir: Path, setup: Setup
) -> list[str]:
    """``python -m autopilot.cli …`` of one run (``--params`` when the setup has parameter values)."""
    params = ["--params", str(log_dir / "params.toml")] if setup.params_toml else []
    return python_command(
        "autopilot.cli", "--frame", frame, "--sim", endpoint, "--script", SCRIPT,
        "--clock", "wall" if realtime else "lockstep", "--rate", str(rate_hz),
        "--duration", f"{duration_s:g}", "--log-dir", str(log_dir), *setup.args("autopilot"), *params,
    )  # fmt: skip


def run_pair(
    tree: Tree,
    frame: str,
    duration_s: float,
    *,
    realtime: bool,
    rate_hz: int,
    workdir: Path,
    setup: Setup,
) -> RunResult:
    """Start the plant, then the autopilot, of ``tree``; wait for the autopilot's exit; return the
    measured figures."""
    tag = f"{tree.label}-{'rt' if realtime else 'ls'}-{rate_hz}-{duration_s:g}-{os.urandom(3).hex()}"
    log_dir = workdir / tag
    log_dir.mkdir(parents=True, exist_ok=True)
    plant_json = log_dir / "plant.json"
    if setup.params_toml:
        (log_dir / "params.toml").write_text(setup.params_toml, encoding="utf-8")
    plant_cmd = plant_command(
        frame, duration_s, realtime=realtime, rate_hz=rate_hz, summary_json=plant_json, setup=setup
    )
    flight_timeout_s = 30.0 + (1.5 * duration_s if realtime else 3.0 * duration_s)
    steal0, t0 = runtime.host_steal_s(), time.monotonic()
    with children() as kids:
        plant = Child("plant", plant_cmd, cwd=tree.path, env=tree.env())
        kids.append(plant)
        try:  # a pattern matching anything: the first line on stdout
            _, first = plant.wait_line("", STARTUP_TIMEOUT_S, stream="out")
        except ChildError:
            raise BenchError(
                f"plant: no 'listening' line within {STARTUP_TIMEOUT_S:g} s\n{plant.tail()}"
            ) from None
        if not first.startswith("plant listening on "):
            plant.wait(STOP_TIMEOUT_S)
            raise BenchError(f"plant: unexpected first line {first!r}\n{plant.tail()}")
        endpoint = first.removeprefix("plant listening on ").strip()
        if not endpoint.startswith("127.0.0.1:"):
            raise BenchError(f"plant bound {endpoint}, not 127.0.0.1")
        ap_cmd = autopilot_command(
            frame, endpoint, duration_s, realtime=realtime, rate_hz=rate_hz, log_dir=log_dir, setup=setup
        )
        pids: dict[str, int] = {"plant": plant.pid}

        def probe() -> dict[str, float | None]:  # in the reader thread, as the line arrives
            return {name: proc_cpu_s(pid) for name, pid in pids.items()}

        start, end = Mark(re.escape(START_MARK), sample=probe), Mark(re.escape(END_MARK), sample=probe)
        autopilot = Child("autopilot", ap_cmd, cwd=tree.path, env=tree.env(), marks=(start, end))
        pids["autopilot"] = autopilot.pid
        kids.append(autopilot)
        if not autopilot.wait(STARTUP_TIMEOUT_S + flight_timeout_s):
            raise BenchError(
                f"autopilot still running after {STARTUP_TIMEOUT_S + flight_timeout_s:g} s\n"
                f"{autopilot.tail()}\n{plant.tail()}"
            )
        with_marks = True
        try:  # the lines may still be in the pipe
            autopilot.wait_mark(start, LINE_TIMEOUT_S)
            autopilot.wait_mark(end, LINE_TIMEOUT_S)
        except ChildError:
            with_marks = False
        if autopilot.returncode != 0 or not with_marks:
            raise BenchError(
                f"autopilot exited with status {autopilot.returncode} "
                f"(start line seen: {start.seen.is_set()}, exit line seen: {end.seen.is_set()})\n"
                f"{autopilot.tail()}\n{plant.tail()}"
            )
        summary = _read_json(log_dir / "summary.json", autopilot)
        plant.terminate()
        if not plant.wait(STOP_TIMEOUT_S):
            raise BenchError(f"plant ignored SIGTERM for {STOP_TIMEOUT_S:g} s\n{plant.tail()}")
        plant_summary = _read_json(plant_json, plant)
    steal_cores = (runtime.host_steal_s() - steal0) / max(1e-9, time.monotonic() - t0)
    wall_s = end.t_s - start.t_s

    def cpu(kid: Child) -> tuple[float, bool]:
        c0, c1 = start.sampled.get(kid.name), end.sampled.get(kid.name)
        if c0 is not None and c1 is not None:
            return (c1 - c0) / wall_s, False
        life = (kid.t_exit_s or 0.0) - kid.t_spawn_s
        return (kid.rusage_cpu_s or 0.0) / life if life > 0 else float("nan"), True

    cpu_plant, plant_whole_life = cpu(plant)
    cpu_ap, ap_whole_life = cpu(autopilot)
    exit_reason = str(summary.get("exit_reason", "?"))
    if exit_reason != "duration reached":
        raise BenchError(f"autopilot exit reason {exit_reason!r}\n{autopilot.tail()}")
    return RunResult(
        mode="realtime" if realtime else "lockstep",
        rate_hz=rate_hz,
        duration_s=duration_s,
        sim_s=float(summary["sim_time_s"]),
        wall_s=wall_s,
        cpu_plant=cpu_plant,
        cpu_plant_whole_life=plant_whole_life,
        cpu_autopilot=cpu_ap,
        cpu_autopilot_whole_life=ap_whole_life,
        final_alt_m=_last_truth_alt(log_dir / "flight.csv"),
        loop_health=dict(summary["loop_health"]),
        plant=plant_summary,
        autopilot_exit_reason=exit_reason,
        spin_margin_us=summary.get("spin_margin_us"),
        steal_cores=steal_cores,
    )


def timer_floor(rate_hz: int, seconds: float) -> tuple[dict[str, Any], float, int]:
    """The same WallClock with the default spin settings, in this process, with no work per tick.

    Shows what this machine's timers allow before any flight code runs: (loop health, CPU, final margin).
    """
    from autopilot.app import loop_wall_clock  # noqa: PLC0415 - only for this measurement
    from autopilot.health import LoopHealth  # noqa: PLC0415
    from autopilot.params import ParamStore  # noqa: PLC0415

    period_us = round(1e6 / rate_hz)

    async def loop() -> tuple[dict[str, Any], float, int]:
        clock = loop_wall_clock(ParamStore(), period_us)
        health = LoopHealth(period_us)
        try:
            cpu0, t0 = time.process_time(), time.monotonic()
            next_us = clock.now_us() + period_us
            for _ in range(round(seconds * rate_hz)):
                await clock.sleep_until(next_us)
                health.record(next_us, clock.now_us())
                next_us += period_us
            cpu = (time.process_time() - cpu0) / (time.monotonic() - t0)
            return asdict(health.report()), cpu, clock.spin.margin_us
        finally:
            clock.close()

    # this process holds the objects of every earlier run: no cyclic collection during the measurement
    # (the autopilot freezes its start-up objects for the same reason, runtime.tune_gc)
    gc.collect()
    gc.disable()
    try:
        return runtime.run(loop())
    finally:
        gc.enable()


TARGET_LOCKSTEP_X = 25.0  # simulated seconds per wall second
TARGET_P99_US_250 = 300.0  # tick lateness p99 at 250 Hz in real time

Floor = tuple[dict[str, Any], float, int]  # timer floor: loop health, CPU, final margin


def _cpus(r: RunResult) -> str:
    """The two CPU columns (plant, autopilot); ``*`` marks a whole-life figure."""
    plant = f"{r.cpu_plant:.2f}{'*' if r.cpu_plant_whole_life else ' '}"
    ap = f"{r.cpu_autopilot:.2f}{'*' if r.cpu_autopilot_whole_life else ' '}"
    return f"{plant:>10s} {ap:>8s}"


def per_step_us(r: RunResult) -> dict[str, float]:
    """Wall and CPU µs per control tick of a lockstep run (one tick = one plant step)."""
    ticks = max(1, int(r.loop_health["ticks"]))
    wall = r.wall_s / ticks * 1e6
    plant, ap = r.cpu_plant * wall, r.cpu_autopilot * wall
    return {"wall": wall, "plant_cpu": plant, "autopilot_cpu": ap}


def _lockstep_title(short_s: float, long_s: float) -> None:
    print()
    print(
        "lockstep closed loop: plant speed factor 0, autopilot lockstep 250 Hz, estimator, noise, flight log"
    )
    print(f"(marginal speed = Δsim / Δwall between the {short_s:g} s and {long_s:g} s runs of each setup)")


def _floor_line(floor: Floor) -> str:
    fh, floor_cpu, floor_margin = floor
    return (
        f"{'timer floor: clock only, no work, 250 Hz':38s} {fh['ticks']:6d} {fh['late_p50_us']:7.0f} "
        f"{fh['late_p99_us']:7.0f} {fh['late_max_us']:8.0f} {fh['overruns']:8d} {fh['stalls']:6d} "
        f"{'':>10s} {floor_cpu:8.2f} {floor_margin:7d}"
    )


def _footer(runs: Sequence[RunResult]) -> None:
    print("margin = how early the loop woke before a tick at the end of the run [µs] (autopilot.clock)")
    if any(r.cpu_autopilot_whole_life or r.cpu_plant_whole_life for r in runs):
        print("* process gone before its exit line was read: whole-life CPU (incl. start-up) shown")
    print("CPU = (user + sys CPU s) / wall s over the autopilot's start→exit window; 1.00 = one core")
    print(
        "steal = CPU the hypervisor gave to other guests while this one wanted to run, in cores "
        "(/proc/stat, over the whole run); above 0.05 the figures measure the host as much as this code"
    )
    print(f"load average at the end: {os.getloadavg()[0]:.2f}")


def print_report(
    setups: dict[str, Setup],
    by_setup: dict[str, Marginal],
    rt: Sequence[tuple[Setup, RunResult]],
    floor: Floor,
    rt_s: float,
) -> None:
    """One tree: each lockstep setup's marginal speed, each real-time row, the targets."""
    chosen = list(by_setup)
    head_name = chosen[0]
    head = by_setup[head_name]
    _lockstep_title(head.short.duration_s, head.long.duration_s)
    print(
        f"{'setup':52s} {'sim/wall':>9s} {'wall µs/step':>13s} "
        f"{'CPU plant':>10s} {'CPU ap':>8s} {'steal':>6s} {'alt m':>6s}"
    )
    for name in chosen:
        m = by_setup[name]
        mark = "  ← held to the target" if name == head_name else ""
        print(
            f"{setups[name].label:52s} {m.speed_x:8.2f}× {m.step_us:13.0f} {_cpus(m.long)} "
            f"{m.long.steal_cores:6.2f} {m.long.final_alt_m:6.2f}{mark}"
        )
    speed = head.speed_x
    verdict = "meets" if speed >= TARGET_LOCKSTEP_X else "MISSES"
    print(
        f"target ≥ {TARGET_LOCKSTEP_X:g}× ({4000 / TARGET_LOCKSTEP_X:.0f} µs per 4 ms step), "
        f"{setups[head_name].label}: {speed:.2f}×, ratio {speed / TARGET_LOCKSTEP_X:.2f}  {verdict}"
    )
    best = max(chosen, key=lambda name: by_setup[name].speed_x)
    if best != head_name:
        b_speed = by_setup[best].speed_x
        b_verdict = "meets" if b_speed >= TARGET_LOCKSTEP_X else "MISSES"
        print(
            f"fastest setup, {setups[best].label}: {b_speed:.2f}×, "
            f"ratio {b_speed / TARGET_LOCKSTEP_X:.2f}  {b_verdict}"
        )
    per_step = per_step_us(head.long)
    print(
        f"per 4 ms step ({setups[head_name].label}, {head.long.duration_s:g} s run): "
        f"wall {per_step['wall']:.0f} µs, CPU plant {per_step['plant_cpu']:.0f} "
        f"+ autopilot {per_step['autopilot_cpu']:.0f} µs"
    )
    print()
    print(f"real time: plant speed factor 1, autopilot wall clock (timerfd), hover {rt_s:g} s")
    print(
        f"{'case':38s} {'ticks':>6s} {'p50 µs':>7s} {'p99 µs':>7s} {'max µs':>8s} {'overruns':>8s} "
        f"{'stalls':>6s} {'CPU plant':>10s} {'CPU ap':>8s} {'margin':>7s} {'steal':>6s} {'alt m':>6s}  target"
    )
    for case, r in rt:
        h = r.loop_health
        margin = "?" if r.spin_margin_us is None else f"{r.spin_margin_us}"
        line = (
            f"{case.label:38s} {h['ticks']:6d} {h['late_p50_us']:7.0f} {h['late_p99_us']:7.0f} "
            f"{h['late_max_us']:8.0f} {h['overruns']:8d} {h['stalls']:6d} "
            f"{_cpus(r)} {margin:>7s} {r.steal_cores:6.2f} "
            f"{r.final_alt_m:6.2f}"
        )
        if r.rate_hz == 250:
            ok = "meets" if h["late_p99_us"] <= TARGET_P99_US_250 else "MISSES"
            line += (
                f"  p99 ≤ {TARGET_P99_US_250:g} µs, ratio {h['late_p99_us'] / TARGET_P99_US_250:.2f}  {ok}"
            )
        print(line)
    print(_floor_line(floor))
    _footer([*(m for m in (head.short, head.long)), *(r for _, r in rt)])


def report_json(
    setups: dict[str, Setup],
    by_setup: dict[str, Marginal],
    rt: Sequence[tuple[Setup, RunResult]],
    floor: Floor,
) -> dict[str, Any]:
    """The JSON of one tree (``print_report``'s figures and every run)."""
    head_name = next(iter(by_setup))
    head = by_setup[head_name]
    return {
        "lockstep": {
            "setup": head_name,
            "setups": {
                name: {
                    "label": setups[name].label,
                    "runs": [m.short.as_json(), m.long.as_json()],
                    "marginal_speed_x": m.speed_x,
                }
                for name, m in by_setup.items()
            },
            "runs": [head.short.as_json(), head.long.as_json()],
            "marginal_sim_s": head.d_sim_s,
            "marginal_wall_s": head.d_wall_s,
            "speed_x": head.speed_x,
            "target_x": TARGET_LOCKSTEP_X,
            "ratio": head.speed_x / TARGET_LOCKSTEP_X,
            "meets_target": head.speed_x >= TARGET_LOCKSTEP_X,
            "per_step_us_long_run": per_step_us(head.long),
        },
        "timer_floor_250hz": {"loop_health": floor[0], "cpu": floor[1], "margin_us": floor[2]},
        "realtime": {
            case.label: r.as_json()
            | (
                {
                    "target_p99_us": TARGET_P99_US_250,
                    "ratio": r.loop_health["late_p99_us"] / TARGET_P99_US_250,
                    "meets_target": r.loop_health["late_p99_us"] <= TARGET_P99_US_250,
                }
                if r.rate_hz == 250
                else {}
            )
            for case, r in rt
        },
    }


# --- two trees --------------------------------------------------------------------------------------

Pairs = dict[str, list[Any]]  # "new"/"old" → one result per pair


def _late(key: str) -> Any:
    return lambda r: float(r.loop_health[key])


def print_comparison(
    tree_list: Sequence[Tree],
    setups: dict[str, Setup],
    lockstep: dict[str, Pairs],
    rt: Sequence[tuple[Setup, Pairs]],
    floor: Floor,
    short_s: float,
    long_s: float,
    rt_s: float,
) -> None:
    """Two trees measured alternately: per row and pair, new beside old and their ratio."""
    print()
    print(tree_legend(tree_list))
    _lockstep_title(short_s, long_s)
    print_side_by_side(
        44,
        [(setups[name].label, pairs) for name, pairs in lockstep.items()],
        Column("sim/wall", 6, ".2f", lambda m: m.speed_x),
        [
            Column("µs/step", 5, ".0f", lambda m: m.step_us),
            Column("CPU ap", 5, ".2f", lambda m: m.long.cpu_autopilot),
            Column("CPU plant", 5, ".2f", lambda m: m.long.cpu_plant),
            Column("steal short", 5, ".2f", lambda m: m.short.steal_cores),
            Column("steal long", 5, ".2f", lambda m: m.long.steal_cores),
        ],
    )
    print("new/old > 1: the new tree steps faster")
    print()
    print(f"real time: plant speed factor 1, autopilot wall clock (timerfd), hover {rt_s:g} s")
    print_side_by_side(
        38,
        [(case.label, pairs) for case, pairs in rt],
        Column("p99 µs", 6, ".0f", _late("late_p99_us")),
        [
            Column("p50 µs", 5, ".0f", _late("late_p50_us")),
            Column("max µs", 6, ".0f", _late("late_max_us")),
            Column("CPU ap", 5, ".2f", lambda r: r.cpu_autopilot),
            Column("steal", 5, ".2f", lambda r: r.steal_cores),
        ],
    )
    print("new/old < 1: the new tree's loop is less late")
    fh, floor_cpu, floor_margin = floor
    print(
        f"timer floor (this process, clock only, no work, 250 Hz): p50 {fh['late_p50_us']:.0f} µs, "
        f"p99 {fh['late_p99_us']:.0f} µs, max {fh['late_max_us']:.0f} µs, CPU {floor_cpu:.2f}, "
        f"margin {floor_margin} µs"
    )
    runs = [r for pairs in lockstep.values() for ms in pairs.values() for m in ms for r in (m.short, m.long)]
    runs += [r for _, pairs in rt for rs in pairs.values() for r in rs]
    _footer(runs)


def comparison_json(
    tree_list: Sequence[Tree],
    setups: dict[str, Setup],
    lockstep: dict[str, Pairs],
    rt: Sequence[tuple[Setup, Pairs]],
    floor: Floor,
) -> dict[str, Any]:
    """The JSON of two trees: every run of every pair, with the ratios new/old."""

    def marginal(m: Marginal) -> dict[str, Any]:
        return {"runs": [m.short.as_json(), m.long.as_json()], "marginal_speed_x": m.speed_x}

    return {
        "trees": {t.label: {"desc": t.desc, "path": str(t.path)} for t in tree_list},
        "lockstep": {
            name: {
                "label": setups[name].label,
                "pairs": [
                    {"new": marginal(n), "old": marginal(o), "ratio_speed": ratio(n.speed_x, o.speed_x)}
                    for n, o in zip(pairs["new"], pairs["old"], strict=True)
                ],
            }
            for name, pairs in lockstep.items()
        },
        "realtime": {
            case.label: {
                "pairs": [
                    {
                        "new": n.as_json(),
                        "old": o.as_json(),
                        "ratio_p99": ratio(n.loop_health["late_p99_us"], o.loop_health["late_p99_us"]),
                    }
                    for n, o in zip(pairs["new"], pairs["old"], strict=True)
                ]
            }
            for case, pairs in rt
        },
        "timer_floor_250hz": {"loop_health": floor[0], "cpu": floor[1], "margin_us": floor[2]},
    }


def _check_against(tree: Tree, frame: str, work: Path, setups: list[Setup]) -> None:
    """Fail at once, in one line, if a program of ``tree`` lacks an option the runs give it."""
    cmds: list[list[str]] = []
    for setup in setups:
        for rt in (False, True):
            js = work / "plant.json"
            cmds.append(plant_command(frame, 1.0, realtime=rt, rate_hz=250, summary_json=js, setup=setup))
            cmds.append(
                autopilot_command(
                    frame, "127.0.0.1:9", 1.0, realtime=rt, rate_hz=250, log_dir=work, setup=setup
                )
            )
    benchlib.check_options(tree, cmds)


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark, print the table, optionally write JSON."""
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument(
        "--lockstep-seconds", type=float, default=60.0, help="simulated s of the long lockstep run (60)"
    )
    ap.add_argument(
        "--realtime-seconds", type=float, default=20.0, help="wall s of each real-time run (default 20)"
    )
    ap.add_argument("--frame", choices=["x", "+"], default="x")
    ap.add_argument("--json", type=Path, help="also write the figures to this JSON file")
    known = lockstep_setups()
    ap.add_argument(
        "--setups",
        default=",".join(known),
        help=f"comma-separated lockstep setups; the first is held to the target (default {','.join(known)})",
    )
    ap.add_argument("--against", metavar="REF", help="also run git revision REF, alternately, side by side")
    ap.add_argument("--pairs", type=int, default=1, help="with --against: new/old pairs per row (default 1)")
    args = ap.parse_args(argv)
    chosen = [name.strip() for name in args.setups.split(",") if name.strip()]
    unknown = [name for name in chosen if name not in known]
    if unknown or not chosen:
        ap.error(f"unknown setup(s) {', '.join(unknown) or '(none)'}; known: {', '.join(known)}")
    if not args.lockstep_seconds > 0 or not args.realtime_seconds > 0:
        ap.error("durations must be > 0")
    if args.pairs < 1 or (args.pairs != 1 and args.against is None):
        ap.error("--pairs N needs --against and N >= 1")
    signal.signal(signal.SIGTERM, benchlib.on_sigterm)
    long_s = float(args.lockstep_seconds)
    short_s = min(10.0, long_s / 3.0)
    rt_s = float(args.realtime_seconds)
    version = sys.version.split()[0]
    print(
        f"SITL benchmark, frame {args.frame}, python {version}, {os.cpu_count()} CPUs, "
        f"load {os.getloadavg()[0]:.2f}",
        flush=True,
    )
    rt_setups = realtime_setups()
    lockstep: dict[str, dict[str, list[Marginal]]] = {}
    rt: list[tuple[Setup, dict[str, list[RunResult]]]] = []
    try:
        with (
            tempfile.TemporaryDirectory(prefix="bench_sitl-") as tmp,
            benchlib.trees(args.against, Path(tmp)) as trees,
        ):
            work = Path(tmp)
            comparing = len(trees) > 1
            if comparing:
                _check_against(
                    trees[1], args.frame, work, [known[n] for n in chosen] + [s for _, s in rt_setups]
                )
                print(benchlib.tree_legend(trees), flush=True)
            for tree in trees:
                benchlib.warm_up(tree)
            for name in chosen:  # per pair: short here, short there, long here, long there
                lockstep[name] = {t.label: [] for t in trees}
                for _ in range(args.pairs):
                    runs: dict[str, list[RunResult]] = {t.label: [] for t in trees}
                    for d in (short_s, long_s):
                        for tree in trees:
                            res = run_pair(
                                tree,
                                args.frame,
                                d,
                                realtime=False,
                                rate_hz=250,
                                workdir=work,
                                setup=known[name],
                            )
                            runs[tree.label].append(res)
                    for label, (short, long) in runs.items():
                        lockstep[name][label].append(Marginal(short, long))
                if comparing:
                    print(f"  lockstep {name} done", flush=True)
            for rate_hz, setup in rt_setups:
                pairs: dict[str, list[RunResult]] = {t.label: [] for t in trees}
                for _ in range(args.pairs):
                    for tree in trees:
                        res = run_pair(
                            tree, args.frame, rt_s, realtime=True, rate_hz=rate_hz, workdir=work, setup=setup
                        )
                        pairs[tree.label].append(res)
                rt.append((setup, pairs))
                if comparing:
                    print(f"  {setup.label} done", flush=True)
            floor = timer_floor(250, rt_s)
    except (BenchError, ChildError) as exc:
        print(f"bench_sitl: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("bench_sitl: interrupted (children stopped)", file=sys.stderr)
        return 130
    meta = {"python": version, "cpus": os.cpu_count(), "frame": args.frame}
    if comparing:
        print_comparison(trees, known, lockstep, rt, floor, short_s, long_s, rt_s)
        data = comparison_json(trees, known, lockstep, rt, floor)
    else:
        by_setup = {name: pairs["new"][0] for name, pairs in lockstep.items()}
        single = [(setup, pairs["new"][0]) for setup, pairs in rt]
        print_report(known, by_setup, single, floor, rt_s)
        data = report_json(known, by_setup, single, floor)
    if args.json is not None:
        args.json.write_text(json.dumps(meta | data, indent=2) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
