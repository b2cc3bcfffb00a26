"""The pure cascade stages: position PID (eq. 21–22), tilt (eq. 27–28), attitude laws (eq. 29–31)."""

from __future__ import annotations

import dataclasses
import math

import pytest

from autopilot.airframe import STANDARD_GRAVITY_M_S2 as G
from autopilot.airframe import Frame, load_builtin_vehicle
from autopilot.control.attitude import EulerAttitudePd, GeometricAttitude
from autopilot.control.cascade import Cascade, InvalidSetpointError
from autopilot.control.gains import AttitudeGains, PositionGains
from autopilot.control.position import PositionPid
from autopilot.control.tilt import euler_tilt, geometric_tilt
from autopilot.messages import AccelerationSetpoint, AttitudeSetpoint, TrajectorySetpoint, VehicleState
from autopilot.params import ParamStore
from autopilot.rotation import euler_to_quat, quat_multiply, quat_rotate, quat_to_euler, wrap_pi

VEHICLE = load_builtin_vehicle(Frame.X)


def pos_gains(**changes: object) -> PositionGains:
    return dataclasses.replace(PositionGains.from_params(ParamStore()), **changes)  # type: ignore[arg-type]


def att_gains(**changes: object) -> AttitudeGains:
    return dataclasses.replace(AttitudeGains.from_params(ParamStore()), **changes)  # type: ignore[arg-type]


# --- position PID -------------------------------------------------------------------------------


def test_pid_is_eq22_for_small_errors() -> None:
    g = pos_gains(kp=(1.0, 2.0, 3.0), kd=(4.0, 5.0, 6.0), ki=(0.0, 0.0, 0.0))
    pid = PositionPid(g)
    sp = TrajectorySetpoint(
        0, pos_enu_m=(0.1, -0.2, 0.05), vel_enu_m_s=(0.1, 0.0, 0.0), acc_enu_m_s2=(0.2, 0.1, -0.1)
    )
    state = VehicleState(0, pos_enu_m=(0.0, 0.0, 0.0), vel_enu_m_s=(0.0, 0.05, 0.01))
    out = pid.update(sp, state, 0.02)
    # ẍ_c = ẍ_d + K_d (ẋ_d − ẋ) + K_p (x_d − x)
    expected = (0.2 + 4.0 * 0.1 + 1.0 * 0.1, 0.1 + 5.0 * -0.05 + 2.0 * -0.2, -0.1 + 6.0 * -0.01 + 3.0 * 0.05)
    assert out.acc_enu_m_s2 == pytest.approx(expected)
    assert not out.saturated_xy and not out.saturated_z


def test_integrator_accumulates_within_band_and_is_bounded() -> None:
    g = pos_gains(ki=(0.0, 0.0, 1.0), int_band_m=0.5, int_lim_z_m_s2=0.3)
    pid = PositionPid(g)
    state = VehicleState(0)
    pid.update(TrajectorySetpoint(0, pos_enu_m=(0.0, 0.0, 0.2)), state, 0.1)
    assert pid.integrator_enu_m_s2[2] == pytest.approx(0.02)  # k_i e dt
    for _ in range(1000):
        pid.update(TrajectorySetpoint(0, pos_enu_m=(0.0, 0.0, 0.2)), state, 0.1)
    assert pid.integrator_enu_m_s2[2] == pytest.approx(0.3)
    pid.reset()
    pid.update(TrajectorySetpoint(0, pos_enu_m=(0.0, 0.0, 5.0)), state, 0.1)  # outside the band
    assert pid.integrator_enu_m_s2[2] == 0.0


def test_z_integrator_removes_steady_offset_of_wrong_mass() -> None:
    # GIVEN a plant 10 % heavier than the controller thinks (toy vertical double integrator)
    g = pos_gains()
    pid = PositionPid(g)
    z = v = 0.0
    dt = 0.02
    for _ in range(int(60 / dt)):
        acc = pid.update(
            TrajectorySetpoint(0, pos_enu_m=(0.0, 0.0, 0.3)), VehicleState(0, (0, 0, z), (0, 0, v)), dt
        )
        thrust_acc = (acc.acc_enu_m_s2[2] + G) / 1.1  # specific thrust on the real (heavier) vehicle
        v += (thrust_acc - G) * dt
        z += v * dt
    # THEN the integrator, on by default for z, brings it to the setpoint
    assert z == pytest.approx(0.3, abs=0.01)


