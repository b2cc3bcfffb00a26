"""The SITL plant ``sitl.dynamics.Plant`` against the seed's physics (steps 2–9, eq. 5, 7, 9–19, Limitations).

The oracle for the rigid-body part is an independent implementation, in this file, of the seed's
12-state Euler-angle model (eq. 5 kinematics, eq. 14–16 translation, eq. 17–19 rotation, rotor torques
from eq. 7, 9 and 10 typed in per layout), integrated with ``scipy.integrate.solve_ivp``. It shares no
code with the plant, which integrates a quaternion with the effectiveness matrix of the rotor table.
The Limitations options are checked against closed-form solutions or balances worked out here.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from functools import cache

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from autopilot.airframe import STANDARD_GRAVITY_M_S2, Frame, PlantOptions, Vehicle, load_builtin_vehicle
from autopilot.rotation import euler_to_matrix, euler_to_quat, quat_to_matrix
from sitl.dynamics import Plant, PlantState

G = STANDARD_GRAVITY_M_S2
FRAMES = [Frame.PLUS, Frame.X]
FRAME_IDS = ["plus", "x"]
ALL_OFF = PlantOptions(
    motor_lag=False, rotor_gyro=False, drag=False, wind=False, ground_contact=False, battery_sag=False
)
# ixx ≠ iyy ≠ izz, so every gyroscopic coupling term of eq. (17)–(19) is non-zero (the builtin airframes
# have ixx = iyy, which makes the (ixx − iyy) p q term of eq. 19 vanish); satisfies the triangle inequality.
ASYMMETRIC_INERTIA = (0.021, 0.034, 0.047)

Vec4 = tuple[float, float, float, float]
Rhs = Callable[[float, Sequence[float]], list[float]]


@cache
def builtin(frame: Frame) -> Vehicle:
    return load_builtin_vehicle(frame)


def vehicle_with(frame: Frame, options: PlantOptions = ALL_OFF, **changes: object) -> Vehicle:
    """A builtin vehicle with the given model options (and any other field replaced)."""
    return dataclasses.replace(builtin(frame), options=options, **changes)  # type: ignore[arg-type]


def hover(vehicle: Vehicle) -> float:
    return vehicle.hover_rotor_speed_rad_s


def scaled(w: float, factors: Sequence[float]) -> Vec4:
    return (w * factors[0], w * factors[1], w * factors[2], w * factors[3])


def wrapped(angle: float) -> float:
    return math.remainder(angle, 2.0 * math.pi)


# ---------------------------------------------------------------------------------------------------
# The seed's 12-state model, written out independently from the seed's equations
# ---------------------------------------------------------------------------------------------------


def seed_wrench(vehicle: Vehicle, w: Sequence[float]) -> tuple[float, float, float, float]:
    """(ΣF, τx, τy, τz) from eq. (6), (7), (9)–(10) of the seed, per layout."""
    kf, km, l = vehicle.kf_n_s2, vehicle.km_nm_s2, vehicle.moment_arm_m
    F1, F2, F3, F4 = (kf * wi * wi for wi in w)  # eq. (6)
    if vehicle.frame is Frame.PLUS:
        tau_x = l * (F2 - F4)  # (9+)
        tau_y = l * (-F1 + F3)  # (10+)
    else:
        tau_x = l * (F1 - F2 - F3 + F4)  # (9x)
        tau_y = l * (-F1 - F2 + F3 + F4)  # (10x)
    tau_z = km / kf * (F1 - F2 + F3 - F4)  # (7)
    return F1 + F2 + F3 + F4, tau_x, tau_y, tau_z


def seed_rhs(vehicle: Vehicle, w: Sequence[float]) -> Rhs:
    """ẏ of the seed's state (x, y, z, ẋ, ẏ, ż, φ, θ, ψ, p, q, r) with rotor speeds ``w`` held."""
    m = vehicle.mass_kg
    ixx, iyy, izz = vehicle.inertia_kg_m2
    thrust, tau_x, tau_y, tau_z = seed_wrench(vehicle, w)

    def rhs(_t: float, s: Sequence[float]) -> list[float]:
        _, _, _, vx, vy, vz, phi, theta, psi, p, q, r = s
        sf, cf = math.sin(phi), math.cos(phi)
        st, ct, tt = math.sin(theta), math.cos(theta), math.tan(theta)
        sp, cp = math.sin(psi), math.cos(psi)
        return [
            vx,
            vy,
            vz,
            thrust / m * (sf * sp + st * cf * cp),  # (14)
            thrust / m * (-sf * cp + sp * st * cf),  # (15)
            thrust / m * cf * ct - G,  # (16)
            p + sf * tt * q + cf * tt * r,  # (5), row 1
            cf * q - sf * r,  # (5), row 2
            (sf * q + cf * r) / ct,  # (5), row 3
            ((iyy - izz) * q * r + tau_x) / ixx,  # (17)
            ((izz - ixx) * p * r + tau_y) / iyy,  # (18)
            ((ixx - iyy) * p * q + tau_z) / izz,  # (19)
        ]

    return rhs


