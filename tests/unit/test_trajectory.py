"""Jerk-limited setpoint smoother: limits, S-curve timing, straight lines, yaw, NaN refusal, closed loop."""

from __future__ import annotations

import dataclasses
import itertools
import math
import random
from collections.abc import Callable

import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from autopilot.airframe import Frame, Vehicle, load_builtin_vehicle
from autopilot.messages import TrajectorySetpoint
from autopilot.nav.trajectory import SetpointSmoother, SmootherLimits
from autopilot.params import ParamStore
from autopilot.rotation import Vec3, wrap_pi
from sitl.dynamics import Plant, PlantState
from sitl.inprocess import fly

DT = 0.02  # LOOP_POS_HZ = 50
LIMITS = SmootherLimits.from_params(ParamStore())
EPS = 1e-9  # relative slack for floating-point rounding only


def smoother(
    pos: Vec3 = (0.0, 0.0, 0.0), limits: SmootherLimits = LIMITS, **reset: object
) -> SetpointSmoother:
    sm = SetpointSmoother(limits)
    sm.reset(pos, **reset)  # type: ignore[arg-type]
    return sm


def run_to(
    sm: SetpointSmoother, target: Vec3, max_s: float = 200.0, yaw: float = 0.0
) -> list[TrajectorySetpoint]:
    """Update until the trajectory rests exactly on ``target``; return every setpoint."""
    out: list[TrajectorySetpoint] = []
    for _ in range(round(max_s / DT)):
        out.append(sm.update(target, yaw, DT))
        if sm.at_rest and sm.pos_enu_m == target and sm.yaw_rad == wrap_pi(yaw):
            return out
    raise AssertionError(f"did not arrive at {target}: {sm.pos_enu_m}, v {sm.vel_enu_m_s}")


def hyp(v: Vec3) -> float:
    return math.hypot(v[0], v[1])


def vec(sp: TrajectorySetpoint, name: str) -> Vec3:
    value = getattr(sp, name)
    assert value is not None
    return value  # type: ignore[no-any-return]


def check_limits(
    log: list[TrajectorySetpoint], lim: SmootherLimits, start_acc: Vec3 = (0.0, 0.0, 0.0)
) -> None:
    """Every sample within the speed/acceleration limits; every period's jerk within the jerk limit."""
    prev = start_acc
    for k, sp in enumerate(log):
        v, a = vec(sp, "vel_enu_m_s"), vec(sp, "acc_enu_m_s2")
        assert hyp(v) <= lim.vel_xy_m_s * (1 + EPS), (k, v)
        assert -lim.vel_down_m_s * (1 + EPS) <= v[2] <= lim.vel_up_m_s * (1 + EPS), (k, v)
        assert hyp(a) <= lim.acc_xy_m_s2 * (1 + EPS), (k, a)
        assert abs(a[2]) <= lim.acc_z_m_s2 * (1 + EPS), (k, a)
        jerk_xy = math.hypot(a[0] - prev[0], a[1] - prev[1]) / DT
        jerk_z = abs(a[2] - prev[2]) / DT
        assert jerk_xy <= lim.jerk_m_s3 * (1 + EPS), (k, jerk_xy)
        assert jerk_z <= lim.jerk_m_s3 * (1 + EPS), (k, jerk_z)
        prev = a


def rest_to_rest_time(d: float, v_max: float, a_max: float, j_max: float) -> float:
    """Analytic duration of the time-optimal jerk-limited rest-to-rest move over ``d`` [m]."""

    def accel_time(v: float) -> float:  # 0 → v with a = 0 at both ends
        return 2.0 * math.sqrt(v / j_max) if v < a_max * a_max / j_max else v / a_max + a_max / j_max

    if d >= v_max * accel_time(v_max):  # cruise reached: accelerate, cruise, brake
        return 2.0 * accel_time(v_max) + (d - v_max * accel_time(v_max)) / v_max
    v = (d * math.sqrt(j_max) / 2.0) ** (2.0 / 3.0)  # peak speed without an acceleration plateau
    if v >= a_max * a_max / j_max:
        v = (-a_max / j_max + math.sqrt((a_max / j_max) ** 2 + 4.0 * d / a_max)) * a_max / 2.0
    return 2.0 * accel_time(v)


