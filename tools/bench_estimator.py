"""Benchmark of the estimator: µs per call of each entry point inside a realistic flight.

Run: ``python tools/bench_estimator.py [--seconds S] [--repeat N] [--seed K] [--baseline PATH] [--json]``

The flight is flown first, untimed: the cascade on the plant's truth (:func:`sitl.inprocess.fly`)
hovers at 10 m for 3 s, then flies a figure-eight (16 m × 8 m, ±1.5 m in height, 14 s period, yaw
swinging ±69°, ramped in over 4 s), and the SITL sensor models (:class:`sitl.sensors.SensorSuite`,
default noise, seeded) sample it every 4 ms the way the plant's HIL_SENSOR does: IMU, magnetometer
and barometer each period, GPS at 10 Hz. Then a fresh :class:`~autopilot.estimation.Estimator` is fed
that stream in the order of the autopilot's datagram handler (``on_gps`` when a fix arrives,
``on_imu``, ``on_mag``, ``on_baro``) followed by one ``state()`` per period, the controller's read.
Every call is timed on its own with ``perf_counter_ns``. The garbage collector is set up as in
``autopilot.cli`` (collect, freeze, thresholds 50 000/50/100) and left enabled: its pauses are part of
the cost.

Printed per entry point: calls per 4 ms period, mean µs per call (total time / calls over the whole
flight, the fastest of ``--repeat`` runs) and µs per period; then the per-period total (the sum over
entry points of their time per period, GPS amortised) with its target (40 µs) and the ratio, the p50,
p99 and max of the per-period sums, and the estimate's accuracy against the truth (RMS after 5 s).

``--baseline PATH`` measures the same flight (same seed) with the estimator of another checkout, e.g.
``git worktree add /tmp/est_old <commit>``, by running this script in a child process with ``PATH``
first on ``PYTHONPATH``, and prints both side by side with the speed-up. The two are interleaved, one
pass of each per round for ``--repeat`` rounds, so a change in machine load hits both alike; on a
shared machine pinning helps too (``taskset -c 1 python tools/bench_estimator.py ...``).
"""

from __future__ import annotations

import argparse
import gc
import json
import math
import os
import pickle
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from autopilot.airframe import Frame, load_builtin_vehicle
from autopilot.estimation import Estimator
from autopilot.messages import BaroSample, GpsSample, ImuSample, MagSample, TrajectorySetpoint
from autopilot.rotation import Quat, Vec3, quat_conjugate, quat_multiply
from sitl.dynamics import Plant
from sitl.inprocess import fly
from sitl.sensors import DEFAULT_HOME, SensorNoise, SensorSuite

TARGET_STEP_US = 40.0
PERIOD_US = 4000
CONVERGENCE_S = 5.0
ENTRY_POINTS = ("on_imu", "on_mag", "on_baro", "on_gps", "state")


@dataclass(frozen=True, slots=True)
class Step:
    """One 4 ms period of the flight: its samples and the truth at its time."""

    imu: ImuSample
    mag: MagSample
    baro: BaroSample
    gps: GpsSample | None
    pos_enu_m: Vec3
    vel_enu_m_s: Vec3
    q_enu_flu: Quat


def flight(seconds: float, seed: int) -> list[Step]:
    """Fly the benchmark's manoeuvre on truth and sample it with the SITL's noisy sensors."""
    vehicle = load_builtin_vehicle(Frame.X)
    plant = Plant(vehicle)
    w = vehicle.hover_rotor_speed_rad_s
    initial = plant.initial_state((0.0, 0.0, 10.0), rotor_speed_rad_s=(w, w, w, w), time_us=PERIOD_US)
    om = 2.0 * math.pi / 14.0
    hover_s = 3.0

    def schedule(t_s: float) -> TrajectorySetpoint:
        t = max(0.0, t_s - hover_s)
        k = min(1.0, t / 4.0)
        s1, c1, s2, c2 = math.sin(om * t), math.cos(om * t), math.sin(2 * om * t), math.cos(2 * om * t)
        return TrajectorySetpoint(
            0,
            pos_enu_m=(k * 8.0 * s1, k * 4.0 * s2, 10.0 + k * 1.5 * s1),
            vel_enu_m_s=(k * 8.0 * om * c1, k * 8.0 * om * c2, k * 1.5 * om * c1),
            acc_enu_m_s2=(-k * 8.0 * om**2 * s1, -k * 16.0 * om**2 * s2, -k * 1.5 * om**2 * s1),
            yaw_rad=k * 1.2 * math.sin(0.5 * om * t),
        )

    log = fly(vehicle, schedule, seconds, initial=initial, plant=plant)
    suite = SensorSuite(DEFAULT_HOME, SensorNoise(), seed)
    steps = []
    for s in log:
        r = suite.sample(s.state)
        steps.append(
            Step(r.imu, r.mag, r.baro, r.gps, s.state.pos_enu_m, s.state.vel_enu_m_s, s.state.q_enu_flu)
        )
    return steps