@pytest.mark.parametrize("inertia", [None, ASYMMETRIC_INERTIA], ids=["builtin_inertia", "asym_inertia"])
@pytest.mark.parametrize("frame", FRAMES, ids=FRAME_IDS)
def test_attitude_matches_seed_euler_model(frame: Frame, inertia: tuple[float, float, float] | None) -> None:
    changes = {} if inertia is None else {"inertia_kg_m2": inertia}
    vehicle = vehicle_with(frame, ALL_OFF, **changes)
    w = scaled(hover(vehicle), (1.015, 0.99, 1.01, 0.98))  # unequal: roll, pitch and yaw torque at once
    pos0, vel0 = (1.0, 2.0, 50.0), (0.5, -0.3, 0.2)
    euler0, rate0 = (0.25, -0.15, 0.5), (0.6, -0.5, 2.0)
    duration, n_samples = 4.0, 40
    times = np.linspace(0.0, duration, n_samples + 1)
    sol = solve_ivp(
        seed_rhs(vehicle, w),
        (0.0, duration),
        [*pos0, *vel0, *euler0, *rate0],
        method="DOP853",
        rtol=1e-10,
        atol=1e-12,
        t_eval=times,
    )
    assert sol.success
    ref = sol.y
    # The premise: a real tumble (yaw turns more than once, rates of several rad/s) that stays far
    # from gimbal lock, where eq. (5) is well conditioned.
    assert np.abs(ref[7]).max() < math.radians(45.0)
    assert ref[8].max() - ref[8].min() > 2.0 * math.pi
    assert np.abs(ref[9:12]).max() > 3.0

    plant = Plant(vehicle)  # default 1 ms RK4 sub-step
    state = plant.initial_state(
        pos0, q_enu_flu=euler_to_quat(*euler0), vel_enu_m_s=vel0, rate_flu_rad_s=rate0
    )
    # Tolerances. Both models are exact descriptions of the same motion, so they may differ only by
    # integration error. The plant's RK4 at h = 1 ms with |ω| ≲ 4 rad/s has a local attitude error of
    # order (|ω| h)⁵/120 ≈ 1e-14 rad, i.e. ~1e-10 rad after 4000 steps (measured: ~3e-10 rad, ~3e-11
    # rad/s, ~2e-9 m on a 50 m trajectory); solve_ivp at rtol 1e-10 contributes the same order. The
    # bounds below leave a ~30x margin for that, while any wrong sign, swapped axis or missing term of
    # eq. (5), (14)-(19) changes the result by 1e-2..1 within the 4 s.
    tol_angle, tol_rate, tol_pos, tol_vel = 1e-8, 1e-8, 1e-7, 1e-8
    for k in range(1, n_samples + 1):
        state = plant.advance(state, w, duration / n_samples)
        assert state.time_us == round(times[k] * 1e6)
        phi, theta, psi = state.euler_rad
        for got, want in zip((phi, theta, psi), ref[6:9, k], strict=True):
            assert abs(wrapped(got - want)) < tol_angle
        assert np.allclose(state.rate_flu_rad_s, ref[9:12, k], rtol=0.0, atol=tol_rate)
        assert np.allclose(state.pos_enu_m, ref[0:3, k], rtol=0.0, atol=tol_pos)
        assert np.allclose(state.vel_enu_m_s, ref[3:6, k], rtol=0.0, atol=tol_vel)


# ---------------------------------------------------------------------------------------------------
# Integrator
# ---------------------------------------------------------------------------------------------------


def test_rk4_error_falls_sixteenfold_when_substep_halves() -> None:
    options = PlantOptions(motor_lag=True, rotor_gyro=True, drag=False, wind=False, ground_contact=False)
    vehicle = vehicle_with(Frame.X, options)
    wh = hover(vehicle)
    commands = [  # a zero-order-hold sequence: each segment is smooth, the lag makes it dynamic
        scaled(wh, (1.05, 0.95, 1.0, 0.97)),
        scaled(wh, (0.9, 1.1, 1.0, 1.05)),
        scaled(wh, (1.0, 1.0, 1.0, 1.0)),
        scaled(wh, (1.1, 1.0, 0.9, 1.0)),
    ]

    def run(substep_s: float) -> np.ndarray:
        plant = Plant(vehicle, substep_s=substep_s)
        state = plant.initial_state(
            (0.0, 0.0, 20.0),
            q_enu_flu=euler_to_quat(0.2, -0.1, 0.3),
            vel_enu_m_s=(1.0, 0.0, 0.0),
            rate_flu_rad_s=(0.5, -0.3, 1.0),
            rotor_speed_rad_s=scaled(wh, (0.8, 0.8, 0.8, 0.8)),
        )
        out = []
        for cmd in commands:
            state = plant.advance(state, cmd, 0.25)
            out.append(state.flat()[:17])
        return np.array(out)

    h = 0.004  # h/T_m = 0.2: inside RK4's asymptotic range, errors far above round-off
    reference = run(h / 16.0)  # its own error is 16⁴ times smaller than that of run(h)
    coarse, fine = run(h), run(h / 2.0)
    groups = {
        "pos": slice(0, 3),
        "vel": slice(3, 6),
        "quat": slice(6, 10),
        "rate": slice(10, 13),
        "rotor": slice(13, 17),
    }
    for name, cols in groups.items():
        e_coarse = np.abs(coarse[:, cols] - reference[:, cols]).max()
        e_fine = np.abs(fine[:, cols] - reference[:, cols]).max()
        assert e_fine > 1e-12, name  # well above round-off, so the ratio means something
        assert 12.0 < e_coarse / e_fine < 20.0, (name, e_coarse, e_fine)


# ---------------------------------------------------------------------------------------------------
# Equilibrium and torque signs
# ---------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("yaw", [0.0, 0.7])
@pytest.mark.parametrize("frame", FRAMES, ids=FRAME_IDS)
def test_hover_equilibrium(frame: Frame, yaw: float) -> None:
    vehicle = builtin(frame)  # the vehicle file's own options: lag, rotor gyro, drag, ground contact
    plant = Plant(vehicle)
    wh = hover(vehicle)
    start = plant.initial_state((3.0, -4.0, 10.0), yaw_rad=yaw, rotor_speed_rad_s=(wh, wh, wh, wh))
    end = plant.advance(start, (wh, wh, wh, wh), 10.0)
    assert end.time_us == 10_000_000
    assert math.dist(end.pos_enu_m, start.pos_enu_m) < 1e-9
    assert max(abs(v) for v in end.vel_enu_m_s) < 1e-9
    assert max(abs(v) for v in end.rate_flu_rad_s) < 1e-12
    assert np.allclose(end.q_enu_flu, start.q_enu_flu, rtol=0.0, atol=1e-12)
    assert np.allclose(end.rotor_speed_rad_s, (wh,) * 4, rtol=0.0, atol=1e-9)
    assert not end.on_ground
    assert np.allclose(end.specific_force_flu_m_s2, (0.0, 0.0, G), rtol=0.0, atol=1e-12)


def level_state(plant: Plant, w: Sequence[float]) -> PlantState:
    """Level, at rest, in the air, rotor speeds already at ``w`` (so lag or not, ``w`` is in effect)."""
    return plant.initial_state((0.0, 0.0, 10.0), rotor_speed_rad_s=(w[0], w[1], w[2], w[3]))