# --- limits -------------------------------------------------------------------------------------------------


def test_limits_from_params_convert_yaw_rate() -> None:
    p = ParamStore({"MPC_XY_CRUISE": 7.0, "MPC_YAWRAUTO_MAX": 90.0, "MPC_Z_V_AUTO_DN": 1.0})
    lim = SmootherLimits.from_params(p)
    assert lim.vel_xy_m_s == 7.0
    assert lim.vel_down_m_s == 1.0
    assert lim.vel_up_m_s == p.get("MPC_Z_V_AUTO_UP")
    assert lim.acc_xy_m_s2 == p.get("MPC_ACC_HOR")
    assert lim.acc_z_m_s2 == p.get("MPC_ACC_VERT")
    assert lim.jerk_m_s3 == p.get("MPC_JERK_AUTO")
    assert lim.yaw_rate_rad_s == pytest.approx(math.pi / 2)


@pytest.mark.parametrize("bad", [0.0, -1.0, math.nan, math.inf])
def test_limits_must_be_positive_and_finite(bad: float) -> None:
    with pytest.raises(ValueError, match="jerk_m_s3"):
        dataclasses.replace(LIMITS, jerk_m_s3=bad)


# --- the 100 m reposition -----------------------------------------------------------------------------------


def test_100_m_reposition_is_a_jerk_limited_s_curve_on_a_straight_line() -> None:
    start, target = (0.0, 0.0, 10.0), (60.0, 80.0, 10.0)  # 100 m, diagonal: limits are vector norms
    log = run_to(smoother(start), target)
    check_limits(log, LIMITS)
    speeds = [hyp(vec(sp, "vel_enu_m_s")) for sp in log]
    accels = [hyp(vec(sp, "acc_enu_m_s2")) for sp in log]
    assert max(speeds) == pytest.approx(LIMITS.vel_xy_m_s, rel=EPS)  # peak speed = cruise
    assert max(accels) == pytest.approx(LIMITS.acc_xy_m_s2, rel=1e-6)  # the plateau is reached
    jerks = [
        math.dist(vec(p, "acc_enu_m_s2")[:2], vec(q, "acc_enu_m_s2")[:2]) / DT
        for p, q in itertools.pairwise(log)
    ]
    assert max(jerks) == pytest.approx(LIMITS.jerk_m_s3, rel=1e-6)
    # duration: the analytic time-optimal S-curve, to within one period
    t_analytic = rest_to_rest_time(100.0, 5.0, 3.0, 4.0)
    assert t_analytic == pytest.approx(22.4167, abs=1e-4)
    assert t_analytic <= len(log) * DT <= t_analytic + DT + 1e-9
    # straight, no overshoot, no step: progress along the line is monotone and never past 100 m
    along = [(vec(sp, "pos_enu_m")[0] * 0.6 + vec(sp, "pos_enu_m")[1] * 0.8) for sp in log]
    cross = [(vec(sp, "pos_enu_m")[0] * 0.8 - vec(sp, "pos_enu_m")[1] * 0.6) for sp in log]
    assert all(b >= a for a, b in itertools.pairwise(along))
    assert max(along) == 100.0
    assert max(abs(c) for c in cross) < 1e-9
    assert along[0] < 1e-3  # the first setpoint is where the vehicle is: no step for the PID
    assert all(vec(sp, "pos_enu_m")[2] == 10.0 for sp in log)
    # the velocity feed-forward is the derivative of the position
    for p, q in itertools.pairwise(log):
        mid = [(b - a) / DT for a, b in zip(vec(p, "pos_enu_m"), vec(q, "pos_enu_m"), strict=True)]
        avg = [(a + b) / 2 for a, b in zip(vec(p, "vel_enu_m_s"), vec(q, "vel_enu_m_s"), strict=True)]
        assert math.dist(mid, avg) < LIMITS.jerk_m_s3 * DT * DT  # trapezoid rule error of a cubic
    # symmetric profile: half-way in space at half the time
    half = round(len(log) / 2)
    assert along[half - 1] == pytest.approx(50.0, abs=LIMITS.vel_xy_m_s * DT)


