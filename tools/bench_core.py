"""Benchmark of the flight core: one cascade + mixer step, one 4 ms plant advance, one smoother step.

Run: ``python tools/bench_core.py [--seconds S] [--frame x|+]``

The costs are measured side by side in one run: the cascade and the plant inside a real closed-loop
flight (a 5 m step and a yaw turn), so branches, saturation and sub-steps are those of flight rather
than of a toy input; the setpoint smoother over a 100 m reposition from rest to rest at the position
loop's 50 Hz. Each call is timed on its own with ``perf_counter_ns``; the medians (and p90/p99) are
printed with the targets (cascade + mixer ≤ 40 µs, plant 4 ms advance ≤ 80 µs, smoother ≤ 30 µs: each
a share of a 4 ms period that leaves the rest to the estimator and telemetry) and their ratios.
"""

from __future__ import annotations

import argparse
import gc
import statistics
import sys
import time

from autopilot.airframe import Frame, load_builtin_vehicle
from autopilot.control.cascade import Cascade
from autopilot.messages import TrajectorySetpoint
from autopilot.nav.trajectory import SetpointSmoother, SmootherLimits
from autopilot.params import ParamStore
from sitl.dynamics import Plant
from sitl.inprocess import state_of

TARGET_CASCADE_US = 40.0
TARGET_PLANT_US = 80.0
TARGET_SMOOTHER_US = 30.0
CONTROL_PERIOD_S = 0.004
POSITION_PERIOD_S = 0.02


def _pct(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(q * len(ordered)))]


def run(frame: Frame, seconds: float, geometric: bool) -> tuple[list[float], list[float], list[float]]:
    """Fly ``seconds`` of simulated time; return per-call µs of cascade+mixer, attitude-only, plant."""
    vehicle = load_builtin_vehicle(frame)
    params = ParamStore({"ATT_LAW": 1 if geometric else 0})
    cascade = Cascade(vehicle, params)
    plant = Plant(vehicle)
    w = vehicle.hover_rotor_speed_rad_s
    state = plant.initial_state((0.0, 0.0, 10.0), rotor_speed_rad_s=(w, w, w, w))
    sp = TrajectorySetpoint(0, pos_enu_m=(5.0, 3.0, 12.0), yaw_rad=1.5)
    full_us: list[float] = []
    att_us: list[float] = []
    plant_us: list[float] = []
    clock = time.perf_counter_ns
    gc.disable()  # the flight loop allocates only small tuples; keep collector pauses out of the medians
    try:
        for _ in range(round(seconds / CONTROL_PERIOD_S)):
            vs = state_of(state)
            t0 = clock()
            att = cascade.update_position(sp, vs, 0.02)
            cmd = cascade.update_attitude(att, vs)
            t1 = clock()
            cascade.update_attitude(att, vs)
            t2 = clock()
            state = plant.advance(state, cmd.speed_rad_s, CONTROL_PERIOD_S)
            t3 = clock()
            full_us.append((t1 - t0) / 1e3)
            att_us.append((t2 - t1) / 1e3)
            plant_us.append((t3 - t2) / 1e3)
    finally:
        gc.enable()
    return full_us, att_us, plant_us


def run_smoother(repeats: int = 5) -> list[float]:
    """Per-update µs of the setpoint smoother over a 100 m reposition (60 m east, 80 m north), rest to
    rest, ``repeats`` times."""
    limits = SmootherLimits.from_params(ParamStore())
    out: list[float] = []
    clock = time.perf_counter_ns
    gc.disable()
    try:
        for _ in range(repeats):
            sm = SetpointSmoother(limits)
            sm.reset((0.0, 0.0, 10.0))
            n = 0
            while not (sm.at_rest and n > 0):
                t0 = clock()
                sm.update((60.0, 80.0, 10.0), 1.0, POSITION_PERIOD_S)
                out.append((clock() - t0) / 1e3)
                n += 1
    finally:
        gc.enable()
    return out


def main(argv: list[str] | None = None) -> int:
    """Print the figures."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=20.0, help="simulated seconds per case (default 20)")
    ap.add_argument("--frame", choices=["x", "+"], default="x")
    args = ap.parse_args(argv)
    frame = Frame.parse(args.frame)
    substeps = round(CONTROL_PERIOD_S / Plant(load_builtin_vehicle(frame)).substep_s)
    version = sys.version.split()[0]
    print(f"flight core benchmark, frame {frame.value}, {args.seconds:g} s simulated/case, python {version}")
    print(f"{'case':40s} {'median':>9s} {'p90':>9s} {'p99':>9s} {'target':>8s} {'median/target':>14s}")
    for geometric in (False, True):
        full, att, plant = run(frame, args.seconds, geometric)
        law = "geometric SO(3)" if geometric else "Euler PD (eq. 29)"
        rows = (
            (f"cascade + mixer [{law}]", full, TARGET_CASCADE_US),
            (f"attitude + mixer only [{law}]", att, TARGET_CASCADE_US),
            (f"plant advance 4 ms ({substeps} RK4 sub-steps)", plant, TARGET_PLANT_US),
        )
        for label, values, target in rows:
            _row(label, values, target)
    _row("setpoint smoother update (100 m move)", run_smoother(), TARGET_SMOOTHER_US)
    return 0


def _row(label: str, values: list[float], target: float) -> None:
    med = statistics.median(values)
    print(
        f"{label:40s} {med:7.1f}µs {_pct(values, 0.9):7.1f}µs {_pct(values, 0.99):7.1f}µs "
        f"{target:6.0f}µs {med / target:14.2f}"
    )


if __name__ == "__main__":
    sys.exit(main())