# (frame, rotors raised, body axis that must accelerate with the sign of the change, axes that must not)
SIGN_CASES = [
    (Frame.PLUS, (2,), "p", "q"),  # step 19: the rotor on +y_b (it is CCW, so it also yaws)
    (Frame.X, (1, 4), "p", "qr"),  # step 19: the pair on +y_b, one CW and one CCW
    (Frame.PLUS, (3,), "q", "p"),  # step 19: the rear rotor (CW, so it also yaws)
    (Frame.X, (3, 4), "q", "pr"),  # step 19: the rear pair
    (Frame.PLUS, (1, 3), "r", "pq"),  # eq. (7): the clockwise rotors yaw the airframe +z_b
    (Frame.X, (1, 3), "r", "pq"),
]


@pytest.mark.parametrize(
    ("frame", "raised", "axis", "still"),
    SIGN_CASES,
    ids=[f"{f.name}-{''.join(map(str, r))}-{a}" for f, r, a, _ in SIGN_CASES],
)
def test_torque_signs(frame: Frame, raised: tuple[int, ...], axis: str, still: str) -> None:
    vehicle = builtin(frame)
    plant = Plant(vehicle)
    wh = hover(vehicle)
    ixx, iyy, izz = vehicle.inertia_kg_m2
    for delta in (+0.05, -0.05):
        w = [wh * (1.0 + delta) if i + 1 in raised else wh for i in range(4)]
        cmd: Vec4 = (w[0], w[1], w[2], w[3])
        d = plant.derivative(level_state(plant, cmd), cmd)
        accel = {"p": d[10], "q": d[11], "r": d[12]}
        assert accel[axis] != 0.0
        assert math.copysign(1.0, accel[axis]) == math.copysign(1.0, delta)
        for other in still:
            assert abs(accel[other]) < 1e-12
        # magnitude from the seed's torques, eq. (17)-(19) at rest
        _, tau_x, tau_y, tau_z = seed_wrench(vehicle, cmd)
        expected = (tau_x / ixx, tau_y / iyy, tau_z / izz)
        assert (d[10], d[11], d[12]) == pytest.approx(expected, rel=1e-12, abs=1e-12)


def test_x_has_sqrt2_more_roll_authority_than_plus() -> None:
    """Seed step 8: at equal L and per-motor ΔF, τx(X)/τx(+) = √2."""
    ratios = []
    for frame, up, down in ((Frame.PLUS, (2,), (4,)), (Frame.X, (1, 4), (2, 3))):
        vehicle = builtin(frame)
        plant = Plant(vehicle)
        wh = hover(vehicle)
        df = 0.3  # N
        f0 = vehicle.kf_n_s2 * wh * wh
        w = [wh] * 4
        for i in up:
            w[i - 1] = math.sqrt((f0 + df) / vehicle.kf_n_s2)
        for i in down:
            w[i - 1] = math.sqrt((f0 - df) / vehicle.kf_n_s2)
        cmd: Vec4 = (w[0], w[1], w[2], w[3])
        dp = plant.derivative(level_state(plant, cmd), cmd)[10]
        ratios.append(dp * vehicle.inertia_kg_m2[0])
    assert ratios[0] == pytest.approx(2.0 * 0.25 * 0.3, rel=1e-9)  # 2 L ΔF (11+)
    assert ratios[1] / ratios[0] == pytest.approx(math.sqrt(2.0), rel=1e-9)


# ---------------------------------------------------------------------------------------------------
# Limitations: motor lag
# ---------------------------------------------------------------------------------------------------


def test_motor_lag_reaches_63_percent_at_time_constant() -> None:
    vehicle = vehicle_with(Frame.X, PlantOptions(motor_lag=True, ground_contact=True, drag=False))
    tau = vehicle.motor_time_constant_s
    plant = Plant(vehicle)
    cmd: Vec4 = (600.0, 600.0, 600.0, 600.0)  # below hover: the vehicle stays on the ground
    state = plant.initial_state()
    dt = tau / 200.0
    crossing = None
    prev_t, prev_w = 0.0, 0.0
    for k in range(1, 1001):
        state = plant.advance(state, cmd, dt)
        w = state.rotor_speed_rad_s[0]
        assert state.rotor_speed_rad_s == (w, w, w, w)
        if crossing is None and w >= (1.0 - math.exp(-1.0)) * cmd[0]:
            crossing = prev_t + (k * dt - prev_t) * ((1.0 - math.exp(-1.0)) * cmd[0] - prev_w) / (w - prev_w)
        if k == 200:  # t = T_m exactly: ω = ω_cmd (1 − e⁻¹)
            assert w / cmd[0] == pytest.approx(1.0 - math.exp(-1.0), rel=1e-6)
        prev_t, prev_w = k * dt, w
        # first-order step response everywhere, ω(t) = ω_cmd (1 − e^{−t/T})
        assert w == pytest.approx(cmd[0] * (1.0 - math.exp(-k * dt / tau)), rel=1e-6)
    assert crossing is not None
    assert crossing == pytest.approx(tau, rel=0.02)
    assert state.rotor_speed_rad_s[0] == pytest.approx(cmd[0] * (1.0 - math.exp(-5.0)), rel=1e-6)


def test_motor_lag_off_means_rotor_speed_is_the_command() -> None:
    plant = Plant(vehicle_with(Frame.X, ALL_OFF))
    state = plant.initial_state((0.0, 0.0, 10.0))
    cmd: Vec4 = (500.0, 600.0, 700.0, 800.0)
    after = plant.advance(state, cmd, 0.001)
    assert after.rotor_speed_rad_s == cmd
    assert plant.derivative(state, cmd)[13:17] == (0.0, 0.0, 0.0, 0.0)


