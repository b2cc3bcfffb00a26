"""Benchmark of the real-time control loop under MAVLink telemetry load, with and without ground clients.

Run: ``python tools/bench_telemetry.py [--seconds D] [--frame x|+] [--json FILE] [--baseline]
[--against REF [--pairs N]]``

Three cases, run one after the other in one invocation and printed side by side, each a fresh pair of
the real console programs talking UDP on 127.0.0.1: the plant ``python -m sitl.cli plant
--speed-factor 1`` (real time, one step per 4 ms control period) and the autopilot ``python -m
autopilot.cli --clock wall --rate 250 --script 0:0,0,5`` (take off and hover at 5 m) with its two
ground links on ephemeral ports (``--gcs-port 0 --api-port 0``) and every default telemetry stream on
(``autopilot.mavlink.telemetry.DEFAULT_STREAMS_HZ``, on each link):

(0) with ``--baseline`` only, first: **no links** (``--no-mavlink``): the loop without any telemetry, the
    reference the three cases below are compared to;
(a) **no client**: nobody talks to the ground links; the streams still go to the links' outputs;
(b) **MAVSDK**: a MAVSDK-Python client in its own process (this file re-run with ``--mavsdk-client``),
    connected with ``udpout://`` to the API link, consuming the position, attitude (Euler) and
    attitude-quaternion streams and counting what arrives;
(c) **MAVSDK + MAVProxy**: as (b), plus MAVProxy, interactive (its stdin is a pipe kept open), on the
    GCS link with ``--master=udpout:127.0.0.1:<gcs_port>``, its ``--state-basedir``, working directory
    and ``HOME`` in a temporary directory, so nothing is written into the repository. Should MAVProxy
    not be importable, a pymavlink stand-in (1 Hz GCS heartbeat, reads everything) takes its place and
    the output says so.

**The measured window excludes start-up by construction.** The autopilot is started *before* the
plant, with ``--sim`` pointing at a free port reserved for the plant (bound to 127.0.0.1:0 by this
script and released just before the plant binds it; should anything take it in between, the plant
fails to bind and the run stops with its error). It opens its ground links and idles (its control
loop waits for the first HIL_SENSOR), so the clients connect and finish their start-up traffic while
the loop is not running yet: MAVSDK until ``first_autopilot`` returns, MAVProxy until it has printed
``Detected vehicle`` and ``Received N parameters`` (its parameter download). Only then is the plant
started; it begins stepping on the autopilot's next HEARTBEAT, and the autopilot's control loop starts
with the first HIL_SENSOR and ends after ``--duration D`` simulated (= wall, at speed factor 1)
seconds. The autopilot's ``summary.json`` ``loop_health`` (p50/p99/max lateness, overruns, stalls)
therefore covers exactly the control loop's life, all of it with the clients connected and no
interpreter start-up or connection handshake inside. That window does contain the vehicle's own
start (estimator alignment, arming, the climb to 5 m), identically in all three cases.

**CPU use** of each process is (user + system CPU seconds) / wall seconds between two stderr lines
stamped with ``time.monotonic()`` by reader threads the moment they arrive: the plant's ``controller
at …`` (logged on the first HEARTBEAT, i.e. when it starts stepping: the start of the loop) and the
autopilot's ``exit (…)`` (logged when the duration is reached, before it writes its logs). At each of
the two lines ``/proc/*/stat`` is read for every process on the host; a process is charged with its
descendants, reaped ones included (a client that forks helpers pays for them). 1.00 = one core
fully busy. This script's own CPU ("bench": pipe readers and the output sinks) is shown too, and so
is "others": the CPU every other process on the host used over the same window (reaped children
included), i.e. load this benchmark does not control, which competes for the same cores and must be
read next to the lateness. (The host total of ``/proc/stat`` is not used: it is sampled at the kernel
tick, and on a ``CONFIG_HZ=250`` kernel with tick accounting it misses much of the work of 250 Hz
loops woken in step with that tick; per-process times come from the scheduler's precise run time.)
"steal" is the exception, read from ``/proc/stat`` all the same (tick-sampled, so approximate): CPU
time this guest wanted while the hypervisor ran other guests, a contention no process here can see.

The links' configured outputs (``--gcs-remote``/``--api-remote``, by default 127.0.0.1:14550 and
:14540) are pointed at two UDP sockets this script holds and drains, so the run neither depends on nor
disturbs whatever else on the host listens at the PX4 default ports; the datagrams they receive per
second show that the streams ran. Tlogs are written as the autopilot does by default with ``--log-dir``.

**Old code against new** (``--against REF``): every case is run with this checkout's plant and autopilot
and with those of a temporary git worktree of revision ``REF`` (``benchlib.worktree``), alternately
(here, there, here …, ``--pairs N`` times, default 1), and the table shows the two side by side with the
ratio new/old of the p99 lateness, and the host steal of every run. The ground clients are the same for
both: this script's MAVSDK client and stand-in, and MAVProxy; only the plant and the autopilot have
their ``cwd`` and ``PYTHONPATH`` in ``REF``'s tree. The options given to the two programs are first
looked up in ``REF``'s ``--help``: a missing one stops the benchmark in one line. Before anything is
measured, each tree flies one short unmeasured lockstep flight (``benchlib.warm_up``): the plant's numba
kernels are compiled on first use and cached next to their sources, and a fresh worktree would otherwise
compile them inside its first measured window.

Modules: ``bench_telemetry_run.py`` (one case), ``bench_telemetry_clients.py`` (the clients),
``bench_telemetry_report.py`` (tables, JSON), ``benchlib.py`` (shared with ``bench_sitl.py``, among
them the CPU accounting). Children are run by ``sitl.supervisor``.

Every child is started with ``sys.executable`` from the root of its tree, every wait is bounded (no
fixed sleeps for synchronisation), and every child is stopped (stdin closed, SIGTERM, SIGKILL) in
``finally``. The target is printed next to each figure: the 250 Hz loop's p99 lateness must stay at or
below 500 µs with telemetry load.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import signal
import sys
import tempfile
from pathlib import Path

TOOLS = Path(__file__).resolve().parent
REPO = TOOLS.parent
sys.path[:0] = [str(REPO), str(TOOLS)]  # this checkout's packages; benchlib (also when loaded by path)

import bench_telemetry_report as report  # noqa: E402 - after the path set-up
import benchlib  # noqa: E402
from bench_telemetry_clients import gcs_client, mavsdk_client  # noqa: E402
from bench_telemetry_run import (  # noqa: E402
    CASE_TITLES,
    CASES,
    CaseResult,
    autopilot_command,
    mavproxy_available,
    plant_command,
    run_case,
)
from benchlib import BenchError, Tree  # noqa: E402

from sitl.supervisor import ChildError  # noqa: E402


def _check_against(tree: Tree, frame: str, work: Path) -> None:
    """Fail at once, in one line, if a program of ``tree`` lacks an option the cases give it."""
    sinks = {"gcs": 9, "api": 9}
    cmds = [autopilot_command(case, frame, 9, 1.0, work, sinks) for case in ("no-links", "none")]
    benchlib.check_options(tree, [*cmds, plant_command(frame, 9, 1.0, work / "plant.json")])


def main(argv: list[str] | None = None) -> int:
    """Run the three cases, print the table, optionally write JSON."""
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--seconds", type=float, default=20.0, help="wall s of each measured window (default 20)")
    ap.add_argument("--frame", choices=["x", "+"], default="x")
    ap.add_argument("--json", type=Path, help="also write the figures to this JSON file")
    ap.add_argument(
        "--baseline",
        action="store_true",
        help="first a reference run without ground links (--no-mavlink): the loop without telemetry",
    )
    ap.add_argument("--against", metavar="REF", help="also run git revision REF, alternately, side by side")
    ap.add_argument("--pairs", type=int, default=1, help="with --against: new/old pairs per case (default 1)")
    ap.add_argument("--mavsdk-client", type=int, metavar="API_PORT", help=argparse.SUPPRESS)
    ap.add_argument("--gcs-client", type=int, metavar="GCS_PORT", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.mavsdk_client is not None:
        return asyncio.run(mavsdk_client(args.mavsdk_client))
    if args.gcs_client is not None:
        return gcs_client(args.gcs_client)
    if not args.seconds > 0:
        ap.error("--seconds must be > 0")
    if args.pairs < 1 or (args.pairs != 1 and args.against is None):
        ap.error("--pairs N needs --against and N >= 1")
    signal.signal(signal.SIGTERM, benchlib.on_sigterm)
    duration_s = float(args.seconds)
    version = sys.version.split()[0]
    print(
        f"telemetry benchmark, frame {args.frame}, python {version}, {os.cpu_count()} CPUs, "
        f"load {os.getloadavg()[0]:.2f}, GCS client: "
        f"{'MAVProxy' if mavproxy_available() else 'pymavlink stand-in (MAVProxy not importable)'}",
        flush=True,
    )
    by_case: dict[str, dict[str, list[CaseResult]]] = {}
    try:
        with (
            tempfile.TemporaryDirectory(prefix="bench_telemetry-") as tmp,
            benchlib.trees(args.against, Path(tmp)) as trees,
        ):
            work = Path(tmp)
            if len(trees) > 1:
                _check_against(trees[1], args.frame, work / "check")
                print(benchlib.tree_legend(trees), flush=True)
            for tree in trees:
                benchlib.warm_up(tree)
            for case in ("no-links", *CASES) if args.baseline else CASES:
                by_case[case] = {t.label: [] for t in trees}
                for k in range(args.pairs):
                    for tree in trees:  # here, there, here …
                        log_dir = work / tree.label / f"{case}-{k}"
                        by_case[case][tree.label].append(
                            run_case(tree, case, args.frame, duration_s, log_dir)
                        )
                print(f"  {CASE_TITLES[case]} done", flush=True)
    except (BenchError, ChildError) as exc:
        print(f"bench_telemetry: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("bench_telemetry: interrupted (children stopped)", file=sys.stderr)
        return 130
    meta = {"python": version, "cpus": os.cpu_count(), "frame": args.frame}
    if len(trees) > 1:
        report.print_comparison(trees, by_case, duration_s)
        data = report.comparison_json(trees, by_case)
    else:
        results = [pairs["new"][0] for pairs in by_case.values()]
        report.print_report(results, duration_s)
        data = report.report_json(results)
    if args.json is not None:
        args.json.write_text(json.dumps(meta | data, indent=2) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