def _angle_deg(q_est: Quat, q_true: Quat) -> float:
    d = quat_multiply(quat_conjugate(q_est), q_true)
    return math.degrees(2.0 * math.acos(min(1.0, abs(d[0]))))


def measure(steps: list[Step]) -> dict[str, Any]:
    """Feed the flight to a fresh estimator once; the timings [ns] and the accuracy."""
    home = DEFAULT_HOME
    est = Estimator()
    est.set_origin(home.lat_deg, home.lon_deg, home.alt_amsl_m)
    clock = time.perf_counter_ns
    total_ns = dict.fromkeys(ENTRY_POINTS, 0)
    calls = dict.fromkeys(ENTRY_POINTS, 0)
    per_step_ns: list[int] = []
    states = []
    on_imu, on_mag, on_baro, on_gps, state = est.on_imu, est.on_mag, est.on_baro, est.on_gps, est.state
    gc.collect()
    gc.freeze()
    gc.set_threshold(50_000, 50, 100)
    try:
        for s in steps:
            t_gps = 0
            if s.gps is not None:
                t0 = clock()
                on_gps(s.gps)
                t_gps = clock() - t0
                total_ns["on_gps"] += t_gps
                calls["on_gps"] += 1
            t0 = clock()
            on_imu(s.imu)
            t1 = clock()
            on_mag(s.mag)
            t2 = clock()
            on_baro(s.baro)
            t3 = clock()
            vs = state()
            t4 = clock()
            total_ns["on_imu"] += t1 - t0
            total_ns["on_mag"] += t2 - t1
            total_ns["on_baro"] += t3 - t2
            total_ns["state"] += t4 - t3
            per_step_ns.append(t_gps + t4 - t0)
            states.append(vs)
    finally:
        gc.unfreeze()
        gc.set_threshold(700, 10, 10)
    n = len(steps)
    calls["on_imu"] = calls["on_mag"] = calls["on_baro"] = calls["state"] = n
    k0 = min(round(CONVERGENCE_S * 1e6 / PERIOD_US), n - 1)
    pos_sq = [math.dist(v.pos_enu_m, s.pos_enu_m) ** 2 for v, s in zip(states[k0:], steps[k0:], strict=True)]
    vel_sq = [
        math.dist(v.vel_enu_m_s, s.vel_enu_m_s) ** 2 for v, s in zip(states[k0:], steps[k0:], strict=True)
    ]
    att = [_angle_deg(v.q_enu_flu, s.q_enu_flu) for v, s in zip(states[k0:], steps[k0:], strict=True)]
    st = est.status()
    return {
        "total_ns": total_ns,
        "calls": calls,
        "steps": n,
        "per_step_ns": per_step_ns,
        "pos_rms_m": math.sqrt(statistics.fmean(pos_sq)),
        "vel_rms_m_s": math.sqrt(statistics.fmean(vel_sq)),
        "att_rms_deg": math.sqrt(statistics.fmean([a * a for a in att])),
        "att_max_deg": max(att),
        "rejected": st.accel_rejected + st.mag_rejected + st.gps_pos_rejected + st.gps_vel_rejected,
    }