# ---------------------------------------------------------------------------------------------------
# Limitations: rotor gyroscopic torque
# ---------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("frame", FRAMES, ids=FRAME_IDS)
def test_rotor_gyro_torque_sign_and_magnitude(frame: Frame) -> None:
    on = Plant(vehicle_with(frame, PlantOptions(motor_lag=False, rotor_gyro=True, drag=False)))
    off = Plant(vehicle_with(frame, PlantOptions(motor_lag=False, rotor_gyro=False, drag=False)))
    vehicle = on.vehicle
    jr = vehicle.rotor_inertia_kg_m2
    ixx, iyy, _ = vehicle.inertia_kg_m2
    # pairs {1,3} and {2,4} equal: no roll or pitch torque from thrust on either frame, only yaw
    w: Vec4 = (700.0, 850.0, 700.0, 850.0)
    omega_r = -w[0] + w[1] - w[2] + w[3]  # net spin along +z_b (rotors 1, 3 clockwise)
    assert omega_r > 0.0
    for rate in ((1.3, 0.0, 0.0), (0.0, -0.8, 0.0), (0.4, 0.7, 0.0)):
        state = on.initial_state((0.0, 0.0, 10.0), rate_flu_rad_s=rate, rotor_speed_rad_s=w)
        d_on, d_off = on.derivative(state, w), off.derivative(state, w)
        p, q, _ = rate
        # τ_g = −J_r Ω_r (ω × ẑ_b) = −J_r Ω_r (q, −p, 0)
        gyro_p = (d_on[10] - d_off[10]) * ixx
        gyro_q = (d_on[11] - d_off[11]) * iyy
        assert gyro_p == pytest.approx(-jr * omega_r * q, rel=1e-9, abs=1e-15)
        assert gyro_q == pytest.approx(jr * omega_r * p, rel=1e-9, abs=1e-15)
        assert d_on[12] == d_off[12]
        if p > 0.0:
            assert d_on[11] > d_off[11]  # a positive roll rate pitches the body up (+J_r Ω_r p)
    # balanced rotors (Ω_r = 0) carry no net angular momentum, hence no gyroscopic torque
    wb: Vec4 = (800.0, 800.0, 800.0, 800.0)
    state = on.initial_state((0.0, 0.0, 10.0), rate_flu_rad_s=(1.0, -2.0, 0.5), rotor_speed_rad_s=wb)
    assert on.derivative(state, wb)[10:13] == pytest.approx(off.derivative(state, wb)[10:13], abs=1e-15)


# ---------------------------------------------------------------------------------------------------
# Limitations: drag and wind
# ---------------------------------------------------------------------------------------------------


def drag_force_flu(vehicle: Vehicle, v_rel_flu: Sequence[float]) -> np.ndarray:
    """Body-axis drag of the vehicle file: ``F = −d ∘ v − c ∘ v |v|`` (``|v|`` the air speed)."""
    v = np.asarray(v_rel_flu, dtype=float)
    d = np.asarray(vehicle.drag_linear_n_per_m_s)
    c = np.asarray(vehicle.drag_quadratic_n_per_m2_s2)
    return np.asarray(-d * v - c * v * float(np.linalg.norm(v)))


def decaying_speed(s0: float, a: float, b: float, t: float) -> float:
    """Closed form of ``ṡ = −a s − b s²`` from ``s(0) = s0`` (linear plus quadratic drag)."""
    e = math.exp(-a * t)
    return a * s0 * e / (a + b * s0 * (1.0 - e))


@pytest.mark.parametrize("frame", FRAMES, ids=FRAME_IDS)
def test_drag_acceleration_at_one_instant(frame: Frame) -> None:
    options = PlantOptions(motor_lag=False, rotor_gyro=False, drag=True, ground_contact=False)
    vehicle = vehicle_with(frame, options)
    plant = Plant(vehicle)
    euler = (0.3, -0.2, 1.1)
    vel = (4.0, -2.5, 1.5)
    w = scaled(hover(vehicle), (1.0, 1.0, 1.0, 1.0))
    state = plant.initial_state(
        (0.0, 0.0, 10.0), q_enu_flu=euler_to_quat(*euler), vel_enu_m_s=vel, rotor_speed_rad_s=w
    )
    R = np.array(euler_to_matrix(*euler)).reshape(3, 3)
    f_drag = drag_force_flu(vehicle, R.T @ np.array(vel))
    thrust = 4.0 * vehicle.kf_n_s2 * w[0] ** 2
    expected = (R @ (f_drag + np.array([0.0, 0.0, thrust]))) / vehicle.mass_kg - np.array([0.0, 0.0, G])
    got = plant.derivative(state, w)[3:6]
    assert np.allclose(got, expected, rtol=1e-12, atol=1e-12)
    # an ideal accelerometer reads the non-gravitational force: thrust plus drag, in FLU
    specific = (f_drag + np.array([0.0, 0.0, thrust])) / vehicle.mass_kg
    assert np.allclose(state.specific_force_flu_m_s2, specific, rtol=1e-12, atol=1e-12)
    # drag opposes the air-relative motion: it takes power out
    assert float(np.dot(R @ f_drag, vel)) < 0.0
    # drag acts at the centre of mass: no torque
    assert plant.derivative(state, w)[10:13] == (0.0, 0.0, 0.0)


def test_drag_is_isotropic_about_z_for_a_symmetric_airframe() -> None:
    """Equal x and y coefficients: the drag on a given horizontal velocity cannot depend on heading."""
    options = PlantOptions(motor_lag=False, rotor_gyro=False, drag=True, ground_contact=False)
    vehicle = vehicle_with(Frame.X, options)
    assert vehicle.drag_linear_n_per_m_s[0] == vehicle.drag_linear_n_per_m_s[1]
    assert vehicle.drag_quadratic_n_per_m2_s2[0] == vehicle.drag_quadratic_n_per_m2_s2[1]
    plant = Plant(vehicle)
    w = scaled(hover(vehicle), (1.0, 1.0, 1.0, 1.0))
    vel = (6.0, 0.0, 0.0)
    decel = []
    for yaw in (0.0, math.pi / 8.0, math.pi / 4.0, 1.0, math.pi / 2.0):
        state = plant.initial_state((0.0, 0.0, 10.0), yaw_rad=yaw, vel_enu_m_s=vel)
        ax, ay, az = plant.derivative(state, w)[3:6]
        assert abs(ay) < 1e-12  # straight against the velocity
        assert abs(az) < 1e-12
        decel.append(ax)
    assert decel == pytest.approx([decel[0]] * len(decel), rel=1e-12)
    d, c = vehicle.drag_linear_n_per_m_s[0], vehicle.drag_quadratic_n_per_m2_s2[0]
    assert decel[0] == pytest.approx(-(d * 6.0 + c * 36.0) / vehicle.mass_kg, rel=1e-12)


