"""Closed-loop flights of cascade + plant in one process (no sockets), both airframes."""

from __future__ import annotations

import itertools
import math

import pytest

from autopilot.airframe import Frame, Vehicle, load_builtin_vehicle
from autopilot.control.cascade import Cascade
from autopilot.messages import TrajectorySetpoint
from autopilot.params import ParamStore
from autopilot.rotation import euler_to_quat, quat_rotate, quat_to_euler, wrap_pi
from sitl.dynamics import Plant, PlantState
from sitl.inprocess import fly, state_of, step_metrics

FRAMES = [Frame.X, Frame.PLUS]
HOVER_Z = 10.0


@pytest.fixture(params=FRAMES, ids=["x", "plus"])
def vehicle(request: pytest.FixtureRequest) -> Vehicle:
    frame: Frame = request.param
    return load_builtin_vehicle(frame)


def hovering(
    vehicle: Vehicle, pos: tuple[float, float, float] = (0.0, 0.0, HOVER_Z), yaw: float = 0.0
) -> PlantState:
    plant = Plant(vehicle)
    w = vehicle.hover_rotor_speed_rad_s
    return plant.initial_state(pos, yaw_rad=yaw, rotor_speed_rad_s=(w, w, w, w))


def test_hover_holds_exactly(vehicle: Vehicle) -> None:
    start = hovering(vehicle)
    log = fly(vehicle, lambda t: TrajectorySetpoint(0, pos_enu_m=(0.0, 0.0, HOVER_Z)), 20.0, initial=start)
    worst = max(math.dist(s.state.pos_enu_m, (0.0, 0.0, HOVER_Z)) for s in log)
    assert worst < 1e-9
    assert max(abs(c) for s in log for c in s.state.rate_flu_rad_s) < 1e-9


@pytest.mark.parametrize(("axis", "label"), [(0, "east"), (1, "north"), (2, "up")])
def test_five_metre_steps_settle_without_overshoot(vehicle: Vehicle, axis: int, label: str) -> None:
    target = [0.0, 0.0, HOVER_Z]
    target[axis] += 5.0
    goal = (target[0], target[1], target[2])
    log = fly(vehicle, lambda t: TrajectorySetpoint(0, pos_enu_m=goal), 15.0, initial=hovering(vehicle))
    m = step_metrics(
        [s.t_s for s in log], [s.state.pos_enu_m[axis] for s in log], log[0].state.pos_enu_m[axis], goal[axis]
    )
    assert m.overshoot_frac <= 0.10, f"{label}: overshoot {m.overshoot_frac:.3f}"
    assert m.settling_time_s < 8.0, f"{label}: settling {m.settling_time_s:.2f} s"
    assert m.final_error_m < 0.05
    # the other axes are disturbed little
    for other in {0, 1, 2} - {axis}:
        assert max(abs(s.state.pos_enu_m[other] - goal[other]) for s in log) < 0.25


def test_yaw_step_of_90_degrees(vehicle: Vehicle) -> None:
    log = fly(
        vehicle,
        lambda t: TrajectorySetpoint(0, pos_enu_m=(0.0, 0.0, HOVER_Z), yaw_rad=math.pi / 2),
        6.0,
        initial=hovering(vehicle),
    )
    yaws = [quat_to_euler(s.state.q_enu_flu)[2] for s in log]
    m = step_metrics([s.t_s for s in log], yaws, 0.0, math.pi / 2)
    assert m.overshoot_frac <= 0.10
    assert m.settling_time_s < 3.0
    assert max(math.dist(s.state.pos_enu_m, (0.0, 0.0, HOVER_Z)) for s in log) < 0.05


def test_yaw_setpoint_across_pi_turns_the_short_way(vehicle: Vehicle) -> None:
    start_yaw, goal_yaw = math.radians(170), math.radians(-170)
    log = fly(
        vehicle,
        lambda t: TrajectorySetpoint(0, pos_enu_m=(0.0, 0.0, HOVER_Z), yaw_rad=goal_yaw),
        5.0,
        initial=hovering(vehicle, yaw=start_yaw),
    )
    yaws = [quat_to_euler(s.state.q_enu_flu)[2] for s in log]
    # the short way passes through ±180°, never near 0°: |ψ| stays above 160°
    assert min(abs(y) for y in yaws) > math.radians(160)
    assert abs(wrap_pi(yaws[-1] - goal_yaw)) < math.radians(1)