@pytest.mark.parametrize("distance", [0.01, 0.2, 1.0, 2.5, 6.0, 12.0, 30.0])
@pytest.mark.parametrize("axis", ["xy", "up", "down"])
def test_short_and_long_moves_take_the_analytic_time_without_overshoot(distance: float, axis: str) -> None:
    lim = LIMITS
    if axis == "xy":
        target, v_max, a_max = (-distance * 0.8, distance * 0.6, 0.0), lim.vel_xy_m_s, lim.acc_xy_m_s2
    elif axis == "up":
        target, v_max, a_max = (0.0, 0.0, distance), lim.vel_up_m_s, lim.acc_z_m_s2
    else:
        target, v_max, a_max = (0.0, 0.0, -distance), lim.vel_down_m_s, lim.acc_z_m_s2
    log = run_to(smoother(), target)
    check_limits(log, lim)
    t_analytic = rest_to_rest_time(distance, v_max, a_max, lim.jerk_m_s3)
    assert t_analytic - 1e-9 <= len(log) * DT <= t_analytic + DT + 1e-9
    progress = [math.dist(vec(sp, "pos_enu_m"), (0.0, 0.0, 0.0)) for sp in log]
    assert all(b >= a - 1e-12 for a, b in itertools.pairwise(progress))
    assert max(progress) <= distance * (1 + 1e-12)


def test_climb_and_descent_use_their_own_speeds() -> None:
    up = run_to(smoother(), (0.0, 0.0, 30.0))
    assert max(vec(sp, "vel_enu_m_s")[2] for sp in up) == pytest.approx(LIMITS.vel_up_m_s)
    down = run_to(smoother((0.0, 0.0, 30.0)), (0.0, 0.0, 0.0))
    assert min(vec(sp, "vel_enu_m_s")[2] for sp in down) == pytest.approx(-LIMITS.vel_down_m_s)


# --- random targets -----------------------------------------------------------------------------------------


def fly_random_targets(rng: random.Random, lim: SmootherLimits, steps: int = 1500) -> None:
    """Targets that jump anywhere at random times (mostly while moving), then a final one."""
    sm = smoother((rng.uniform(-5, 5), rng.uniform(-5, 5), rng.uniform(0, 5)), lim)
    log: list[TrajectorySetpoint] = []
    target: Vec3 = sm.pos_enu_m
    next_change = 0
    for k in range(steps):
        if k == next_change:
            target = (rng.uniform(-40, 40), rng.uniform(-40, 40), rng.uniform(-15, 15))
            next_change = k + rng.randint(1, 250)
        log.append(sm.update(target, rng.uniform(-4, 4), DT))
    final = (rng.uniform(-40, 40), rng.uniform(-40, 40), rng.uniform(-15, 15))
    # time to arrive: the straight-line travel at the speed limits twice over, plus two minutes for
    # braking from the current motion and the S-curve ramps (a fixed 120 s was too short for 0.5 m/s)
    p = sm.pos_enu_m
    travel_s = math.hypot(final[0] - p[0], final[1] - p[1]) / lim.vel_xy_m_s + abs(final[2] - p[2]) / min(
        lim.vel_up_m_s, lim.vel_down_m_s
    )
    log += run_to(sm, final, max_s=120.0 + 2.0 * travel_s)
    check_limits(log, lim)


def test_limits_hold_for_seeded_random_targets() -> None:
    rng = random.Random(20240613)
    for _ in range(60):
        fly_random_targets(rng, LIMITS)