def test_drag_decelerates_level_flight_as_closed_form() -> None:
    options = PlantOptions(motor_lag=True, rotor_gyro=True, drag=True, ground_contact=False)
    vehicle = vehicle_with(Frame.X, options)
    plant = Plant(vehicle, substep_s=0.004)  # rotation-free, smooth: a coarse step is accurate
    wh = hover(vehicle)
    heading = math.radians(30.0)  # velocity 30° off the nose: both body axes carry drag
    s0 = 8.0
    state = plant.initial_state(
        (0.0, 0.0, 30.0),
        vel_enu_m_s=(s0 * math.cos(heading), s0 * math.sin(heading), 0.0),
        rotor_speed_rad_s=(wh, wh, wh, wh),
    )
    a = vehicle.drag_linear_n_per_m_s[0] / vehicle.mass_kg
    b = vehicle.drag_quadratic_n_per_m2_s2[0] / vehicle.mass_kg
    prev = s0
    for k in range(1, 11):
        state = plant.advance(state, (wh, wh, wh, wh), 0.5)
        vx, vy, vz = state.vel_enu_m_s
        speed = math.hypot(vx, vy)
        assert speed < prev
        prev = speed
        assert speed == pytest.approx(decaying_speed(s0, a, b, 0.5 * k), rel=1e-8)
        assert math.atan2(vy, vx) == pytest.approx(heading, abs=1e-12)  # straight line
        assert abs(vz) < 1e-12
        assert state.pos_enu_m[2] == pytest.approx(30.0, abs=1e-10)
        assert max(abs(r) for r in state.rate_flu_rad_s) < 1e-12


def test_terminal_velocity_balances_thrust_gravity_and_drag() -> None:
    options = PlantOptions(motor_lag=True, rotor_gyro=True, drag=True, ground_contact=False)
    vehicle = vehicle_with(Frame.PLUS, options)
    m = vehicle.mass_kg
    dx, _, dz = vehicle.drag_linear_n_per_m_s
    cx, _, cz = vehicle.drag_quadratic_n_per_m2_s2
    theta = math.radians(20.0)  # pitched nose-down: thrust tilted toward +x_world
    ct, st = math.cos(theta), math.sin(theta)
    # Flying at (V, 0, 0) ENU the air speed in FLU is (V cθ, 0, V sθ). Body-x balance:
    #   m g sθ = (dx + cx V) V cθ  →  cx cθ V² + dx cθ V − m g sθ = 0
    qa, qb, qc = cx * ct, dx * ct, -m * G * st
    V = (-qb + math.sqrt(qb * qb - 4.0 * qa * qc)) / (2.0 * qa)
    # body-z balance: T = m g cθ + (dz + cz V) V sθ
    thrust = m * G * ct + (dz + cz * V) * V * st
    w = math.sqrt(thrust / (4.0 * vehicle.kf_n_s2))
    cmd: Vec4 = (w, w, w, w)
    plant = Plant(vehicle, substep_s=0.004)
    q = euler_to_quat(0.0, theta, 0.0)
    at_terminal = plant.initial_state(
        (0.0, 0.0, 500.0), q_enu_flu=q, vel_enu_m_s=(V, 0.0, 0.0), rotor_speed_rad_s=cmd
    )
    assert plant.derivative(at_terminal, cmd)[3:6] == pytest.approx((0.0, 0.0, 0.0), abs=1e-12)
    # and from rest the vehicle accelerates to that velocity
    state = plant.initial_state((0.0, 0.0, 500.0), q_enu_flu=q, rotor_speed_rad_s=cmd)
    state = plant.advance(state, cmd, 40.0)
    assert np.allclose(state.vel_enu_m_s, (V, 0.0, 0.0), rtol=0.0, atol=1e-4 * V)
    assert np.allclose(state.q_enu_flu, q, rtol=0.0, atol=1e-12)  # drag at the CoM: no torque


def test_wind_makes_a_hovering_vehicle_drift_downwind() -> None:
    wind = (3.0, -2.0, 0.0)
    options = PlantOptions(motor_lag=True, rotor_gyro=True, drag=True, wind=True, ground_contact=False)
    vehicle = vehicle_with(Frame.X, options, wind_enu_m_s=wind)
    plant = Plant(vehicle, substep_s=0.004)
    wh = hover(vehicle)
    cmd: Vec4 = (wh, wh, wh, wh)
    state = plant.initial_state((0.0, 0.0, 30.0), yaw_rad=0.4, rotor_speed_rad_s=cmd)
    s0 = math.hypot(*wind)  # initial air speed
    a = vehicle.drag_linear_n_per_m_s[0] / vehicle.mass_kg
    b = vehicle.drag_quadratic_n_per_m2_s2[0] / vehicle.mass_kg
    gap = s0
    for k in range(1, 13):
        state = plant.advance(state, cmd, 5.0)
        v = np.array(state.vel_enu_m_s)
        # downwind: parallel to the wind, growing toward it as the air speed decays
        assert v[0] * wind[1] - v[1] * wind[0] == pytest.approx(0.0, abs=1e-9)
        assert float(np.dot(v, wind)) > 0.0
        air_speed = float(np.linalg.norm(v - np.array(wind)))
        assert air_speed < gap
        gap = air_speed
        assert air_speed == pytest.approx(decaying_speed(s0, a, b, 5.0 * k), rel=1e-7)
        assert abs(v[2]) < 1e-12
    assert float(np.dot(state.pos_enu_m, wind)) > 0.0
    assert np.allclose(state.vel_enu_m_s, wind, rtol=0.0, atol=0.01 * s0)  # approached the wind


def test_wind_without_drag_does_nothing() -> None:
    options = PlantOptions(motor_lag=False, rotor_gyro=False, drag=False, wind=True, ground_contact=False)
    plant = Plant(vehicle_with(Frame.X, options, wind_enu_m_s=(5.0, 5.0, 0.0)))
    wh = hover(plant.vehicle)
    state = plant.advance(plant.initial_state((0.0, 0.0, 10.0)), (wh, wh, wh, wh), 2.0)
    assert max(abs(v) for v in state.vel_enu_m_s) < 1e-12