@pytest.mark.parametrize("geometric", [False, True], ids=["euler", "geometric"])
def test_fifty_metre_error_asks_for_cruise_speed_and_limited_tilt(geometric: bool) -> None:
    g = pos_gains(geometric=geometric)
    pid = PositionPid(g)
    out = pid.update(TrajectorySetpoint(0, pos_enu_m=(50.0, -50.0, 50.0)), VehicleState(0), 0.02)
    ax, ay, az = out.acc_enu_m_s2
    assert out.saturated_xy and out.saturated_z
    assert az == pytest.approx(g.acc_up_max_m_s2)
    # what the selected law's tilt clamp lets through: eq. (27)'s √(φ²+θ²) ≤ tilt_max, or the exact tan
    ratio = math.tan(g.tilt_max_rad) if geometric else g.tilt_max_rad
    assert math.hypot(ax, ay) == pytest.approx((az + G) * ratio)
    assert pid.integrator_enu_m_s2 == (0.0, 0.0, 0.0)


def test_velocity_only_setpoint_has_no_position_term() -> None:
    pid = PositionPid(pos_gains())
    out = pid.update(
        TrajectorySetpoint(0, vel_enu_m_s=(1.0, 0.0, 0.0)), VehicleState(0, pos_enu_m=(9, 9, 9)), 0.02
    )
    assert out.acc_enu_m_s2 == pytest.approx((pos_gains().kd[0] * 1.0, 0.0, 0.0))


# --- anti-windup follows the tilt clamp that is applied ------------------------------------------

TILT_LAWS = [False, True]
TILT_LAW_IDS = ["euler", "geometric"]


def applied_tilt(att: AttitudeSetpoint, geometric: bool) -> float:
    """The angle each tilt law clamps: eq. (27)'s √(φ_d² + θ_d²), or the tilt of the geometric b₃."""
    if geometric:
        return math.acos(quat_rotate(att.q_enu_flu_d, (0.0, 0.0, 1.0))[2])
    roll, pitch, _ = quat_to_euler(att.q_enu_flu_d)
    return math.hypot(roll, pitch)


def pid_then_tilt(
    params: ParamStore, sp: TrajectorySetpoint, state: VehicleState
) -> tuple[AccelerationSetpoint, AttitudeSetpoint]:
    """One position-PID step and the tilt law ``ATT_LAW`` selects, as the cascade chains them."""
    g = PositionGains.from_params(params)
    acc = PositionPid(g).update(sp, state, 0.02)
    tilt_fn = geometric_tilt if params.get_int("ATT_LAW") == 1 else euler_tilt
    return acc, tilt_fn(acc, g.tilt_max_rad)


@pytest.mark.parametrize("geometric", TILT_LAWS, ids=TILT_LAW_IDS)
def test_setpoint_just_ahead_while_moving_away_fast_is_clamped_and_flagged(geometric: bool) -> None:
    # 0.3 m ahead while moving at −2.9 m/s: ẍ_c = 2.2·2.9 + 1.2·0.3 = 6.74 m/s², between eq. (27)'s
    # limit g·tilt_max = 5.99 and the exact g·tan(tilt_max) = 6.87 (tilt_max = 35°)
    params = ParamStore({"ATT_LAW": int(geometric)})
    tilt_max = math.radians(params.get("MPC_TILTMAX_AIR"))
    sp = TrajectorySetpoint(0, pos_enu_m=(0.3, 0.0, 10.0))
    state = VehicleState(0, pos_enu_m=(0.0, 0.0, 10.0), vel_enu_m_s=(-2.9, 0.0, 0.0))
    acc, att = pid_then_tilt(params, sp, state)
    clamped = applied_tilt(att, geometric) >= tilt_max - 1e-9
    if not geometric:  # eq. (27) asks for 39.4° of pitch here: clamped at 35°, and so flagged
        assert quat_to_euler(att.q_enu_flu_d)[1] == pytest.approx(tilt_max)
        assert clamped
    else:  # the exact law tilts atan(6.74/g) = 34.5°: neither clamped nor flagged
        assert not clamped
    assert acc.saturated_xy == clamped