@settings(max_examples=25, deadline=None, derandomize=True)  # the same 25 cases in every run
@example(seed=14245301, vel_xy=0.5, vel_z=1.0, acc=0.5, jerk=3.0)  # 113 m to go at 0.5 m/s
@given(
    seed=st.integers(0, 2**32 - 1),
    vel_xy=st.floats(0.5, 20.0),
    vel_z=st.floats(0.5, 8.0),
    acc=st.floats(0.5, 10.0),
    jerk=st.floats(1.0, 80.0),
)
def test_limits_hold_for_any_parameters(
    seed: int, vel_xy: float, vel_z: float, acc: float, jerk: float
) -> None:
    lim = SmootherLimits(vel_xy, vel_z, vel_z * 0.5, acc, acc * 0.7, jerk, math.radians(45.0))
    fly_random_targets(random.Random(seed), lim, steps=600)


def test_no_overshoot_from_rest_for_random_targets() -> None:
    rng = random.Random(7)
    for _ in range(100):
        start: Vec3 = (rng.uniform(-5, 5), rng.uniform(-5, 5), rng.uniform(0, 5))
        target: Vec3 = (rng.uniform(-60, 60), rng.uniform(-60, 60), rng.uniform(-20, 20))
        log = run_to(smoother(start), target)
        d_xy = math.hypot(target[0] - start[0], target[1] - start[1])
        ux, uy = (target[0] - start[0]) / d_xy, (target[1] - start[1]) / d_xy
        for sp in log:
            p = vec(sp, "pos_enu_m")
            along = (p[0] - start[0]) * ux + (p[1] - start[1]) * uy
            assert -1e-9 <= along <= d_xy + 1e-9
            assert abs((p[1] - start[1]) * ux - (p[0] - start[0]) * uy) < 1e-9  # straight
            assert min(start[2], target[2]) - 1e-9 <= p[2] <= max(start[2], target[2]) + 1e-9


def test_target_extended_while_moving_keeps_going_without_a_stop() -> None:
    sm = smoother()
    log = [sm.update((20.0, 0.0, 0.0), 0.0, DT) for _ in range(150)]
    assert hyp(vec(log[-1], "vel_enu_m_s")) > 4.0
    log += run_to(sm, (60.0, 0.0, 0.0))
    speeds = [hyp(vec(sp, "vel_enu_m_s")) for sp in log]
    first_stop = next(k for k, s in enumerate(speeds) if k > 0 and s == 0.0)
    assert first_stop == len(log) - 1
    assert max(vec(sp, "pos_enu_m")[0] for sp in log) == 60.0


def test_target_behind_brakes_and_comes_back() -> None:
    sm = smoother()
    log = [sm.update((50.0, 0.0, 0.0), 0.0, DT) for _ in range(300)]  # cruising east
    log += run_to(sm, (0.0, 0.0, 0.0))
    check_limits(log, LIMITS)
    xs = [vec(sp, "pos_enu_m")[0] for sp in log]
    assert max(xs) < 50.0
    assert min(xs) == 0.0  # back, without overshooting the new target


def test_sideways_target_change_at_cruise_stays_within_vector_limits() -> None:
    sm = smoother()
    log = [sm.update((100.0, 0.0, 0.0), 0.0, DT) for _ in range(250)]  # 5 m/s east
    target = (sm.pos_enu_m[0], 40.0, 0.0)  # now go north
    log += run_to(sm, target)
    check_limits(log, LIMITS)
    after = log[250:]
    assert max(vec(sp, "pos_enu_m")[1] for sp in after) == 40.0  # no overshoot of the new target
    t_analytic = rest_to_rest_time(40.0, 5.0, 3.0, 4.0)
    assert len(after) * DT < t_analytic + 5.0  # the eastward motion costs a few seconds at most