# ---------------------------------------------------------------------------------------------------
# Limitations: ground contact
# ---------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("ground_z", [0.0, 5.0])
def test_resting_on_the_ground_stays_put(ground_z: float) -> None:
    plant = Plant(builtin(Frame.X), ground_z_m=ground_z)  # ground contact is on in the vehicle file
    state = plant.initial_state((1.0, 2.0, ground_z), yaw_rad=0.8)
    for _ in range(10):
        state = plant.advance(state, (0.0, 0.0, 0.0, 0.0), 1.0)
        assert state.pos_enu_m == (1.0, 2.0, ground_z)
        assert state.vel_enu_m_s == (0.0, 0.0, 0.0)
        assert state.rate_flu_rad_s == (0.0, 0.0, 0.0)
        assert state.on_ground
        assert np.allclose(state.specific_force_flu_m_s2, (0.0, 0.0, G), rtol=0.0, atol=1e-12)
        # the ground carries the weight: no acceleration, linear or angular
        d = plant.derivative(state, (0.0, 0.0, 0.0, 0.0))
        assert d[0:6] == (0.0,) * 6
        assert d[10:13] == (0.0, 0.0, 0.0)
    assert state.time_us == 10_000_000
    assert state.euler_rad[2] == pytest.approx(0.8, abs=1e-12)


def test_resting_with_rotors_below_hover_reads_one_g() -> None:
    """The ground carries what the rotors do not: the accelerometer still reads +g, not the thrust."""
    plant = Plant(builtin(Frame.PLUS))
    w = 0.7 * hover(plant.vehicle)
    state = plant.advance(plant.initial_state(), (w, w, w, w), 1.0)
    assert state.on_ground
    assert state.pos_enu_m == (0.0, 0.0, 0.0)
    assert np.allclose(state.specific_force_flu_m_s2, (0.0, 0.0, G), rtol=0.0, atol=1e-12)


def test_dropped_vehicle_lands_without_sinking_or_bouncing() -> None:
    options = PlantOptions(motor_lag=True, rotor_gyro=True, drag=False, ground_contact=True)
    plant = Plant(vehicle_with(Frame.X, options))
    state = plant.initial_state((0.0, 0.0, 1.0))
    dt = 0.001
    touchdown_t = None
    max_z_after = -math.inf
    for k in range(1, 3001):
        state = plant.advance(state, (0.0, 0.0, 0.0, 0.0), dt)
        z = state.pos_enu_m[2]
        assert z >= 0.0
        if touchdown_t is None:
            if z <= 0.0:
                touchdown_t = k * dt
            else:  # free fall: z = 1 − g t²/2, and an accelerometer in free fall reads zero
                assert z == pytest.approx(1.0 - 0.5 * G * (k * dt) ** 2, abs=1e-12)
                assert state.specific_force_flu_m_s2 == pytest.approx((0.0, 0.0, 0.0), abs=1e-12)
        else:
            max_z_after = max(max_z_after, z)
            assert state.on_ground
            assert state.vel_enu_m_s == (0.0, 0.0, 0.0)
    assert touchdown_t is not None
    # lands within the sub-step that contains t = sqrt(2 h / g)
    assert math.sqrt(2.0 / G) <= touchdown_t < math.sqrt(2.0 / G) + dt
    assert max_z_after == 0.0


@pytest.mark.parametrize("vel_enu_m_s", [(0.0, 0.0, -1.5), (0.8, -0.6, -0.7)])
def test_touchdown_reaches_the_accelerometer(vel_enu_m_s: tuple[float, float, float]) -> None:
    """Velocity integrated from the accelerometer, ``Σ (R f − g ẑ) dt``, stays the true velocity through a
    touchdown at the autopilot's 4 ms period: the step in which the ground stops the vehicle reads the
    mean contact force. Before, that step read only +g, and an estimator kept the descent (0.5 m/s) for
    seconds: after a landing its height read up to 0.76 m below the ground."""
    plant = Plant(builtin(Frame.X))  # lag, rotor gyro, drag and ground contact as the vehicle file has
    w = 0.8 * hover(plant.vehicle)
    state = plant.initial_state((0.0, 0.0, 0.4), yaw_rad=0.7, vel_enu_m_s=vel_enu_m_s)
    dt = 0.004
    v_imu = np.array(state.vel_enu_m_s)
    landed_steps = 0
    for _ in range(250):
        state = plant.advance(state, (w, w, w, w), dt)
        r = np.array(quat_to_matrix(state.q_enu_flu)).reshape(3, 3)
        v_imu += (r @ np.array(state.specific_force_flu_m_s2) - (0.0, 0.0, G)) * dt
        # exact for the touchdown step; elsewhere the end-of-step reading, within RK4's smoothness
        assert np.allclose(v_imu, state.vel_enu_m_s, rtol=0.0, atol=0.02), (state.time_us, v_imu)
        landed_steps += state.on_ground
    assert landed_steps > 100  # it did land, and rested
    assert np.allclose(v_imu, (0.0, 0.0, 0.0), rtol=0.0, atol=0.02)


def test_tilted_sliding_tumbling_landing_comes_to_rest_level() -> None:
    """The documented resting state: level, yaw kept, no velocity, no rate — no sliding along the ground."""
    options = PlantOptions(motor_lag=True, rotor_gyro=True, drag=False, ground_contact=True)
    plant = Plant(vehicle_with(Frame.X, options))
    state = plant.initial_state(
        (0.0, 0.0, 0.3),
        q_enu_flu=euler_to_quat(0.2, -0.15, 2.5),
        vel_enu_m_s=(2.0, -1.0, -0.5),
        rate_flu_rad_s=(0.1, 0.2, 0.05),
    )
    before = state
    while not state.on_ground:
        before, state = state, plant.advance(state, (0.0, 0.0, 0.0, 0.0), 0.001)
        assert state.time_us < 1_000_000
    landed_at = state.pos_enu_m
    assert landed_at[2] == 0.0
    yaw_at_touchdown = state.euler_rad[2]
    # the heading is the one it touched down with (yaw rate 0.05 rad/s: < 1e-4 rad within one sub-step)
    assert wrapped(yaw_at_touchdown - before.euler_rad[2]) == pytest.approx(0.0, abs=1e-3)
    for _ in range(20):
        state = plant.advance(state, (0.0, 0.0, 0.0, 0.0), 0.05)
        assert state.pos_enu_m == landed_at
        assert state.vel_enu_m_s == (0.0, 0.0, 0.0)
        assert state.rate_flu_rad_s == (0.0, 0.0, 0.0)
        phi, theta, psi = state.euler_rad
        assert max(abs(phi), abs(theta)) < 1e-15
        assert psi == yaw_at_touchdown
        assert np.allclose(state.specific_force_flu_m_s2, (0.0, 0.0, G), rtol=0.0, atol=1e-12)