@pytest.mark.parametrize("geometric", TILT_LAWS, ids=TILT_LAW_IDS)
def test_saturation_flag_is_set_exactly_while_the_applied_tilt_is_clamped(geometric: bool) -> None:
    # MPC_ACC_DOWN_MAX = 9 lets z̈_c + g fall below the division guard 0.1 g of eq. (27): the flag must
    # use the guarded specific thrust the clamp uses, too
    params = ParamStore({"ATT_LAW": int(geometric), "MPC_ACC_DOWN_MAX": 9.0})
    tilt_max = math.radians(params.get("MPC_TILTMAX_AIR"))
    flagged = 0
    for vz, z_d in ((0.0, 10.0), (1.5, 0.0), (-1.0, 12.0)):  # level, full descent command, climb
        for k in range(401):
            vx = -4.0 + 0.01 * k
            sp = TrajectorySetpoint(0, pos_enu_m=(0.3, 0.0, z_d))
            state = VehicleState(0, pos_enu_m=(0.0, 0.0, 10.0), vel_enu_m_s=(vx, 0.0, vz))
            acc, att = pid_then_tilt(params, sp, state)
            tilt = applied_tilt(att, geometric)
            assert tilt <= tilt_max + 1e-9
            if acc.saturated_xy:
                assert tilt == pytest.approx(tilt_max, abs=1e-9), (vx, vz)
                flagged += 1
            else:
                assert tilt < tilt_max - 1e-9, (vx, vz)
    assert 0 < flagged < 3 * 401  # both sides of the limit were visited


@pytest.mark.parametrize(("geometric", "vx"), [(False, -2.9), (True, -3.0)], ids=TILT_LAW_IDS)
def test_integrator_does_not_grow_while_the_applied_tilt_is_clamped(geometric: bool, vx: float) -> None:
    # a 0.3 m error (inside PC_I_BAND) with ẍ_c pushing further into the clamp: conditional integration
    # must hold the integrator for 5 s, whichever tilt law is flown
    params = ParamStore({"ATT_LAW": int(geometric)})
    tilt_max = math.radians(params.get("MPC_TILTMAX_AIR"))
    sp = TrajectorySetpoint(0, pos_enu_m=(0.3, 0.0, 10.0))
    cascade = Cascade(VEHICLE, params)
    clamped = VehicleState(0, pos_enu_m=(0.0, 0.0, 10.0), vel_enu_m_s=(vx, 0.0, 0.0))
    for _ in range(250):
        att = cascade.update_position(sp, clamped, 0.02)
        assert applied_tilt(att, geometric) == pytest.approx(tilt_max)
        assert cascade.position.integrator_enu_m_s2[0] == 0.0
    # the same error does integrate (k_i e t = 0.05 · 0.3 · 5) while the tilt is not clamped
    free = VehicleState(0, pos_enu_m=(0.0, 0.0, 10.0), vel_enu_m_s=(-1.0, 0.0, 0.0))
    for _ in range(250):
        att = cascade.update_position(sp, free, 0.02)
        assert applied_tilt(att, geometric) < tilt_max
    assert cascade.position.integrator_enu_m_s2[0] == pytest.approx(
        params.get("PC_X_I") * 0.3 * 5.0, rel=1e-9
    )


def test_a_parameter_change_of_att_law_moves_the_pid_limit_with_the_tilt_law() -> None:
    sp = TrajectorySetpoint(0, pos_enu_m=(0.3, 0.0, 10.0))
    state = VehicleState(0, pos_enu_m=(0.0, 0.0, 10.0), vel_enu_m_s=(-2.9, 0.0, 0.0))
    cascade = Cascade(VEHICLE, ParamStore())
    tilt_max = cascade.position_gains.tilt_max_rad
    assert applied_tilt(cascade.update_position(sp, state, 0.02), False) == pytest.approx(tilt_max)
    cascade.apply_params(ParamStore({"ATT_LAW": 1}))  # PARAM_SET in flight: the geometric law tilts less
    assert applied_tilt(cascade.update_position(sp, state, 0.02), True) < tilt_max
    assert cascade.position.integrator_enu_m_s2[0] > 0.0  # no longer clamped, so it integrates


# --- tilt ------------------------------------------------------------------------------------------


def test_eq27_sanity_check_at_zero_heading() -> None:
    acc = AccelerationSetpoint(0, (1.0, 0.5, 0.3), yaw_rad=0.0)
    att = euler_tilt(acc, math.radians(60))
    roll, pitch, yaw = quat_to_euler(att.q_enu_flu_d)
    assert pitch == pytest.approx(1.0 / (0.3 + G))  # θ_d = ẍ_c/(z̈_c + g)
    assert roll == pytest.approx(-0.5 / (0.3 + G))  # φ_d = −ÿ_c/(z̈_c + g)
    assert yaw == 0.0
    assert att.thrust_acc_enu_m_s2[2] == pytest.approx(0.3 + G)


