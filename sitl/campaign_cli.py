"""``sitl campaign FILE...``: every case of the scenario files, on a local process pool or a Ray cluster.

Each case flies in lockstep at full speed (:func:`sitl.campaign.run_case`), over UDP with the real
processes (``--transport udp``, the default) or in one process on the same flight core
(``--transport inprocess``, for throughput). Local: ``--jobs`` cases at a time (default: the CPUs this
process may use; a UDP lockstep pair keeps about one CPU busy, an in-process case exactly one). With
``--ray auto|ADDRESS`` the cases are Ray tasks of one CPU each on that cluster (``pip install
'pyquad-autopilot[ray]'``). Into ``--out`` go ``results.jsonl`` (a line per case, as each ends),
``junit.xml``, ``summary.txt`` and, in each failed case's folder, ``flight.png``. Progress is a rich
progress bar on a terminal and a plain line per case otherwise. Exit 1 when any case failed its
criteria or could not fly, 2 for bad files or options.
"""

from __future__ import annotations

import argparse
import concurrent.futures
import os
import socket
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from sitl.campaign import TRANSPORTS, run_case
from sitl.campaign_report import CaseResult, json_line, junit_xml, summary_table
from sitl.scenario import Scenario, ScenarioError, load

PLOT_NAME = "flight.png"


def add_arguments(ap: argparse.ArgumentParser) -> None:
    """Options of ``sitl campaign``."""
    ap.add_argument("files", nargs="+", type=Path, metavar="FILE", help="scenario files (TOML)")
    ap.add_argument("--jobs", type=int, help="cases at once on this machine (default: the CPUs available)")
    ap.add_argument(
        "--transport", choices=TRANSPORTS, default="udp",
        help="udp: the plant and autopilot processes (default); inprocess: both in one process",
    )  # fmt: skip
    ap.add_argument("--ray", metavar="auto|ADDRESS", help="run the cases as tasks on this Ray cluster")
    ap.add_argument(
        "--out", type=Path, help="folder for results, JUnit XML and logs (default logs/campaign-<pid>)"
    )


def fly_case(case: Scenario, log_dir: Path, transport: str) -> CaseResult:
    """One case, and the plot of its flight when it failed (what every worker runs)."""
    result = run_case(case, log_dir, transport)
    if not result.passed and (log_dir / "flight.csv").exists():
        try:
            from sitl.flight_plot import plot  # noqa: PLC0415 - matplotlib only for failed cases

            plot(log_dir, log_dir / PLOT_NAME)
        except Exception as exc:  # a plot that cannot be drawn must not lose the case's result
            (log_dir / "plot-error.txt").write_text(f"{type(exc).__name__}: {exc}\n", encoding="utf-8")
    return result


def run_campaign(args: argparse.Namespace) -> int:
    """Run the campaign ``args`` describe; the exit status."""
    try:
        cases = [case for path in args.files for case in load(path)]
    except ScenarioError as exc:
        print(f"sitl campaign: error: {exc}", file=sys.stderr)
        return 2
    jobs = args.jobs if args.jobs is not None else len(os.sched_getaffinity(0))
    if jobs < 1:
        print("sitl campaign: error: --jobs must be >= 1", file=sys.stderr)
        return 2
    out: Path = args.out if args.out is not None else Path("logs") / f"campaign-{os.getpid()}"
    runner: Callable[[list[tuple[Scenario, Path]]], Iterator[CaseResult]]
    if args.ray is not None:
        try:
            runner, where = _ray_runner(args.ray, args.transport)
        except (ImportError, ConnectionError, RuntimeError, ValueError) as exc:
            print(f"sitl campaign: error: --ray {args.ray}: {exc}", file=sys.stderr)
            return 2
    else:
        runner, where = _pool_runner(jobs, args.transport), f"{jobs} at a time"
    out.mkdir(parents=True, exist_ok=True)
    print(
        f"campaign: {len(cases)} cases from {len(args.files)} files over {args.transport}, {where}, in {out}",
        flush=True,
    )
    started = time.monotonic()
    results = _collect(cases, out, runner)
    wall_s = time.monotonic() - started
    (out / "junit.xml").write_text(junit_xml(results), encoding="utf-8")
    with (out / "summary.txt").open("w", encoding="utf-8") as f:
        summary_table(results, f)
    summary_table(results, sys.stdout)
    for r in results:
        if not r.passed and r.log_dir is not None and (r.log_dir / PLOT_NAME).exists():
            print(f"plot of {r.title}: {r.log_dir / PLOT_NAME}")
    sim_s = sum(r.sim_s for r in results)
    rate = sim_s / wall_s if wall_s > 0 else 0.0
    print(f"{sim_s:.0f} simulated s in {wall_s:.1f} wall s: {rate:.1f} sim s per wall s ({where})")
    return 0 if all(r.passed for r in results) else 1