def test_speed_override_and_lowering_it_in_flight() -> None:
    sm = smoother()
    log = [sm.update((100.0, 0.0, 0.0), 0.0, DT, vel_limit_xy_m_s=2.0) for _ in range(200)]
    assert max(hyp(vec(sp, "vel_enu_m_s")) for sp in log) == pytest.approx(2.0)
    log += [sm.update((100.0, 0.0, 0.0), 0.0, DT, vel_limit_xy_m_s=5.0) for _ in range(200)]
    assert hyp(vec(log[-1], "vel_enu_m_s")) == pytest.approx(5.0)
    log += [sm.update((100.0, 0.0, 0.0), 0.0, DT, vel_limit_xy_m_s=1.0) for _ in range(300)]
    assert hyp(vec(log[-1], "vel_enu_m_s")) == pytest.approx(1.0)
    check_limits(log, LIMITS)  # decelerated within the acceleration and jerk limits


# --- state, yaw, refusal ------------------------------------------------------------------------------------


def test_reset_from_a_moving_vehicle_continues_smoothly() -> None:
    sm = smoother((0.0, 0.0, 5.0), vel_enu_m_s=(3.0, 0.0, -1.0))
    first = sm.update((0.0, 0.0, 5.0), 0.0, DT)
    assert hyp(vec(first, "vel_enu_m_s")) == pytest.approx(3.0, abs=LIMITS.acc_xy_m_s2 * DT)
    log = [first, *run_to(sm, (0.0, 0.0, 5.0))]
    check_limits(log, LIMITS)


@pytest.mark.parametrize("target", [(-30.0, 40.0, 5.0), (80.0, 60.0, 5.0), (-80.0, -60.0, 5.0)])
def test_reset_beyond_the_limits_decelerates_back_within_them(target: Vec3) -> None:
    # a vehicle at 10 m/s (twice the cruise speed) sent sideways, ahead, back
    sm = smoother((0.0, 0.0, 5.0), vel_enu_m_s=(8.0, 6.0, 0.0))
    log = run_to(sm, target)
    speeds = [hyp(vec(sp, "vel_enu_m_s")) for sp in log]
    assert max(speeds) <= 10.0
    back = next(k for k, s in enumerate(speeds) if s <= LIMITS.vel_xy_m_s)
    # 10 → 5 m/s as fast as A and J allow: 5/3 + 3/4 s
    assert back * DT <= 5.0 / 3.0 + 0.75 + DT
    check_limits(log[back:], LIMITS, start_acc=vec(log[back - 1], "acc_enu_m_s2"))
    lim_fast = dataclasses.replace(LIMITS, vel_xy_m_s=10.0)
    check_limits(log, lim_fast)  # acceleration and jerk were within their limits throughout


def test_yaw_turns_the_short_way_across_pi_at_the_rate_limit() -> None:
    start, goal = math.radians(170.0), math.radians(-170.0)
    sm = smoother(yaw_rad=start)
    yaws = [sm.update((0.0, 0.0, 0.0), goal, DT) for _ in range(60)]
    angles = [sp.yaw_rad for sp in yaws]
    assert all(-math.pi < y <= math.pi for y in angles)
    # through ±180°, never through 0°
    assert all(abs(y) > math.radians(169.0) for y in angles)
    assert angles[-1] == pytest.approx(goal)
    # 20° at 45°/s: 0.44 s
    n_turning = sum(1 for sp in yaws if sp.yaw_rate_rad_s != 0.0)
    assert n_turning == math.ceil(math.radians(20.0) / (LIMITS.yaw_rate_rad_s * DT))
    assert all(0.0 <= sp.yaw_rate_rad_s <= LIMITS.yaw_rate_rad_s * (1 + EPS) for sp in yaws)