@pytest.mark.parametrize("yaw", [0.0, 0.7, math.pi / 2, 2.5, -2.0, math.pi])
def test_eq27_tilts_toward_the_commanded_acceleration_at_any_heading(yaw: float) -> None:
    acc = AccelerationSetpoint(0, (0.6, -0.3, 0.0), yaw_rad=yaw)
    for tilt_fn in (euler_tilt, geometric_tilt):
        att = tilt_fn(acc, math.radians(60))
        z_b = quat_rotate(att.q_enu_flu_d, (0.0, 0.0, 1.0))
        # the horizontal part of the body z axis points along the commanded horizontal acceleration
        assert math.atan2(z_b[1], z_b[0]) == pytest.approx(math.atan2(-0.3, 0.6), abs=2e-3)
        yaw_out = quat_to_euler(att.q_enu_flu_d)[2]
        assert abs(wrap_pi(yaw_out - yaw)) < 1e-9


def test_geometric_tilt_aligns_body_z_with_thrust_exactly() -> None:
    acc = AccelerationSetpoint(0, (4.0, 3.0, 1.0), yaw_rad=0.3)
    att = geometric_tilt(acc, math.radians(60))
    z_b = quat_rotate(att.q_enu_flu_d, (0.0, 0.0, 1.0))
    t = (4.0, 3.0, 1.0 + G)
    n = math.sqrt(sum(c * c for c in t))
    assert z_b == pytest.approx(tuple(c / n for c in t), abs=1e-12)


@pytest.mark.parametrize("tilt_fn", [euler_tilt, geometric_tilt])
def test_tilt_clamp_holds_for_huge_accelerations(tilt_fn: object) -> None:
    clamp = math.radians(35)
    for ax, ay in ((100.0, 0.0), (0.0, -100.0), (70.0, 70.0), (-1e6, 3e5)):
        att = tilt_fn(AccelerationSetpoint(0, (ax, ay, 0.0), yaw_rad=1.0), clamp)  # type: ignore[operator]
        z_b = quat_rotate(att.q_enu_flu_d, (0.0, 0.0, 1.0))
        assert math.acos(z_b[2]) <= clamp + 1e-9


# --- attitude laws ------------------------------------------------------------------------------


def test_euler_pd_is_eq29_and_30() -> None:
    gains = att_gains(
        kp=(100.0, 90.0, 10.0), kd=(10.0, 9.0, 5.0), gyro_feedforward=False, tilt_compensation=False
    )
    law = EulerAttitudePd(VEHICLE, gains)
    sp = AttitudeSetpoint(0, euler_to_quat(0.1, -0.05, 0.2), (0.0, 0.0, G), (0.0, 0.0, 0.0))
    state = VehicleState(0, rate_flu_rad_s=(0.2, 0.0, -0.1))
    w = law.update(sp, state)
    ixx, iyy, izz = VEHICLE.inertia_kg_m2
    assert w.torque_flu_nm == pytest.approx(
        (ixx * (100 * 0.1 - 10 * 0.2), iyy * (90 * -0.05), izz * (10 * 0.2 + 5 * 0.1)), rel=1e-9
    )
    assert w.thrust_n == pytest.approx(VEHICLE.mass_kg * G)  # eq. (28)


def test_yaw_error_is_wrapped_the_short_way() -> None:
    law = EulerAttitudePd(VEHICLE, att_gains(kd=(0.0, 0.0, 0.0)))
    sp = AttitudeSetpoint(0, euler_to_quat(0.0, 0.0, math.radians(179)), (0.0, 0.0, G))
    w = law.update(sp, VehicleState(0, q_enu_flu=euler_to_quat(0.0, 0.0, math.radians(-179))))
    # from −179° to +179° is −2°, not +358°: negative yaw torque, small
    assert w.torque_flu_nm[2] == pytest.approx(
        VEHICLE.inertia_kg_m2[2] * att_gains().kp[2] * math.radians(-2)
    )