def test_landing_under_upward_thrust_does_not_bounce() -> None:
    """Hitting the ground stops the vertical motion; from there only the net thrust can lift it again."""
    options = PlantOptions(motor_lag=False, rotor_gyro=False, drag=False, ground_contact=True)
    plant = Plant(vehicle_with(Frame.X, options))
    w = 1.2 * hover(plant.vehicle)
    cmd: Vec4 = (w, w, w, w)
    accel = 4.0 * plant.vehicle.kf_n_s2 * w * w / plant.vehicle.mass_kg - G  # > 0: decelerating descent
    state = plant.initial_state((0.0, 0.0, 0.05), vel_enu_m_s=(0.0, 0.0, -3.0))
    dt = 0.001
    touchdown_t = None
    for k in range(1, 301):
        state = plant.advance(state, cmd, dt)
        z = state.pos_enu_m[2]
        assert z >= 0.0
        if touchdown_t is None and z <= 0.0:
            touchdown_t = k * dt
        if touchdown_t is not None:
            # at most what the thrust gives from standing still at touchdown: z ≤ a (t − t0)²/2
            assert z <= 0.5 * accel * (k * dt - touchdown_t) ** 2 + 1e-12
    assert touchdown_t is not None


def test_takeoff_from_the_ground() -> None:
    options = PlantOptions(motor_lag=False, rotor_gyro=False, drag=False, ground_contact=True)
    plant = Plant(vehicle_with(Frame.X, options))
    w = 1.1 * hover(plant.vehicle)
    state = plant.advance(plant.initial_state(), (w, w, w, w), 1.0)
    accel = 4.0 * plant.vehicle.kf_n_s2 * w * w / plant.vehicle.mass_kg - G
    assert not state.on_ground
    assert state.pos_enu_m[2] == pytest.approx(0.5 * accel, rel=1e-9)


# ---------------------------------------------------------------------------------------------------
# Limitations: battery sag
# ---------------------------------------------------------------------------------------------------


def test_battery_sag_lowers_thrust_and_counts_energy() -> None:
    options = PlantOptions(
        motor_lag=True, rotor_gyro=True, drag=False, ground_contact=False, battery_sag=True
    )
    vehicle = vehicle_with(Frame.X, options)
    bat = vehicle.battery
    km = vehicle.km_nm_s2
    wh = hover(vehicle)
    cmd: Vec4 = (wh, wh, wh, wh)
    plant = Plant(vehicle)
    state = plant.initial_state((0.0, 0.0, 100.0), rotor_speed_rad_s=cmd)

    def sag(energy_wh: float) -> float:
        volts = bat.voltage_full_v - (bat.voltage_full_v - bat.voltage_empty_v) * energy_wh / bat.capacity_wh
        return (volts / bat.voltage_full_v) ** 2

    # full pack: the rate is the rotors' mechanical power Σ km ω³ over the efficiency, in Wh/s
    power0_w = sum(km * w**3 for w in cmd) / bat.efficiency
    assert plant.derivative(state, cmd)[17] == pytest.approx(power0_w / 3600.0, rel=1e-12)
    assert state.specific_force_flu_m_s2[2] == pytest.approx(G, rel=1e-12)

    ref = solve_ivp(
        lambda _t, e: [sag(e[0]) * power0_w / 3600.0],
        (0.0, 20.0),
        [0.0],
        method="DOP853",
        rtol=1e-12,
        atol=1e-15,
        t_eval=np.arange(1.0, 21.0),
    )
    prev_sf, prev_e = G, 0.0
    for k in range(1, 21):
        state = plant.advance(state, cmd, 1.0)
        e = state.energy_used_wh
        assert e > prev_e
        assert e == pytest.approx(ref.y[0, k - 1], rel=1e-9)
        # km sags with kf (the yaw-torque coefficient and the power drawn use the same km)
        assert plant.derivative(state, cmd)[17] == pytest.approx(sag(e) * power0_w / 3600.0, rel=1e-12)
        sf_z = state.specific_force_flu_m_s2[2]
        assert sf_z < prev_sf  # thrust falls at constant rotor speed
        assert sf_z == pytest.approx(sag(e) * G, rel=1e-12)
        prev_sf, prev_e = sf_z, e
    assert state.vel_enu_m_s[2] < 0.0  # the vehicle that hovered now sinks
    # ~1 kW drawn for 20 s at this airframe's km/kf: the pack lost a measurable part of its voltage
    assert 0.9 < prev_sf / G < 0.99


def test_energy_is_counted_but_thrust_holds_without_sag() -> None:
    plant = Plant(vehicle_with(Frame.X, ALL_OFF))
    wh = hover(plant.vehicle)
    state = plant.advance(plant.initial_state((0.0, 0.0, 10.0)), (wh, wh, wh, wh), 5.0)
    assert state.energy_used_wh == pytest.approx(
        4.0 * plant.vehicle.km_nm_s2 * wh**3 / plant.vehicle.battery.efficiency * 5.0 / 3600.0, rel=1e-12
    )
    assert state.specific_force_flu_m_s2[2] == pytest.approx(G, rel=1e-12)
    assert abs(state.pos_enu_m[2] - 10.0) < 1e-9


# ---------------------------------------------------------------------------------------------------
# Bad input
# ---------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("duration", [-0.001, -1.0, math.nan, math.inf, -math.inf])
def test_bad_duration_raises(duration: float) -> None:
    plant = Plant(builtin(Frame.X))
    with pytest.raises(ValueError, match="duration"):
        plant.advance(plant.initial_state(), (0.0, 0.0, 0.0, 0.0), duration)


