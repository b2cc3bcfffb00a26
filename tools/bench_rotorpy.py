"""Against the reference: RotorPy's hummingbird on our plant and on RotorPy's own simulation.

Flight quality. Three controllers fly two cases on two plants, all on the true state at 250 Hz, from the
ground (take-off to 2 m, then the manoeuvre):

* controllers: our cascade (seed eq. 25-29: position PID, Euler tilt, attitude PD), our geometric law
  (``ATT_LAW = 1``: SO(3) attitude law, geometric tilt), RotorPy's ``SE3Control`` (Lee et al.);
  ours run as the whole flight core on ground truth (``FlightCore(ground_truth=True)``, as
  ``sitl.inprocess`` flies it), fed the reference as offboard setpoints with feed-forward, with our
  default gains (tuned for the 1.5 kg Iris-class vehicle) and, as "geometric, SE3 gains", the
  geometric law with SE3Control's own position and attitude gains (:data:`SE3_GAINS`);
* plants: ours (``sitl.dynamics.Plant`` with RotorPy's hummingbird numbers: mass, inertia, kf, km,
  arm, ω_max, motor time constant, parasitic drag; rotor order and spin directions coincide with the
  seed's X frame), and RotorPy's ``Multirotor`` with its own aerodynamics (rotor drag, induced
  inflow, translational lift: what our plant does not model);
* cases: a 1 m step east (rise 10-90 %, overshoot, 5 % settling) and a circle of radius 1 m at
  0.2 Hz (3-D position RMSE from one second into the circle to its end).

Throughput, in simulated seconds per wall second per core: RotorPy's own loop
(``Environment.run``, SE3 on its Multirotor, the circle, its default 100 Hz and our 250 Hz) against
``sitl campaign`` on the CI campaign's circle cases, in process and over UDP (``--jobs`` = the CPUs,
the rate divided by them). Targets: UDP ≥ 5x RotorPy's loop, in process ≥ 20x.

Needs the ``bench`` extra (``pip install -e '.[bench]'``: rotorpy). ``--quick`` flies shorter cases and
fewer throughput cases (the CI smoke run); the figures quoted in the README come from a full run.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import numpy as np

from autopilot.airframe import Frame, Vehicle, load_builtin_vehicle
from autopilot.core import FlightCore
from autopilot.geodesy import LocalFrame
from autopilot.messages import GroundTruth
from autopilot.params import ParamStore
from autopilot.trajectories import ReferenceTrajectory
from sitl.dynamics import Plant, PlantState
from sitl.inprocess import step_metrics
from sitl.sensors import DEFAULT_HOME

REPO = Path(__file__).resolve().parents[1]
HOME = (DEFAULT_HOME.lat_deg, DEFAULT_HOME.lon_deg, DEFAULT_HOME.alt_amsl_m)
STEP_S = 0.004  # 250 Hz: the plant step and every controller's period
Truth = tuple[float, np.ndarray, np.ndarray, np.ndarray, np.ndarray]  # t, x, v, q (w x y z), body rates
Speeds = tuple[float, float, float, float]


def hummingbird(qp: dict) -> Vehicle:
    """Our vehicle description with RotorPy's hummingbird numbers (see the module docstring)."""
    base = load_builtin_vehicle(Frame.X)
    d = float(np.linalg.norm(qp["rotor_pos"]["r1"]))
    return replace(
        base, name="hummingbird (RotorPy)", centre_to_rotor_m=d, mass_kg=qp["mass"],
        inertia_kg_m2=(qp["Ixx"], qp["Iyy"], qp["Izz"]), kf_n_s2=qp["k_eta"], km_nm_s2=qp["k_m"],
        rotor_speed_max_rad_s=float(qp["rotor_speed_max"]), motor_time_constant_s=qp["tau_m"],
        drag_linear_n_per_m_s=(0.0, 0.0, 0.0),
        drag_quadratic_n_per_m2_s2=(qp["c_Dx"], qp["c_Dy"], qp["c_Dz"]),
        options=replace(base.options, rotor_gyro=False, battery_sag=False),
    )  # fmt: skip


# --- plants: state in, rotor speeds held for one step, state out ------------------------------------------


