"""Benchmark of the autopilot's simulator watchdog: how soon a killed plant is reported lost.

Run: ``python tools/bench_watchdog.py [--runs N]``

Each run starts the real plant in real time (``--speed-factor 1``) and the autopilot flying a short
climb, waits until the vehicle is airborne, kills the plant with SIGKILL and times the autopilot's
``simulator lost`` line against the kill (both stamped on arrival by the supervisor's reader threads).
Simulated time stops with the simulator, so only the wall clock can notice: the watchdog checks every
20 ms for ``sim_timeout_s`` (0.15 s) of silence. Printed: median and worst latency over the runs
against the 200 ms target, with the ratio. The latency is the machine's as much as the code's (a
descheduled process notices late), which is why it is a figure here and not a test assertion.
"""

from __future__ import annotations

import argparse
import signal
import statistics
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from sitl.supervisor import Child, ChildError, children, python_command  # noqa: E402

TARGET_MS = 200.0


def one_run(work: Path) -> float:
    """Latency [ms] from the kill to the autopilot's report."""
    with children() as kids:
        plant = Child(
            "plant", python_command("sitl.cli", "plant", "--port", "0", "--speed-factor", "1"), cwd=REPO
        )
        kids.append(plant)
        _, line = plant.wait_line(r"^plant listening on 127\.0\.0\.1:\d+$", 60.0, stream="out")
        ap_cmd = python_command(
            "autopilot.cli", "--sim", line.removeprefix("plant listening on "), "--script", "0:0,0,3",
            "--no-mavlink", "--log-dir", str(work),
        )  # fmt: skip
        autopilot = Child("autopilot", ap_cmd, cwd=REPO)
        kids.append(autopilot)
        autopilot.wait_line(r"status t=\S+ s armed pos_enu=\(\S+, \S+, [12]\.", 60.0)
        plant.signal(signal.SIGKILL)
        t_kill = time.monotonic()
        t_line, _ = autopilot.wait_line(r"simulator lost", 10.0)
        if not autopilot.running:
            raise ChildError(f"autopilot died when the plant did\n{autopilot.tail()}")
        return (t_line - t_kill) * 1e3


def main(argv: list[str] | None = None) -> int:
    """Run, print the figures."""
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--runs", type=int, default=5, help="kills to time (default 5)")
    args = ap.parse_args(argv)
    if args.runs < 1:
        ap.error("--runs must be >= 1")
    try:
        with tempfile.TemporaryDirectory(prefix="bench_watchdog-") as tmp:
            latencies = [one_run(Path(tmp) / f"run{k}") for k in range(args.runs)]
    except ChildError as exc:
        print(f"bench_watchdog: {exc}", file=sys.stderr)
        return 1
    med, worst = statistics.median(latencies), max(latencies)
    print(
        f"simulator loss reported after (ms), {args.runs} kills: " + ", ".join(f"{v:.0f}" for v in latencies)
    )
    verdict = "meets" if worst <= TARGET_MS else "MISSES"
    print(
        f"median {med:.0f} ms, worst {worst:.0f} ms; target <= {TARGET_MS:.0f} ms, "
        f"ratio (worst) {worst / TARGET_MS:.2f}  {verdict}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