def test_bad_substep_and_command_count_raise() -> None:
    for substep in (0.0, -0.001, math.nan):
        with pytest.raises(ValueError, match="substep"):
            Plant(builtin(Frame.X), substep_s=substep)
    plant = Plant(builtin(Frame.X))
    with pytest.raises(ValueError, match="four"):
        plant.advance(plant.initial_state(), (0.0, 0.0, 0.0), 0.01)


def test_zero_duration_returns_the_same_state() -> None:
    plant = Plant(builtin(Frame.X))
    state = plant.initial_state((0.0, 0.0, 5.0), rate_flu_rad_s=(0.1, 0.2, 0.3), time_us=123)
    after = plant.advance(state, (900.0, 900.0, 900.0, 900.0), 0.0)
    assert after.flat() == state.flat()
    assert after.time_us == 123


@pytest.mark.parametrize("lag", [True, False], ids=["lag", "no_lag"])
def test_nan_command_is_zero_and_overspeed_is_clipped(lag: bool) -> None:
    options = PlantOptions(motor_lag=lag, rotor_gyro=True, drag=True, ground_contact=False)
    vehicle = vehicle_with(Frame.X, options)
    plant = Plant(vehicle)
    w_max = vehicle.rotor_speed_max_rad_s
    wh = hover(vehicle)
    start = plant.initial_state((0.0, 0.0, 50.0), rotor_speed_rad_s=(wh, wh, wh, wh))
    nan_run = plant.advance(start, (math.nan, wh, wh, wh), 0.5)
    zero_run = plant.advance(start, (0.0, wh, wh, wh), 0.5)
    assert all(math.isfinite(v) for v in nan_run.flat())
    assert all(math.isfinite(v) for v in nan_run.specific_force_flu_m_s2)
    assert nan_run.flat() == zero_run.flat()
    over = plant.advance(start, (5.0 * w_max, wh, -300.0, wh), 0.5)
    clipped = plant.advance(start, (w_max, wh, 0.0, wh), 0.5)
    assert over.flat() == clipped.flat()
    assert max(over.rotor_speed_rad_s) <= w_max
    assert min(over.rotor_speed_rad_s) >= 0.0
    if not lag:
        assert over.rotor_speed_rad_s == (w_max, wh, 0.0, wh)


# ---------------------------------------------------------------------------------------------------
# Attitude representation over long runs
# ---------------------------------------------------------------------------------------------------


def test_quaternion_stays_unit_over_a_long_tumble() -> None:
    options = PlantOptions(motor_lag=True, rotor_gyro=True, drag=False, ground_contact=False)
    vehicle = vehicle_with(Frame.PLUS, options, inertia_kg_m2=ASYMMETRIC_INERTIA)
    plant = Plant(vehicle)
    w = scaled(hover(vehicle), (1.01, 0.995, 1.0, 0.99))
    state = plant.initial_state(
        (0.0, 0.0, 1000.0), q_enu_flu=euler_to_quat(0.4, 1.2, -2.0), rate_flu_rad_s=(3.0, -4.0, 5.0)
    )
    for _ in range(60):
        state = plant.advance(state, w, 1.0)
        assert abs(math.sqrt(sum(c * c for c in state.q_enu_flu)) - 1.0) < 1e-12
        assert all(math.isfinite(v) for v in state.flat())
    assert state.time_us == 60_000_000


def test_torque_free_tumble_conserves_angular_momentum_and_energy() -> None:
    """Equal rotors, no drag: no external torque, so R I ω (world) and ½ ωᵀ I ω are constant (eq. 13)."""
    vehicle = vehicle_with(Frame.X, ALL_OFF, inertia_kg_m2=ASYMMETRIC_INERTIA)
    inertia = np.array(ASYMMETRIC_INERTIA)
    plant = Plant(vehicle)
    wh = hover(vehicle)
    # spin mostly about the intermediate axis (y): the unstable one, so the body really tumbles
    state = plant.initial_state(
        (0.0, 0.0, 100.0), q_enu_flu=euler_to_quat(0.1, 0.2, 0.3), rate_flu_rad_s=(0.05, 6.0, 0.05)
    )

    def invariants(s: PlantState) -> tuple[np.ndarray, float]:
        omega = np.array(s.rate_flu_rad_s)
        R = np.array(quat_to_matrix(s.q_enu_flu)).reshape(3, 3)
        return R @ (inertia * omega), 0.5 * float(omega @ (inertia * omega))

    h0, e0 = invariants(state)
    min_p = math.inf
    for _ in range(100):
        state = plant.advance(state, (wh, wh, wh, wh), 0.1)
        h, e = invariants(state)
        assert np.allclose(h, h0, rtol=0.0, atol=1e-9 * float(np.linalg.norm(h0)))
        assert e == pytest.approx(e0, rel=1e-9)
        min_p = min(min_p, abs(state.rate_flu_rad_s[1]))
    assert min_p < 3.0  # the spin axis flipped away from y at least once: a real tumble


def test_array_path_is_advance_and_a_replaced_state_is_not_its_old_array() -> None:
    """``advance_array`` + ``state_of`` is ``advance``; the kernel array a state keeps is its own, so a
    ``dataclasses.replace`` of it integrates from the replaced values."""
    from sitl.dynamics import plant_array  # noqa: PLC0415

    plant = Plant(load_builtin_vehicle(Frame.X))
    w = plant.vehicle.rotor_speed_max_rad_s * 0.7
    state = plant.advance(plant.initial_state((0.0, 0.0, 5.0)), (w, w, w, w), 0.004)
    y, t_us = plant.advance_array(state, (w, w * 1.01, w, w), 0.004)
    assert plant.state_of(y, t_us) == plant.advance(state, (w, w * 1.01, w, w), 0.004)
    moved = dataclasses.replace(state, pos_enu_m=(1.0, 2.0, 3.0))
    assert plant_array(moved)[:3].tolist() == [1.0, 2.0, 3.0]
    after = plant.advance(moved, (w, w, w, w), 0.004)
    assert after.pos_enu_m[:2] == pytest.approx((1.0, 2.0), abs=1e-3)