class OurPlant:
    name = "our plant"

    def __init__(self, vehicle: Vehicle) -> None:
        self.plant = Plant(vehicle)
        self.state: PlantState = self.plant.initial_state()

    def truth(self) -> Truth:
        s = self.state
        return (s.time_us / 1e6, np.array(s.pos_enu_m), np.array(s.vel_enu_m_s), np.array(s.q_enu_flu),
                np.array(s.rate_flu_rad_s))  # fmt: skip

    def step(self, speeds: Speeds) -> None:
        self.state = self.plant.advance(self.state, speeds, STEP_S)


class RotorPyPlant:
    name = "RotorPy plant"

    def __init__(self, qp: dict) -> None:
        from rotorpy.vehicles.multirotor import Multirotor  # noqa: PLC0415

        z3 = np.zeros(3)
        self.state = {"x": z3, "v": z3, "q": np.array([0.0, 0.0, 0.0, 1.0]), "w": z3, "wind": z3,
                      "rotor_speeds": np.zeros(4)}  # fmt: skip
        self.vehicle = Multirotor(qp, initial_state=self.state, enable_ground=True)
        self.t_s = 0.0

    def truth(self) -> Truth:
        s = self.state
        x, y, z, w = s["q"]  # RotorPy's quaternion is [i, j, k, w]; ours w first (Hamilton)
        return self.t_s, s["x"].copy(), s["v"].copy(), np.array([w, x, y, z]), s["w"].copy()

    def step(self, speeds: Speeds) -> None:
        self.state = self.vehicle.step(self.state, {"cmd_motor_speeds": np.array(speeds)}, STEP_S)
        self.t_s += STEP_S


# --- controllers: the true state in, rotor speeds [rad/s] out ----------------------------------------


def _v3(a: np.ndarray) -> tuple[float, float, float]:
    return (float(a[0]), float(a[1]), float(a[2]))


SE3_GAINS = {
    "PC_X_P": 6.5, "PC_Y_P": 6.5, "PC_Z_P": 15.0, "PC_X_D": 4.0, "PC_Y_D": 4.0, "PC_Z_D": 9.0,
    "GEO_KR_RP": 544.0, "GEO_KW_RP": 46.64, "GEO_KR_Y": 400.0, "GEO_KW_Y": 46.64,
}  # fmt: skip
"""RotorPy SE3Control's gains as our parameters: kp_pos, kd_pos, and the hummingbird's kp_att 544 and
kd_att 46.64 (yaw's k_R at GEO_KR_Y's upper limit, 400): the same law with the same gains."""


class OurController:
    def __init__(
        self, vehicle: Vehicle, traj: ReferenceTrajectory, att_law: int, gains: dict[str, float] | None = None
    ) -> None:
        params = ParamStore({"ATT_LAW": att_law, **(gains or {})})
        self.core = FlightCore(vehicle, params, ground_truth=True, script=traj, origin_lla=HOME)
        self.frame = LocalFrame(*HOME)
        self.w_max = vehicle.rotor_speed_max_rad_s

    def speeds(self, truth: Truth) -> Speeds:
        t_s, x, v, q, w = truth
        t_us = round(t_s * 1e6)
        core = self.core
        core.on_sensor(t_us, None, None, None)  # the period's time: the core flies the truth
        lat, lon, alt = self.frame.enu_to_geodetic(float(x[0]), float(x[1]), float(x[2]))
        core.on_truth(GroundTruth(t_us, lat, lon, alt, _v3(x), _v3(v), (float(q[0]), float(q[1]), float(q[2]),
                                  float(q[3])), _v3(w), (0.0, 0.0, 0.0)), local=True)  # fmt: skip
        out = core.control(t_us)
        core.after_output(t_us)
        n = out.rotor_norm if out.armed else (0.0, 0.0, 0.0, 0.0)
        return (n[0] * self.w_max, n[1] * self.w_max, n[2] * self.w_max, n[3] * self.w_max)


