"""Closed loop in one process, no sockets: the flight core and the plant on simulated time.

The loop drives the same :class:`~autopilot.core.FlightCore` as the autopilot process, in the same
order of a control period (sample in, :meth:`~FlightCore.control`, :meth:`~FlightCore.after_output`),
so it flies the app's schedule: the navigator and the position law in their own periods after the
output, the attitude setpoint of a position period flying from the next period. The core runs in
ground-truth mode on the plant's true state (as the simulator publishes it, about the default home,
which is also the core's origin, so the local position is taken as it is); the setpoints of a
schedule reach the navigator as offboard setpoints, as the autopilot's ``--script`` does, and the
vehicle is armed in OFFBOARD from the first period.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from autopilot.airframe import Frame, Vehicle, load_builtin_vehicle, load_vehicle
from autopilot.core import FlightCore
from autopilot.geodesy import LocalFrame
from autopilot.messages import TrajectorySetpoint, VehicleState
from autopilot.params import ParamStore
from autopilot.rotation import quat_to_euler
from sitl.dynamics import Plant, PlantState
from sitl.sensors import DEFAULT_HOME
from sitl.truth import ground_truth

SetpointSchedule = Callable[[float], TrajectorySetpoint]


def state_of(plant_state: PlantState) -> VehicleState:
    """Ground truth as the controller's state message."""
    return VehicleState(
        timestamp_us=plant_state.time_us,
        pos_enu_m=plant_state.pos_enu_m,
        vel_enu_m_s=plant_state.vel_enu_m_s,
        q_enu_flu=plant_state.q_enu_flu,
        rate_flu_rad_s=plant_state.rate_flu_rad_s,
    )


@dataclass(frozen=True, slots=True)
class Sample:
    """One logged control period.

    Attributes:
        t_s: simulated time [s].
        state: the plant's state at ``t_s``.
        setpoint: the trajectory setpoint the position law last worked on (the schedule's, before
            the first position period).
        saturated: the mixer saturated in this period.
    """

    t_s: float
    state: PlantState
    setpoint: TrajectorySetpoint
    saturated: bool


class _Schedule:
    """A schedule as the core's setpoint source: armed throughout."""

    def __init__(self, schedule: SetpointSchedule) -> None:
        self._schedule = schedule

    def armed(self, t_s: float) -> bool:  # noqa: ARG002 - the source interface
        return True

    def setpoint(self, t_s: float, timestamp_us: int) -> TrajectorySetpoint:  # noqa: ARG002
        return self._schedule(t_s)


def fly(
    vehicle: Vehicle,
    schedule: SetpointSchedule,
    duration_s: float,
    *,
    params: ParamStore | None = None,
    initial: PlantState | None = None,
    plant: Plant | None = None,
) -> list[Sample]:
    """Fly ``schedule`` (simulated time [s] → setpoint) for ``duration_s`` and return the log.

    One plant step per control period (``1/LOOP_ATT_HZ``) with that period's outputs held; the
    position loop runs every ``LOOP_ATT_HZ / LOOP_POS_HZ`` periods, as in the autopilot process.
    """
    p = params or ParamStore()
    plant = plant or Plant(vehicle)
    home = (DEFAULT_HOME.lat_deg, DEFAULT_HOME.lon_deg, DEFAULT_HOME.alt_amsl_m)
    core = FlightCore(vehicle, p, ground_truth=True, script=_Schedule(schedule), origin_lla=home)
    frame = LocalFrame(*home)
    w_max = vehicle.rotor_speed_max_rad_s
    state = initial or plant.initial_state()
    dt_s = core.period_us / 1e6
    t0_us = state.time_us
    log: list[Sample] = []
    for _ in range(round(duration_s / dt_s)):
        now_us = state.time_us
        core.on_sensor(now_us, None, None, None)  # the time of the step: the core flies the truth
        core.on_truth(ground_truth(state, frame), local=True)
        out = core.control(now_us)
        core.after_output(now_us)
        sp = core.last_sp or schedule((now_us - t0_us) / 1e6)
        cmd = core.rotor_command
        log.append(Sample((now_us - t0_us) / 1e6, state, sp, cmd is not None and cmd.saturated))
        n = out.rotor_norm if out.armed else (0.0, 0.0, 0.0, 0.0)
        state = plant.advance(state, (n[0] * w_max, n[1] * w_max, n[2] * w_max, n[3] * w_max), dt_s)
    return log