def _pool_runner(jobs: int, transport: str) -> Callable[[list[tuple[Scenario, Path]]], Iterator[CaseResult]]:
    def run(work: list[tuple[Scenario, Path]]) -> Iterator[CaseResult]:
        with concurrent.futures.ProcessPoolExecutor(max_workers=jobs) as pool:
            futures = [pool.submit(fly_case, case, log_dir, transport) for case, log_dir in work]
            for future in concurrent.futures.as_completed(futures):
                yield future.result()  # fly_case returns every failure to fly as a result

    return run


def _ray_runner(
    address: str, transport: str
) -> tuple[Callable[[list[tuple[Scenario, Path]]], Iterator[CaseResult]], str]:
    import ray  # noqa: PLC0415 - the optional extra, imported only when asked for

    if address != "auto":
        _reachable(address)
    ray.init(address=address, log_to_driver=False, configure_logging=False)
    cpus = int(ray.cluster_resources().get("CPU", 0))
    remote = ray.remote(num_cpus=1)(fly_case)

    def run(work: list[tuple[Scenario, Path]]) -> Iterator[CaseResult]:
        try:
            pending: list[Any] = [remote.remote(case, log_dir, transport) for case, log_dir in work]
            while pending:
                done, pending = ray.wait(pending, num_returns=1)
                yield ray.get(done[0])
        finally:
            ray.shutdown()

    return run, f"on Ray at {address} ({cpus} CPUs)"


def _reachable(address: str, timeout_s: float = 5.0) -> None:
    """ConnectionError unless something listens at ``HOST:PORT`` (ray.init itself keeps retrying a
    dead address for many minutes)."""
    host, sep, port = address.removeprefix("ray://").rpartition(":")
    if not sep or not port.isdigit():
        raise ValueError(f"expected auto or HOST:PORT, got {address!r}")
    try:
        socket.create_connection((host, int(port)), timeout=timeout_s).close()
    except OSError as exc:
        raise ConnectionError(f"nothing answers at {host}:{port} ({exc.strerror or exc})") from None


def _collect(
    cases: list[Scenario], out: Path, runner: Callable[[list[tuple[Scenario, Path]]], Iterator[CaseResult]]
) -> list[CaseResult]:
    """Run every case, writing each result as it comes, with progress; results in case order."""
    dirs = [out / f"case-{i:04d}" for i in range(len(cases))]
    order = {d: i for i, d in enumerate(dirs)}
    results: list[CaseResult | None] = [None] * len(cases)
    progress = _Progress(len(cases))
    with (out / "results.jsonl").open("w", encoding="utf-8") as jsonl, progress:
        for result in runner(list(zip(cases, dirs, strict=True))):
            assert result.log_dir is not None
            results[order[result.log_dir]] = result
            jsonl.write(json_line(result) + "\n")
            jsonl.flush()
            progress.advance(result)
    return [r for r in results if r is not None]


class _Progress:
    """A rich progress bar on a terminal; one plain line per case otherwise (CI logs, pipes)."""

    def __init__(self, total: int) -> None:
        self.total, self.done, self.failed = total, 0, 0
        self._bar: Any = None
        if sys.stdout.isatty():
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn  # noqa: PLC0415

            self._bar = Progress(
                TextColumn("[bold]campaign"), BarColumn(), MofNCompleteColumn(),
                TextColumn("{task.fields[failed]} failed"), TextColumn("{task.fields[last]}"),
            )  # fmt: skip
            self._task = self._bar.add_task("cases", total=total, failed=0, last="")

    def __enter__(self) -> _Progress:
        if self._bar is not None:
            self._bar.start()
        return self

    def __exit__(self, *exc: object) -> None:
        if self._bar is not None:
            self._bar.stop()

    def advance(self, result: CaseResult) -> None:
        self.done += 1
        self.failed += not result.passed
        verdict = "PASS" if result.passed else ("ERROR" if result.error else "FAIL")
        line = f"[{self.done}/{self.total}] {verdict} {result.title} ({result.wall_s:.1f} s)"
        if self._bar is None:
            print(line, flush=True)
            return
        if not result.passed:
            self._bar.console.print(line)
        self._bar.update(self._task, advance=1, failed=self.failed, last=result.title)