def test_gyroscopic_feedforward_adds_omega_cross_I_omega() -> None:
    rates = (1.0, -2.0, 3.0)
    on = EulerAttitudePd(VEHICLE, att_gains(kd=(0, 0, 0), gyro_feedforward=True))
    off = EulerAttitudePd(VEHICLE, att_gains(kd=(0, 0, 0), gyro_feedforward=False))
    sp = AttitudeSetpoint(0, euler_to_quat(0, 0, 0), (0.0, 0.0, G))
    state = VehicleState(0, rate_flu_rad_s=rates)
    d = [
        a - b
        for a, b in zip(on.update(sp, state).torque_flu_nm, off.update(sp, state).torque_flu_nm, strict=True)
    ]
    ixx, iyy, izz = VEHICLE.inertia_kg_m2
    p, q, r = rates
    assert d == pytest.approx([q * r * (izz - iyy), p * r * (ixx - izz), p * q * (iyy - ixx)])


def test_tilt_compensation_divides_by_cos_roll_cos_pitch() -> None:
    law = EulerAttitudePd(VEHICLE, att_gains(tilt_compensation=True))
    state = VehicleState(0, q_enu_flu=euler_to_quat(0.3, 0.2, 0.0))
    sp = AttitudeSetpoint(0, state.q_enu_flu, (0.0, 0.0, G))
    assert law.update(sp, state).thrust_n == pytest.approx(
        VEHICLE.mass_kg * G / (math.cos(0.3) * math.cos(0.2))
    )


def test_geometric_law_agrees_in_sign_with_euler_pd_near_hover() -> None:
    euler = EulerAttitudePd(VEHICLE, att_gains())
    geo = GeometricAttitude(VEHICLE, att_gains())
    for d in ((0.05, 0.0, 0.0), (0.0, -0.05, 0.0), (0.0, 0.0, 0.05)):
        sp = AttitudeSetpoint(0, euler_to_quat(*d), (0.0, 0.0, G))
        te = euler.update(sp, VehicleState(0)).torque_flu_nm
        tg = geo.update(sp, VehicleState(0)).torque_flu_nm
        assert te == pytest.approx(tg, rel=0.01, abs=1e-9)  # small errors: sin(e) ≈ e


def test_geometric_zero_error_zero_torque() -> None:
    q = euler_to_quat(0.5, -0.4, 2.0)
    w = GeometricAttitude(VEHICLE, att_gains()).update(
        AttitudeSetpoint(0, q, (0.0, 0.0, G)), VehicleState(0, q_enu_flu=q)
    )
    assert w.torque_flu_nm == pytest.approx((0.0, 0.0, 0.0), abs=1e-12)


def test_geometric_attitude_error_is_two_sin_half_angle_about_the_error_axis() -> None:
    # R = R_d exp(α n^) with a general axis n (tilt and heading): e_R = 2 sin(α/2) n, so with Ω = 0,
    # τ = −I k_R e_R (the yaw part is below its rate limit here)
    q_d = euler_to_quat(0.2, -0.1, 1.0)
    n = (0.48, -0.6, 0.64)
    for alpha in (0.01, 0.3):
        h = 0.5 * alpha
        q = quat_multiply(q_d, (math.cos(h), n[0] * math.sin(h), n[1] * math.sin(h), n[2] * math.sin(h)))
        w = GeometricAttitude(VEHICLE, att_gains()).update(
            AttitudeSetpoint(0, q_d, (0.0, 0.0, G)), VehicleState(0, q_enu_flu=q)
        )
        g = att_gains()
        expected = tuple(
            -i * k * 2.0 * math.sin(h) * c for i, k, c in zip(VEHICLE.inertia_kg_m2, g.geo_kr, n, strict=True)
        )
        assert w.torque_flu_nm == pytest.approx(expected, rel=1e-9, abs=1e-15)