@dataclass(frozen=True, slots=True)
class StepMetrics:
    """Step-response figures of one axis.

    Attributes:
        rise_time_s: 10 % → 90 % of the step.
        overshoot_frac: peak beyond the target as a fraction of the step size.
        settling_time_s: last time the response was outside ±5 % of the step, from the step time.
        final_error_m: |target − value| at the end of the log.
    """

    rise_time_s: float
    overshoot_frac: float
    settling_time_s: float
    final_error_m: float


def step_metrics(
    times_s: Sequence[float], values: Sequence[float], start: float, target: float
) -> StepMetrics:
    """Rise time, overshoot, 5 % settling time and final error of a step from ``start`` to ``target``."""
    span = target - start
    if span == 0.0:
        raise ValueError("zero step")
    frac = [(v - start) / span for v in values]
    t10 = next((t for t, f in zip(times_s, frac, strict=True) if f >= 0.1), math.inf)
    t90 = next((t for t, f in zip(times_s, frac, strict=True) if f >= 0.9), math.inf)
    overshoot = max(0.0, max(frac) - 1.0)
    settle = 0.0
    for t, f in zip(times_s, frac, strict=True):
        if abs(f - 1.0) > 0.05:
            settle = t
    return StepMetrics(t90 - t10, overshoot, settle - times_s[0], abs(target - values[-1]))


def _summary(frame: Frame, vehicle: Vehicle) -> str:
    """Take off to 5 m, then 5 m steps in x, y and a 90° yaw turn; report what happened."""
    hover = (0.0, 0.0, 5.0)

    def schedule(t: float) -> TrajectorySetpoint:
        if t < 10.0:
            return TrajectorySetpoint(0, pos_enu_m=hover)
        if t < 20.0:
            return TrajectorySetpoint(0, pos_enu_m=(5.0, 0.0, 5.0))
        if t < 30.0:
            return TrajectorySetpoint(0, pos_enu_m=(5.0, 5.0, 5.0))
        return TrajectorySetpoint(0, pos_enu_m=(5.0, 5.0, 5.0), yaw_rad=math.pi / 2)

    log = fly(vehicle, schedule, 40.0)
    t = [s.t_s for s in log]
    lines = [
        f"frame {frame.value}: {vehicle.name}, {len(log)} control periods, {t[-1] + 0.004:.1f} s simulated"
    ]
    parts = (
        ("climb 0→5 m (up)", 0.0, 10.0, 2, 0.0, 5.0),
        ("step +5 m east", 10.0, 20.0, 0, 0.0, 5.0),
        ("step +5 m north", 20.0, 30.0, 1, 0.0, 5.0),
    )
    for label, t0, t1, axis, a, b in parts:
        seg = [s for s in log if t0 <= s.t_s < t1]
        m = step_metrics([s.t_s for s in seg], [s.state.pos_enu_m[axis] for s in seg], a, b)
        lines.append(
            f"  {label:18s} rise {m.rise_time_s:5.2f} s  overshoot {100 * m.overshoot_frac:4.1f} %  "
            f"settle(5%) {m.settling_time_s:5.2f} s  final error {m.final_error_m * 100:.1f} cm"
        )
    seg = [s for s in log if s.t_s >= 30.0]
    yaws = [quat_to_euler(s.state.q_enu_flu)[2] for s in seg]
    m = step_metrics([s.t_s for s in seg], yaws, 0.0, math.pi / 2)
    lines.append(
        f"  {'yaw 0→90°':18s} rise {m.rise_time_s:5.2f} s  overshoot {100 * m.overshoot_frac:4.1f} %  "
        f"settle(5%) {m.settling_time_s:5.2f} s  final error {math.degrees(m.final_error_m):.2f}°"
    )
    sat = sum(s.saturated for s in log)
    lines.append(f"  mixer saturated in {sat} of {len(log)} periods")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """``python -m sitl.inprocess``: a short closed-loop flight of both airframes, with a summary."""
    ap = argparse.ArgumentParser(description=_summary.__doc__)
    ap.add_argument("--frame", choices=["x", "+", "both"], default="both")
    ap.add_argument("--vehicle", help="vehicle TOML file (overrides --frame)")
    args = ap.parse_args(argv)
    try:
        if args.vehicle:
            vehicle = load_vehicle(args.vehicle)
            print(_summary(vehicle.frame, vehicle))
            return 0
        frames = [Frame.X, Frame.PLUS] if args.frame == "both" else [Frame.parse(args.frame)]
        for frame in frames:
            print(_summary(frame, load_builtin_vehicle(frame)))
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