def summarise(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """Per entry point the fastest run's mean; per-step percentiles of the fastest run overall."""
    steps = runs[0]["steps"]
    per_call = {
        name: min(r["total_ns"][name] / max(1, r["calls"][name]) for r in runs) / 1e3 for name in ENTRY_POINTS
    }
    per_step = {name: per_call[name] * runs[0]["calls"][name] / steps for name in ENTRY_POINTS}
    best = min(runs, key=lambda r: sum(r["total_ns"].values()))
    ordered = sorted(best["per_step_ns"])
    return {
        "python": sys.version.split()[0],
        "steps": steps,
        "calls_per_step": {name: runs[0]["calls"][name] / steps for name in ENTRY_POINTS},
        "per_call_us": per_call,
        "per_step_us": per_step,
        "step_total_us": sum(per_step.values()),
        "step_p50_us": ordered[len(ordered) // 2] / 1e3,
        "step_p99_us": ordered[min(len(ordered) - 1, int(0.99 * len(ordered)))] / 1e3,
        "step_max_us": ordered[-1] / 1e3,
        "accuracy": {
            k: best[k] for k in ("pos_rms_m", "vel_rms_m_s", "att_rms_deg", "att_max_deg", "rejected")
        },
    }


def run_here(steps: list[Step], repeat: int) -> list[dict[str, Any]]:
    """Measure ``repeat`` passes over the flight with this interpreter's estimator; the raw runs."""
    measure(steps[: len(steps) // 4])  # warm-up: imports, caches, first-call paths
    return [measure(steps) for _ in range(repeat)]


def run_baseline(path: Path, flight_file: Path) -> dict[str, Any]:
    """One measurement of the pickled flight in a child process whose ``autopilot`` comes from
    ``path`` (the flight's samples are this process's, so both estimators see the same inputs)."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(path.resolve()), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    args = ["--flight", str(flight_file), "--repeat", "1", "--json"]
    out = subprocess.run(
        [sys.executable, str(Path(__file__).resolve()), *args],
        env=env,
        cwd=str(path),
        check=True,
        capture_output=True,
        text=True,
        timeout=1800,
    )
    runs: list[dict[str, Any]] = json.loads(out.stdout)
    return runs[0]


def _print(columns: list[tuple[str, dict[str, Any]]]) -> None:
    first = columns[0][1]
    head = "".join(f" {label + ' µs/call':>16s} {'µs/step':>8s}" for label, _ in columns)
    print(f"{'entry point':12s} {'calls/step':>10s}{head}")
    for name in ENTRY_POINTS:
        cells = "".join(f" {r['per_call_us'][name]:16.2f} {r['per_step_us'][name]:8.2f}" for _, r in columns)
        print(f"{name:12s} {first['calls_per_step'][name]:10.3f}{cells}")
    totals = "".join(f" {'':16s} {r['step_total_us']:8.2f}" for _, r in columns)
    print(f"{'per step':12s} {'':10s}{totals}")
    for label, r in columns:
        print(
            f"{label}: per-step total {r['step_total_us']:.1f} µs, target {TARGET_STEP_US:.0f} µs, "
            f"total/target {r['step_total_us'] / TARGET_STEP_US:.2f}; "
            f"per-step p50 {r['step_p50_us']:.1f} µs, p99 {r['step_p99_us']:.1f} µs, "
            f"max {r['step_max_us']:.1f} µs"
        )
    for label, r in columns:
        a = r["accuracy"]
        print(
            f"{label}: accuracy after {CONVERGENCE_S:g} s: position RMS {a['pos_rms_m']:.3f} m, "
            f"velocity RMS {a['vel_rms_m_s']:.3f} m/s, "
            f"attitude RMS {a['att_rms_deg']:.3f}° (max {a['att_max_deg']:.3f}°), "
            f"gate rejections {a['rejected']}"
        )
    if len(columns) > 1:
        base, new = columns[0][1]["step_total_us"], columns[-1][1]["step_total_us"]
        print(f"speed-up of the per-step total: {base / new:.2f}x")


def main(argv: list[str] | None = None) -> int:
    """Print the figures (or, with ``--json``, write them to stdout as JSON)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=30.0, help="simulated seconds of flight (default 30)")
    ap.add_argument("--repeat", type=int, default=3, help="timed passes over the flight (default 3)")
    ap.add_argument("--seed", type=int, default=1, help="sensor noise seed (default 1)")
    ap.add_argument("--baseline", type=Path, help="checkout whose estimator to measure as 'before'")
    ap.add_argument("--json", action="store_true", help="print the raw runs as JSON only")
    ap.add_argument("--flight", type=Path, help=argparse.SUPPRESS)  # pickled steps (baseline child)
    args = ap.parse_args(argv)
    if args.seconds < 20.0:
        ap.error("--seconds must be at least 20 (the flight has to leave the hover)")
    repeat = max(1, args.repeat)
    if args.flight is not None:
        with args.flight.open("rb") as f:
            steps: list[Step] = pickle.load(f)  # written by the parent process
    else:
        steps = flight(args.seconds, args.seed)
    if args.json:
        json.dump(run_here(steps, repeat), sys.stdout)
        return 0
    if args.baseline is None:
        columns = [("this", summarise(run_here(steps, repeat)))]
    else:
        # interleaved, one pass each per round, so that a change in machine load hits both alike
        before: list[dict[str, Any]] = []
        after: list[dict[str, Any]] = []
        with tempfile.TemporaryDirectory() as tmp:
            flight_file = Path(tmp) / "flight.pickle"
            with flight_file.open("wb") as f:
                pickle.dump(steps, f)
            for _ in range(repeat):
                before.append(run_baseline(args.baseline, flight_file))
                after += run_here(steps, 1)
        columns = [("before", summarise(before)), ("after", summarise(after))]
    first = columns[-1][1]
    print(
        f"estimator benchmark: {args.seconds:g} s simulated flight, {first['steps']} periods of "
        f"{PERIOD_US} µs, seed {args.seed}, fastest of {repeat} passes, python {first['python']}"
    )
    _print(columns)
    return 0


if __name__ == "__main__":
    sys.exit(main())