@pytest.mark.parametrize(
    ("start_yaw", "step"),
    [(0.0, math.pi), (math.radians(30.0), math.pi), (math.radians(-100.0), 3.0), (0.0, math.radians(179.0))],
    ids=["0+180deg", "30+180deg", "-100+3rad", "0+179deg"],
)
def test_geometric_law_completes_a_large_heading_step(
    vehicle: Vehicle, start_yaw: float, step: float
) -> None:
    # Lee et al.'s e_R = sin(α) n vanishes at α = π and is weak near it: before the 2 sin(α/2) error a
    # 180° step never turned, and 179° took 4.0 s to come within 3°
    params = ParamStore({"ATT_LAW": 1})
    goal = wrap_pi(start_yaw + step)
    log = fly(
        vehicle,
        lambda t: TrajectorySetpoint(0, pos_enu_m=(0.0, 0.0, HOVER_Z), yaw_rad=goal),
        5.0,
        params=params,
        initial=hovering(vehicle, yaw=start_yaw),
    )
    # heading change, unwrapped: a half turn goes +z (as the Euler law's (−π, π] wrap), 3 rad the short way
    yaws = [quat_to_euler(s.state.q_enu_flu)[2] for s in log]
    turned = [0.0]
    for a, b in itertools.pairwise(yaws):
        turned.append(turned[-1] + wrap_pi(b - a))
    late = [s.t_s for s, d in zip(log, turned, strict=True) if abs(d - step) > math.radians(3)]
    # within 3° of the goal after 2.6 s: at MC_YAWRATE_MAX a half turn takes 2 s, and the Euler law
    # settles there in 2.39 s (2.40 s measured for this law)
    assert late[-1] < 2.6
    assert abs(turned[-1] - step) < math.radians(0.5)
    yaw_rate_max = math.radians(params.get("MC_YAWRATE_MAX"))
    assert max(abs(s.state.rate_flu_rad_s[2]) for s in log) < 1.05 * yaw_rate_max  # a bounded rate
    assert max(math.dist(s.state.pos_enu_m, (0.0, 0.0, HOVER_Z)) for s in log) < 0.05


def test_fifty_metre_error_never_commands_tilt_beyond_clamp(vehicle: Vehicle) -> None:
    params = ParamStore()
    clamp = math.radians(params.get("MPC_TILTMAX_AIR"))
    cascade = Cascade(vehicle, params)
    plant = Plant(vehicle)
    state = hovering(vehicle)
    sp = TrajectorySetpoint(0, pos_enu_m=(50.0, -30.0, HOVER_Z + 20.0))
    worst_cmd = worst_actual = 0.0
    for k in range(int(30 / 0.004)):
        vs = state_of(state)
        if k % 5 == 0:
            att = cascade.update_position(sp, vs, 0.02)
            worst_cmd = max(worst_cmd, math.acos(quat_rotate(att.q_enu_flu_d, (0.0, 0.0, 1.0))[2]))
        cmd = cascade.update_attitude(att, vs)
        state = plant.advance(state, cmd.speed_rad_s, 0.004)
        worst_actual = max(worst_actual, math.acos(quat_rotate(state.q_enu_flu, (0.0, 0.0, 1.0))[2]))
    assert worst_cmd <= clamp + 1e-9
    assert worst_actual <= clamp + math.radians(3)  # the attitude loop follows the clamp closely
    assert math.dist(state.pos_enu_m, sp.pos_enu_m or (0, 0, 0)) < 1.0  # and gets there within 30 s


@pytest.mark.parametrize("initial_tilt_deg", [60.0, -60.0])
def test_geometric_law_recovers_from_60_degree_tilt(vehicle: Vehicle, initial_tilt_deg: float) -> None:
    params = ParamStore({"ATT_LAW": 1})
    plant = Plant(vehicle)
    w = vehicle.hover_rotor_speed_rad_s
    start = plant.initial_state(
        (0.0, 0.0, HOVER_Z),
        q_enu_flu=euler_to_quat(math.radians(initial_tilt_deg), 0.3, 0.5),
        rotor_speed_rad_s=(w, w, w, w),
    )
    log = fly(
        vehicle,
        lambda t: TrajectorySetpoint(0, pos_enu_m=(0.0, 0.0, HOVER_Z), yaw_rad=0.5),
        8.0,
        params=params,
        initial=start,
    )
    tilt = [math.degrees(math.acos(quat_rotate(s.state.q_enu_flu, (0.0, 0.0, 1.0))[2])) for s in log]
    t_level = next(s.t_s for s, a in zip(log, tilt, strict=True) if a < 5.0)
    assert t_level < 1.0
    assert max(tilt[int(2.0 / 0.004) :]) < 1.0
    assert min(s.state.pos_enu_m[2] for s in log) > HOVER_Z - 2.0  # never falls far
    assert math.dist(log[-1].state.pos_enu_m, (0.0, 0.0, HOVER_Z)) < 0.3


def test_geometric_law_flies_the_same_step(vehicle: Vehicle) -> None:
    params = ParamStore({"ATT_LAW": 1})
    goal = (5.0, 0.0, HOVER_Z)
    log = fly(
        vehicle,
        lambda t: TrajectorySetpoint(0, pos_enu_m=goal),
        15.0,
        params=params,
        initial=hovering(vehicle),
    )
    m = step_metrics([s.t_s for s in log], [s.state.pos_enu_m[0] for s in log], 0.0, 5.0)
    assert m.overshoot_frac <= 0.10
    assert m.final_error_m < 0.05


def test_takeoff_from_the_ground_and_land(vehicle: Vehicle) -> None:
    def schedule(t: float) -> TrajectorySetpoint:
        return TrajectorySetpoint(0, pos_enu_m=(0.0, 0.0, 3.0 if t < 10.0 else -0.5))

    log = fly(vehicle, schedule, 20.0)
    assert log[0].state.on_ground
    assert max(s.state.pos_enu_m[2] for s in log) == pytest.approx(3.0, abs=0.3)
    assert log[-1].state.on_ground
    assert min(s.state.pos_enu_m[2] for s in log) >= 0.0  # never sinks into the ground