@pytest.mark.parametrize(
    "call",
    [
        lambda sm: sm.update((math.nan, 0.0, 0.0), 0.0, DT),
        lambda sm: sm.update((0.0, math.inf, 0.0), 0.0, DT),
        lambda sm: sm.update((0.0, 0.0, -math.inf), 0.0, DT),
        lambda sm: sm.update((1.0, 0.0, 0.0), math.nan, DT),
        lambda sm: sm.update((1.0, 0.0, 0.0), 0.0, math.nan),
        lambda sm: sm.update((1.0, 0.0, 0.0), 0.0, 0.0),
        lambda sm: sm.update((1.0, 0.0, 0.0), 0.0, -DT),
        lambda sm: sm.update((1.0, 0.0, 0.0), 0.0, DT, vel_limit_xy_m_s=math.nan),
        lambda sm: sm.update((1.0, 0.0, 0.0), 0.0, DT, vel_limit_xy_m_s=0.0),
        lambda sm: sm.update_velocity((math.nan, 0.0, 0.0), 0.0, DT),
        lambda sm: sm.update_velocity((0.0, 0.0, 1.0), math.inf, DT),
        lambda sm: sm.reset((math.nan, 0.0, 0.0)),
        lambda sm: sm.reset((0.0, 0.0, 0.0), (0.0, math.inf, 0.0)),
        lambda sm: sm.reset((0.0, 0.0, 0.0), yaw_rad=math.nan),
    ],
)
def test_non_finite_input_is_refused_and_changes_nothing(call: Callable[[SetpointSmoother], object]) -> None:
    sm = smoother((1.0, 2.0, 3.0))
    for _ in range(30):
        sm.update((10.0, 0.0, 3.0), 0.5, DT)
    before = (sm.pos_enu_m, sm.vel_enu_m_s, sm.acc_enu_m_s2, sm.yaw_rad)
    with pytest.raises(ValueError, match="finite"):
        call(sm)
    assert (sm.pos_enu_m, sm.vel_enu_m_s, sm.acc_enu_m_s2, sm.yaw_rad) == before
    assert all(math.isfinite(c) for c in (*before[0], *before[1], *before[2], before[3]))


def test_update_before_reset_is_an_error() -> None:
    with pytest.raises(RuntimeError, match="reset"):
        SetpointSmoother(LIMITS).update((0.0, 0.0, 0.0), 0.0, DT)


def test_deterministic() -> None:
    def run() -> list[TrajectorySetpoint]:
        sm = smoother()
        rng = random.Random(3)
        return [sm.update((rng.uniform(-9, 9), rng.uniform(-9, 9), 1.0), 1.0, DT) for _ in range(500)]

    assert run() == run()


def test_output_carries_timestamp_and_all_feed_forward() -> None:
    sp = smoother().update((5.0, 0.0, 1.0), 0.3, DT, timestamp_us=123_456)
    assert sp.timestamp_us == 123_456
    assert sp.pos_enu_m is not None and sp.vel_enu_m_s is not None and sp.acc_enu_m_s2 is not None
    assert sp.yaw_rad > 0.0 and sp.yaw_rate_rad_s > 0.0


# --- velocity targets ---------------------------------------------------------------------------------------


def test_velocity_target_is_an_acceleration_and_jerk_limited_ramp() -> None:
    sm = smoother((0.0, 0.0, 10.0))
    log = [sm.update_velocity((3.0, 4.0, 1.0), 0.0, DT) for _ in range(250)]
    assert all(sp.pos_enu_m is None for sp in log)
    check_limits(log, LIMITS)
    assert math.dist(vec(log[-1], "vel_enu_m_s"), (3.0, 4.0, 1.0)) < 1e-9
    # straight ramp: the velocity keeps the target's direction
    assert all(abs(vec(sp, "vel_enu_m_s")[0] * 4.0 - vec(sp, "vel_enu_m_s")[1] * 3.0) < 1e-9 for sp in log)
    # too fast a target is limited (horizontal norm, climb speed)
    log = [sm.update_velocity((30.0, 0.0, 30.0), 0.0, DT) for _ in range(500)]
    check_limits(log, LIMITS, start_acc=(0.0, 0.0, 0.0))
    assert vec(log[-1], "vel_enu_m_s") == pytest.approx((LIMITS.vel_xy_m_s, 0.0, LIMITS.vel_up_m_s))