class Se3Controller:
    name = "RotorPy SE3"

    def __init__(self, qp: dict, traj: ReferenceTrajectory) -> None:
        from rotorpy.controllers.quadrotor_control import SE3Control  # noqa: PLC0415

        self.control = SE3Control(qp)
        self.traj = traj
        self.w_max = float(qp["rotor_speed_max"])

    def speeds(self, truth: Truth) -> Speeds:
        t_s, x, v, q, w = truth
        pos, vel, acc = self.traj.reference(t_s)
        zero = np.zeros(3)
        flat = {"x": np.array(pos), "x_dot": np.array(vel), "x_ddot": np.array(acc), "x_dddot": zero,
                "x_ddddot": zero, "yaw": self.traj.yaw_rad, "yaw_dot": 0.0}  # fmt: skip
        state = {"x": x, "v": v, "q": np.array([q[1], q[2], q[3], q[0]]), "w": w}
        cmd = self.control.update(t_s, state, flat)["cmd_motor_speeds"]
        c = np.clip(cmd, 0.0, self.w_max)
        return (float(c[0]), float(c[1]), float(c[2]), float(c[3]))


def fly(
    plant: OurPlant | RotorPyPlant, controller: OurController | Se3Controller, until_s: float
) -> list[Truth]:
    """One flight: each period the controller's speeds, held for one plant step."""
    log = []
    for _ in range(round(until_s / STEP_S)):
        truth = plant.truth()
        log.append(truth)
        plant.step(controller.speeds(truth))
    return log


def judge_step(log: list[Truth], traj: ReferenceTrajectory) -> str:
    seg = [(t, x[0]) for t, x, *_ in log if t >= traj.hover_s]
    m = step_metrics([t for t, _ in seg], [e for _, e in seg], 0.0, traj.step_enu_m[0])
    return (f"rise {m.rise_time_s:5.2f} s  overshoot {100 * m.overshoot_frac:5.1f} %  "
            f"settle {m.settling_time_s:5.2f} s")  # fmt: skip


def circle_rmse(log: list[Truth], traj: ReferenceTrajectory) -> float:
    errs = [float(np.linalg.norm(x - np.array(traj.reference(t)[0]))) for t, x, *_ in log
            if traj.hover_s + 1.0 <= t <= traj.end_s]  # fmt: skip
    return math.sqrt(sum(e * e for e in errs) / len(errs))


def quality(qp: dict, quick: bool) -> dict[str, float]:
    vehicle = hummingbird(qp)
    step = ReferenceTrajectory(kind="step", alt_m=2.0, step_enu_m=(1.0, 0.0, 0.0), hover_s=6.0,
                               duration_s=4.0 if quick else 6.0)  # fmt: skip
    circle = ReferenceTrajectory(kind="circle", alt_m=2.0, radius_m=1.0, freq_hz=0.2, hover_s=6.0,
                                 duration_s=5.0 if quick else 10.0)  # fmt: skip
    controllers: list[tuple[str, Callable[[ReferenceTrajectory], OurController | Se3Controller]]] = [
        ("our cascade", lambda tr: OurController(vehicle, tr, 0)),
        ("our geometric law", lambda tr: OurController(vehicle, tr, 1)),
        ("geometric, SE3 gains", lambda tr: OurController(vehicle, tr, 1, SE3_GAINS)),
        ("RotorPy SE3", lambda tr: Se3Controller(qp, tr)),
    ]
    plants: list[tuple[str, Callable[[], OurPlant | RotorPyPlant]]] = [
        ("our plant", lambda: OurPlant(vehicle)),
        ("RotorPy plant", lambda: RotorPyPlant(qp)),
    ]
    print(
        f"flight quality: {vehicle.name}, {vehicle.mass_kg} kg, all at {1 / STEP_S:.0f} Hz on the true state"
    )
    print(f"  {'plant':14s} {'controller':20s} {'1 m step east':52s} circle RMSE")
    rmse: dict[str, float] = {}
    for plant_name, make_plant in plants:
        for ctl_name, make_ctl in controllers:
            s_log = fly(make_plant(), make_ctl(step), step.end_s + 2.0)
            c_log = fly(make_plant(), make_ctl(circle), circle.end_s)
            r = circle_rmse(c_log, circle)
            rmse[f"{plant_name}/{ctl_name}"] = r
            print(f"  {plant_name:14s} {ctl_name:20s} {judge_step(s_log, step):52s} {r:.3f} m", flush=True)
    return rmse


# --- throughput ---------------------------------------------------------------------------------------------


