"""Rotation conventions: the frames document's test vectors and the seed's eq. (1)–(5)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from autopilot.rotation import (
    body_rates_from_euler_rates,
    euler_rates_from_body_rates,
    euler_to_matrix,
    euler_to_quat,
    matrix_to_euler,
    matrix_to_quat,
    quat_multiply,
    quat_rotate,
    quat_to_euler,
    quat_to_matrix,
    wrap_pi,
)

angles = st.floats(min_value=-3.1, max_value=3.1)
pitches = st.floats(min_value=-1.5, max_value=1.5)


@pytest.mark.parametrize(
    ("euler", "q_expected"),
    [
        ((0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0)),
        ((0.0, 0.0, math.pi / 2), (0.707107, 0.0, 0.0, 0.707107)),
        ((0.1, 0.2, 0.3), (0.983347, 0.034271, 0.106021, 0.143572)),
    ],
)
def test_quaternion_test_vectors(euler: tuple[float, float, float], q_expected: tuple[float, ...]) -> None:
    # GIVEN the ENU Euler angles of frames-and-wiring.md §1 THEN q_enu_flu matches its table
    assert euler_to_quat(*euler) == pytest.approx(q_expected, abs=1e-6)


def test_matrix_is_seed_eq1_product_of_elementary_rotations() -> None:
    phi, theta, psi = 0.3, -0.4, 2.0
    rx = np.array([[1, 0, 0], [0, math.cos(phi), -math.sin(phi)], [0, math.sin(phi), math.cos(phi)]])
    ry = np.array([[math.cos(theta), 0, math.sin(theta)], [0, 1, 0], [-math.sin(theta), 0, math.cos(theta)]])
    rz = np.array([[math.cos(psi), -math.sin(psi), 0], [math.sin(psi), math.cos(psi), 0], [0, 0, 1]])
    expected = rz @ ry @ rx
    assert np.allclose(np.array(euler_to_matrix(phi, theta, psi)).reshape(3, 3), expected, atol=1e-12)


@given(angles, pitches, angles)
def test_quaternion_matrix_euler_round_trips(phi: float, theta: float, psi: float) -> None:
    q = euler_to_quat(phi, theta, psi)
    R = euler_to_matrix(phi, theta, psi)
    assert quat_to_matrix(q) == pytest.approx(R, abs=1e-12)
    assert quat_to_euler(q) == pytest.approx((phi, theta, psi), abs=1e-9)
    assert matrix_to_euler(R) == pytest.approx((phi, theta, psi), abs=1e-9)
    q2 = matrix_to_quat(R)
    # same rotation (q and −q are one rotation)
    assert abs(sum(a * b for a, b in zip(q, q2, strict=True))) == pytest.approx(1.0, abs=1e-12)


@given(angles, pitches, angles)
def test_quat_rotate_matches_matrix(phi: float, theta: float, psi: float) -> None:
    q = euler_to_quat(phi, theta, psi)
    v = (0.3, -1.2, 2.5)
    R = np.array(quat_to_matrix(q)).reshape(3, 3)
    assert quat_rotate(q, v) == pytest.approx(tuple(R @ np.array(v)), abs=1e-12)


def test_third_column_is_seed_eq3_body_z_axis() -> None:
    phi, theta, psi = 0.2, 0.1, -0.7
    sf, cf, sth, cth, sp, cp = (
        math.sin(phi), math.cos(phi), math.sin(theta), math.cos(theta), math.sin(psi), math.cos(psi)
    )  # fmt: skip
    z_b = (sf * sp + sth * cf * cp, -sf * cp + sp * sth * cf, cf * cth)
    assert quat_rotate(euler_to_quat(phi, theta, psi), (0.0, 0.0, 1.0)) == pytest.approx(z_b, abs=1e-12)


def test_positive_pitch_tilts_thrust_toward_plus_x() -> None:
    # seed step 12 sanity check: pitching about +y tilts z_b toward +x; rolling about +x toward −y
    assert quat_rotate(euler_to_quat(0.0, 0.1, 0.0), (0, 0, 1))[0] > 0
    assert quat_rotate(euler_to_quat(0.1, 0.0, 0.0), (0, 0, 1))[1] < 0


def test_hamilton_product_composes_yaw() -> None:
    a, b = euler_to_quat(0, 0, 0.4), euler_to_quat(0, 0, 0.5)
    assert quat_to_euler(quat_multiply(a, b))[2] == pytest.approx(0.9)


@given(angles, st.floats(min_value=-1.4, max_value=1.4), st.tuples(angles, angles, angles))
def test_eq4_and_eq5_are_inverses(phi: float, theta: float, rates: tuple[float, float, float]) -> None:
    euler_rates = euler_rates_from_body_rates(phi, theta, rates)
    assert body_rates_from_euler_rates(phi, theta, euler_rates) == pytest.approx(rates, abs=1e-9)


@pytest.mark.parametrize(
    ("angle", "expected"),
    [
        (0.0, 0.0),
        (math.pi, math.pi),
        (-math.pi, math.pi),
        (3 * math.pi, math.pi),
        (1.5 * math.pi, -0.5 * math.pi),
        (-0.5 * math.pi, -0.5 * math.pi),
        (math.radians(358), math.radians(-2)),
    ],
)
def test_wrap_pi_half_open_interval(angle: float, expected: float) -> None:
    assert wrap_pi(angle) == pytest.approx(expected, abs=1e-12)
    assert -math.pi < wrap_pi(angle) <= math.pi
