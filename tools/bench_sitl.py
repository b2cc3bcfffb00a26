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
to the scheduler (cross-core wake-ups). ``sitl.placement`` explains the choice.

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

Modules: ``bench_sitl_run.py`` (setups, one run, the timer floor), ``bench_sitl_report.py`` (tables,
JSON), ``benchlib.py`` (shared with ``bench_telemetry.py``). Children are run by ``sitl.supervisor``.

Every child is started with ``sys.executable`` from the root of its tree, bound to 127.0.0.1 (the plant
with ``--port 0``; its ``plant listening on HOST:PORT`` line is awaited, no fixed sleeps), every wait
has a timeout, and every child is terminated (SIGTERM, then SIGKILL) in ``finally``. The plant gets a
``--duration`` 2 s beyond the autopilot's as a backstop and is stopped with SIGTERM once the autopilot
has exited. The final true altitude (``truth_z_enu_m`` of the last flight.csv row) is shown as a sanity
check that the vehicle was hovering.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import tempfile
from pathlib import Path

TOOLS = Path(__file__).resolve().parent
REPO = TOOLS.parent
sys.path[:0] = [str(REPO), str(TOOLS)]  # this checkout's packages; benchlib (also when loaded by path)

import bench_sitl_report as report  # noqa: E402 - after the path set-up
import benchlib  # noqa: E402
from bench_sitl_run import (  # noqa: E402
    Marginal,
    RunResult,
    Setup,
    autopilot_command,
    lockstep_setups,
    plant_command,
    realtime_setups,
    run_pair,
    timer_floor,
)
from benchlib import BenchError, Tree  # noqa: E402

from sitl.supervisor import ChildError  # noqa: E402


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
        report.print_comparison(trees, known, lockstep, rt, floor, short_s, long_s, rt_s)
        data = report.comparison_json(trees, known, lockstep, rt, floor)
    else:
        by_setup = {name: pairs["new"][0] for name, pairs in lockstep.items()}
        single = [(setup, pairs["new"][0]) for setup, pairs in rt]
        report.print_report(known, by_setup, single, floor, rt_s)
        data = report.report_json(known, by_setup, single, floor)
    if args.json is not None:
        args.json.write_text(json.dumps(meta | data, indent=2) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