@pytest.mark.parametrize(
    ("yaw", "yaw_d"),
    [
        (0.0, 3.0),  # 3.0 rad to the left: the short way is +z
        (0.0, -3.0),
        (2.0, 2.0 - 3.0),
        (-2.5, 0.5),  # 3.0 rad across ±π
        (0.0, math.pi),  # exactly π: either way is as short; the Euler law turns +z, so must this
        (0.7, 0.7 + math.pi),
        (0.7, 0.7 - math.pi),  # the same attitude setpoint as 0.7 + π
        (-1.2, -1.2 + math.pi),
    ],
)
def test_geometric_law_turns_large_heading_errors_the_short_way_like_the_euler_law(
    yaw: float, yaw_d: float
) -> None:
    # Lee et al.'s e_R = sin(α) n gave 0.125 N·m at 3.0 rad and 0 at π: a 180° step never turned
    sp = AttitudeSetpoint(0, euler_to_quat(0.0, 0.0, yaw_d), (0.0, 0.0, G))
    state = VehicleState(0, q_enu_flu=euler_to_quat(0.0, 0.0, yaw))
    euler = EulerAttitudePd(VEHICLE, att_gains()).update(sp, state).torque_flu_nm
    geo = GeometricAttitude(VEHICLE, att_gains()).update(sp, state).torque_flu_nm
    short_way = math.copysign(1.0, wrap_pi(yaw_d - yaw))  # wrap_pi(±π) = +π: +z at exactly π
    assert math.copysign(1.0, euler[2]) == short_way
    assert math.copysign(1.0, geo[2]) == short_way
    # both ask for the yaw-rate limit: the same yaw torque I_zz k_d MC_YAWRATE_MAX (equal default gains)
    g = att_gains()
    limit = VEHICLE.inertia_kg_m2[2] * g.geo_kw[2] * g.yaw_rate_max_rad_s
    assert abs(geo[2]) == pytest.approx(limit, rel=1e-9)
    assert geo[2] == pytest.approx(euler[2], rel=1e-9)
    assert geo[0] == pytest.approx(0.0, abs=1e-12) and geo[1] == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize("yaw_d", [3.0, math.pi])
def test_geometric_law_large_heading_error_asks_for_the_yaw_rate_limit_not_more(yaw_d: float) -> None:
    g = att_gains()
    sp = AttitudeSetpoint(0, euler_to_quat(0.0, 0.0, yaw_d), (0.0, 0.0, G))
    law = GeometricAttitude(VEHICLE, g)
    # turning the short way at MC_YAWRATE_MAX: no more yaw torque (the rate is bounded) ...
    at_limit = VehicleState(0, rate_flu_rad_s=(0.0, 0.0, g.yaw_rate_max_rad_s))
    assert law.update(sp, at_limit).torque_flu_nm[2] == pytest.approx(0.0, abs=1e-12)
    # ... and faster than it: braking
    beyond = VehicleState(0, rate_flu_rad_s=(0.0, 0.0, 1.5 * g.yaw_rate_max_rad_s))
    assert law.update(sp, beyond).torque_flu_nm[2] < 0.0


# --- the cascade refuses NaN/Inf ----------------------------------------------------------------


@pytest.mark.parametrize(
    "bad",
    [
        TrajectorySetpoint(0, pos_enu_m=(math.nan, 0.0, 1.0)),
        TrajectorySetpoint(0, pos_enu_m=(0.0, 0.0, 1.0), vel_enu_m_s=(0.0, math.inf, 0.0)),
        TrajectorySetpoint(0, pos_enu_m=(0.0, 0.0, 1.0), acc_enu_m_s2=(0.0, 0.0, -math.inf)),
        TrajectorySetpoint(0, pos_enu_m=(0.0, 0.0, 1.0), yaw_rad=math.nan),
        TrajectorySetpoint(0, pos_enu_m=(0.0, 0.0, 1.0), yaw_rate_rad_s=math.inf),
    ],
)
def test_non_finite_setpoints_never_reach_the_mixer(bad: TrajectorySetpoint) -> None:
    cascade = Cascade(VEHICLE, ParamStore())
    good = TrajectorySetpoint(0, pos_enu_m=(0.0, 0.0, 0.2))
    state = VehicleState(0)
    att = cascade.update_position(good, state, 0.02)
    integ = cascade.position.integrator_enu_m_s2
    with pytest.raises(InvalidSetpointError, match="not finite"):
        cascade.update_position(bad, state, 0.02)
    assert cascade.position.integrator_enu_m_s2 == integ  # nothing was updated
    cmd = cascade.update_attitude(att, state)  # the last valid setpoint still flies
    assert all(math.isfinite(f) for f in cmd.thrust_n + cmd.speed_rad_s)


def test_non_finite_state_is_refused() -> None:
    cascade = Cascade(VEHICLE, ParamStore())
    with pytest.raises(InvalidSetpointError, match="state"):
        cascade.update_position(
            TrajectorySetpoint(0, pos_enu_m=(0, 0, 1)), VehicleState(0, pos_enu_m=(math.nan, 0, 0)), 0.02
        )