def test_random_velocity_targets_respect_limits_and_converge() -> None:
    rng = random.Random(11)
    for _ in range(40):
        sm = smoother(vel_enu_m_s=(rng.uniform(-3, 3), rng.uniform(-3, 3), 0.0))
        log = []
        for k in range(600):
            if k % 40 == 0:
                tv = (rng.uniform(-7, 7), rng.uniform(-7, 7), rng.uniform(-4, 4))
            log.append(sm.update_velocity(tv, 0.0, DT))
        check_limits(log, LIMITS)
        tv = (rng.uniform(-3, 3), rng.uniform(-3, 3), rng.uniform(-1, 1))
        for _ in range(400):
            sp = sm.update_velocity(tv, 0.0, DT)
        assert math.dist(vec(sp, "vel_enu_m_s"), tv) < 1e-9
        assert max(map(abs, vec(sp, "acc_enu_m_s2"))) < 1e-9


# --- closed loop: the real cascade flies the smoothed setpoints ---------------------------------------------


class Smoothed:
    """A ``fly`` schedule that advances a smoother once per position-loop period (50 Hz)."""

    def __init__(self, sm: SetpointSmoother, target: Vec3, yaw: float = 0.0) -> None:
        p = ParamStore()
        self.sm, self.target, self.yaw = sm, target, yaw
        self.att_hz = p.get_int("LOOP_ATT_HZ")
        self.every = round(self.att_hz / p.get_int("LOOP_POS_HZ"))
        self.k = -1
        self.sp = TrajectorySetpoint(0)

    def __call__(self, t: float) -> TrajectorySetpoint:
        k = round(t * self.att_hz)
        if k // self.every != self.k:
            self.k = k // self.every
            self.sp = self.sm.update(
                self.target, self.yaw, self.every / self.att_hz, timestamp_us=round(t * 1e6)
            )
        return self.sp


def hovering(vehicle: Vehicle, pos: Vec3) -> PlantState:
    w = vehicle.hover_rotor_speed_rad_s
    return Plant(vehicle).initial_state(pos, rotor_speed_rad_s=(w, w, w, w))


@pytest.mark.slow
@pytest.mark.parametrize("frame", [Frame.X, Frame.PLUS], ids=["x", "plus"])
def test_closed_loop_100_m_reposition_tracks_the_smoothed_setpoint(frame: Frame) -> None:
    vehicle = load_builtin_vehicle(frame)
    start, target = (0.0, 0.0, 10.0), (60.0, 80.0, 10.0)
    schedule = Smoothed(smoother(start), target)
    log = fly(vehicle, schedule, 45.0, initial=hovering(vehicle, start))
    ticks = log[:: schedule.every]  # what the position PID saw
    # the PID never sees a step: its position error stays small
    assert max(math.dist(s.state.pos_enu_m, vec(s.setpoint, "pos_enu_m")) for s in ticks) < 2.0
    # horizontal tracking error, vehicle vs the smoothed setpoint
    track = max(
        math.hypot(s.state.pos_enu_m[0] - vec(s.setpoint, "pos_enu_m")[0],
                   s.state.pos_enu_m[1] - vec(s.setpoint, "pos_enu_m")[1])
        for s in ticks
    )  # fmt: skip
    assert track < 1.0
    along = [s.state.pos_enu_m[0] * 0.6 + s.state.pos_enu_m[1] * 0.8 for s in log]
    assert max(along) - 100.0 < 0.5  # overshoot
    assert max(abs(s.state.pos_enu_m[0] * 0.8 - s.state.pos_enu_m[1] * 0.6) for s in log) < 0.1
    assert max(abs(s.state.pos_enu_m[2] - 10.0) for s in log) < 0.1
    assert math.dist(log[-1].state.pos_enu_m, target) < 0.2
    assert not any(s.saturated for s in log)