def rotorpy_loop(qp: dict, rate_hz: int, t_final: float) -> float:
    """RotorPy's own loop (Environment.run: SE3 on its Multirotor, the circle): sim s per wall s."""
    from rotorpy.controllers.quadrotor_control import SE3Control  # noqa: PLC0415
    from rotorpy.environments import Environment  # noqa: PLC0415
    from rotorpy.trajectories.circular_traj import ThreeDCircularTraj  # noqa: PLC0415
    from rotorpy.vehicles.multirotor import Multirotor  # noqa: PLC0415

    init = {"x": np.array([1.0, 0.0, 0.0]), "v": np.zeros(3), "q": np.array([0.0, 0.0, 0.0, 1.0]),
            "w": np.zeros(3), "wind": np.zeros(3), "rotor_speeds": np.full(4, 469.0)}  # fmt: skip
    circle = ThreeDCircularTraj(radius=np.array([1.0, 1.0, 0.0]), freq=np.array([0.2, 0.2, 0.0]))
    vehicle = Multirotor(qp, initial_state=init)
    env = Environment(vehicle=vehicle, controller=SE3Control(qp), trajectory=circle, sim_rate=rate_hz)
    started = time.perf_counter()
    env.run(t_final=t_final, terminate=False)
    return t_final / (time.perf_counter() - started)


def campaign_rate(transport: str, seeds: list[int], jobs: int) -> float:
    """``sitl campaign`` on the circle over ``seeds``: sim s per wall s per core (all cases' sim time
    over the campaign's wall time, divided by the jobs, one CPU each)."""
    text = (REPO / "tools" / "campaigns" / "ci" / "circle.toml").read_text(encoding="utf-8")
    text = text.replace("seeds = [1, 2, 3, 4]", f"seeds = {seeds}")
    with tempfile.TemporaryDirectory() as tmp:
        scenario = Path(tmp) / "circle.toml"
        scenario.write_text(text, encoding="utf-8")
        started = time.monotonic()
        proc = subprocess.run(
            [sys.executable, "-m", "sitl.cli", "campaign", str(scenario), "--transport", transport,
             "--jobs", str(jobs), "--out", str(Path(tmp) / "out")],
            capture_output=True, text=True, cwd=REPO, check=False, timeout=1800,
        )  # fmt: skip
        wall_s = time.monotonic() - started
        if proc.returncode != 0:
            raise RuntimeError(f"campaign over {transport} failed:\n{proc.stdout}\n{proc.stderr}")
        lines = (Path(tmp) / "out" / "results.jsonl").read_text().splitlines()
        sim_s = sum(json.loads(line)["sim_s"] for line in lines)
    return sim_s / wall_s / jobs


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="shorter cases, fewer throughput cases (CI)")
    args = ap.parse_args(argv)
    try:
        from rotorpy.vehicles.hummingbird_params import quad_params  # noqa: PLC0415
    except ImportError:
        print("bench_rotorpy: error: rotorpy is not installed (pip install -e '.[bench]')", file=sys.stderr)
        return 2
    rmse = quality(quad_params, args.quick)
    se3 = rmse["our plant/RotorPy SE3"]
    for row in ("our geometric law", "geometric, SE3 gains"):
        geo = rmse[f"our plant/{row}"]
        verdict = "met" if geo <= se3 else "NOT met"
        print(f"target: {row} circle RMSE {geo:.4f} m <= RotorPy SE3's {se3:.4f} m on our plant: {verdict}")
    jobs = len(os.sched_getaffinity(0))
    seeds = list(range(1, 1 + (jobs if args.quick else 4 * jobs)))
    print(f"throughput (sim s per wall s per core; {jobs} CPUs, {len(seeds)} circle cases of 20 sim s each)")
    loop_100 = rotorpy_loop(quad_params, 100, 4.0 if args.quick else 20.0)
    loop_250 = rotorpy_loop(quad_params, 250, 4.0 if args.quick else 20.0)
    inproc = campaign_rate("inprocess", seeds, jobs)
    udp = campaign_rate("udp", seeds, jobs)
    print(f"  RotorPy loop, SE3, 100 Hz      {loop_100:7.2f}")
    print(f"  RotorPy loop, SE3, 250 Hz      {loop_250:7.2f}")
    for label, rate, target in (("in process", inproc, 20.0), ("UDP", udp, 5.0)):
        verdict = "met" if rate >= target * loop_100 else "NOT met"
        print(
            f"  sitl campaign, {label:15s} {rate:7.2f}   {rate / loop_100:5.1f}x RotorPy 100 Hz "
            f"(target {target:g}x: {verdict})  {rate / loop_250:5.1f}x RotorPy 250 Hz"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
