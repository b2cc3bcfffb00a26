"""The mixer derived from the rotor tables against the seed's literal matrices (steps 1, 5–8, 16–20)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from autopilot.airframe import Frame, Spin, Vehicle, load_builtin_vehicle, moment_arm_m, rotor_table
from autopilot.control.allocation import Allocator
from autopilot.messages import WrenchSetpoint

# The seed's matrices, typed in here as the test oracle (eq. 32 and 34) — and nowhere in the code.
M_PLUS = np.array([[1, 1, 1, 1], [0, 1, 0, -1], [-1, 0, 1, 0], [1, -1, 1, -1]], dtype=float)
M_X = np.array([[1, 1, 1, 1], [1, -1, -1, 1], [-1, -1, 1, 1], [1, -1, 1, -1]], dtype=float)
M_PLUS_INV = np.array(
    [[0.25, 0, -0.5, 0.25], [0.25, 0.5, 0, -0.25], [0.25, 0, 0.5, 0.25], [0.25, -0.5, 0, -0.25]]
)
M_X_INV = 0.25 * np.array([[1, 1, -1, 1], [1, -1, -1, -1], [1, -1, 1, 1], [1, 1, 1, -1]], dtype=float)

FRAMES = [Frame.PLUS, Frame.X]


@pytest.fixture(params=FRAMES, ids=["plus", "x"])
def vehicle(request: pytest.FixtureRequest) -> Vehicle:
    frame: Frame = request.param
    return load_builtin_vehicle(frame)


def test_rotor_positions_are_seed_step1() -> None:
    L = 0.25
    plus = [r.position_flu_m[:2] for r in rotor_table(Frame.PLUS, L, 1.0, 0.1)]
    assert plus == [(L, 0.0), (0.0, L), (-L, 0.0), (0.0, -L)]
    l_x = L / math.sqrt(2.0)
    x = [r.position_flu_m[:2] for r in rotor_table(Frame.X, L, 1.0, 0.1)]
    assert np.allclose(x, [(l_x, l_x), (l_x, -l_x), (-l_x, -l_x), (-l_x, l_x)], rtol=0, atol=1e-15)
    # every hub is at the centre-to-rotor distance L on both frames
    for table in (plus, x):
        assert [math.hypot(px, py) for px, py in table] == pytest.approx([L] * 4)


def test_meaning_of_l_differs_between_frames() -> None:
    assert moment_arm_m(Frame.PLUS, 0.25) == 0.25  # arm length
    assert moment_arm_m(Frame.X, 0.25) == pytest.approx(0.25 / math.sqrt(2.0))  # half-span


@pytest.mark.parametrize("frame", FRAMES)
def test_spins_are_seed_step5(frame: Frame) -> None:
    spins = [r.spin for r in rotor_table(frame, 0.25, 1.0, 0.1)]
    assert spins == [Spin.CW, Spin.CCW, Spin.CW, Spin.CCW]
    # eq. (7): yaw torque per thrust is +km/kf for CW rotors, −km/kf for CCW
    assert [r.yaw_moment_per_thrust_m for r in rotor_table(frame, 0.25, 1.0, 0.1)] == pytest.approx(
        [0.1, -0.1, 0.1, -0.1]
    )


def test_derived_mixers_equal_seed_eq32(vehicle: Vehicle) -> None:
    expected = M_PLUS if vehicle.frame is Frame.PLUS else M_X
    assert np.allclose(vehicle.seed_mixer(), expected, atol=1e-12)


def test_determinants_are_minus8_and_16() -> None:
    plus = load_builtin_vehicle(Frame.PLUS).seed_mixer()
    x = load_builtin_vehicle(Frame.X).seed_mixer()
    assert np.linalg.det(plus) == pytest.approx(-8.0)
    assert np.linalg.det(x) == pytest.approx(16.0)


def test_inverses_equal_seed_eq34(vehicle: Vehicle) -> None:
    inv = Allocator(vehicle).mixer_inverse
    if vehicle.frame is Frame.PLUS:
        assert np.allclose(inv, M_PLUS_INV, atol=1e-12)
    else:
        assert np.allclose(inv, M_X_INV, atol=1e-12)
        # eq. (33×): rows orthogonal with norm 2, so the inverse is the transpose over 4
        assert np.allclose(vehicle.seed_mixer() @ vehicle.seed_mixer().T, 4 * np.eye(4))
        assert np.allclose(inv, vehicle.seed_mixer().T / 4)


def test_thrust_formulas_eq35(vehicle: Vehicle) -> None:
    m = vehicle.mass_kg
    ixx, iyy, izz = vehicle.inertia_kg_m2
    kf, km, l = vehicle.kf_n_s2, vehicle.km_nm_s2, vehicle.moment_arm_m
    alloc = Allocator(vehicle)
    rng = np.random.default_rng(7)
    for _ in range(20):
        spec, dp, dq, dr = rng.uniform(-3, 3, 4) + np.array([9.8, 0, 0, 0])
        wrench = WrenchSetpoint(0, m * spec, (ixx * dp, iyy * dq, izz * dr))
        f = alloc.thrusts_unlimited(alloc.demands(wrench))
        a, b, c, d = m * spec / 4, ixx * dp, iyy * dq, kf * izz * dr / (4 * km)
        if vehicle.frame is Frame.PLUS:  # eq. (35+)
            expected = (a - c / (2 * l) + d, a + b / (2 * l) - d, a + c / (2 * l) + d, a - b / (2 * l) - d)
        else:  # eq. (35×)
            expected = (
                a + b / (4 * l) - c / (4 * l) + d,
                a - b / (4 * l) - c / (4 * l) - d,
                a - b / (4 * l) + c / (4 * l) + d,
                a + b / (4 * l) + c / (4 * l) - d,
            )
        assert f == pytest.approx(expected, rel=1e-12, abs=1e-12)


def _sign(v: tuple[float, ...]) -> list[int]:
    """Sign of each entry, with round-off (|x| < 1e-12 of a unit command) counted as zero: the matrix
    is derived from rotor angles, so cos 90° leaves ~1e-17 where the seed has an exact 0, and its sign
    depends on the LAPACK build."""
    return [int(np.sign(x)) if abs(x) > 1e-12 else 0 for x in v]


def test_step19_sign_checks() -> None:
    # + : a positive roll command raises rotor 2 only; positive pitch raises the rear rotor 3
    plus = Allocator(load_builtin_vehicle(Frame.PLUS))
    d_roll = _sign(plus.thrusts_unlimited((0.0, 1.0, 0.0, 0.0)))
    d_pitch = _sign(plus.thrusts_unlimited((0.0, 0.0, 1.0, 0.0)))
    assert d_roll == [0, 1, 0, -1]
    assert d_pitch == [-1, 0, 1, 0]
    # X : roll raises 1 and 4 (on +y) and lowers 2 and 3; pitch raises the rear pair 3 and 4
    x = Allocator(load_builtin_vehicle(Frame.X))
    assert _sign(x.thrusts_unlimited((0.0, 1.0, 0.0, 0.0))) == [1, -1, -1, 1]
    assert _sign(x.thrusts_unlimited((0.0, 0.0, 1.0, 0.0))) == [-1, -1, 1, 1]


def test_roll_torque_ratio_sqrt2_at_equal_L_step8() -> None:
    L, dF = 0.25, 0.7
    b_plus = load_builtin_vehicle(Frame.PLUS).effectiveness()
    b_x = load_builtin_vehicle(Frame.X).effectiveness()
    assert (
        load_builtin_vehicle(Frame.PLUS).centre_to_rotor_m
        == load_builtin_vehicle(Frame.X).centre_to_rotor_m
        == L
    )
    tau_plus = b_plus @ np.array([0, dF, 0, -dF])  # eq. (11+): rotor 2 up, rotor 4 down
    tau_x = b_x @ np.array([dF, -dF, -dF, dF])  # eq. (11×): left pair up, right pair down
    assert tau_plus[0] == pytest.approx(0.0) and tau_x[0] == pytest.approx(0.0)  # total thrust unchanged
    assert tau_plus[1] == pytest.approx(2 * L * dF)
    assert tau_x[1] == pytest.approx(2 * math.sqrt(2) * L * dF)
    assert tau_x[1] / tau_plus[1] == pytest.approx(math.sqrt(2.0))
    # pitch by the same argument
    pitch_plus = b_plus @ np.array([-dF, 0, dF, 0])
    pitch_x = b_x @ np.array([-dF, -dF, dF, dF])
    assert pitch_x[2] / pitch_plus[2] == pytest.approx(math.sqrt(2.0))


def test_per_motor_deviation_ratio_step20() -> None:
    tau_x = 0.9  # N·m, the same physical roll torque on both frames
    plus, x = Allocator(load_builtin_vehicle(Frame.PLUS)), Allocator(load_builtin_vehicle(Frame.X))
    w = WrenchSetpoint(0, 0.0, (tau_x, 0.0, 0.0))
    dev_plus = np.array(plus.thrusts_unlimited(plus.demands(w)))
    dev_x = np.array(x.thrusts_unlimited(x.demands(w)))
    L = 0.25
    assert sorted(np.abs(dev_plus)) == pytest.approx([0, 0, tau_x / (2 * L), tau_x / (2 * L)], abs=1e-12)
    assert np.abs(dev_x) == pytest.approx([tau_x / (2 * math.sqrt(2) * L)] * 4)
    assert np.max(np.abs(dev_x)) / np.max(np.abs(dev_plus)) == pytest.approx(1 / math.sqrt(2))


def test_yaw_row_is_the_same_on_both_frames() -> None:
    # seed step 8: yaw never referred to rotor position
    assert np.allclose(
        load_builtin_vehicle(Frame.PLUS).seed_mixer()[3], load_builtin_vehicle(Frame.X).seed_mixer()[3]
    )
