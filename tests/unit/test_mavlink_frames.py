"""Frame conversions at the MAVLink edge: the frames document's test vectors and round trips."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from autopilot.airframe import Frame, Spin, load_builtin_vehicle
from autopilot.mavlink.frames import (
    WIRE_TO_SEED,
    enu_to_ned,
    euler_enu_to_ned,
    euler_ned_to_enu,
    flu_to_frd,
    frd_to_flu,
    heading_deg,
    ned_to_enu,
    q_enu_flu_to_ned_frd,
    q_ned_frd_to_enu_flu,
    seed_to_wire,
    wire_to_seed,
    yaw_enu_to_ned,
)
from autopilot.rotation import euler_to_quat, quat_rotate, quat_to_euler, quat_to_matrix

finite = st.floats(min_value=-1e3, max_value=1e3)
vec = st.tuples(finite, finite, finite)


@pytest.mark.parametrize(
    ("euler_enu", "q_ned_expected"),
    [
        ((0.0, 0.0, 0.0), (0.707107, 0.0, 0.0, 0.707107)),
        ((0.0, 0.0, math.pi / 2), (1.0, 0.0, 0.0, 0.0)),
        ((0.1, 0.2, 0.3), (0.796853, 0.099201, -0.050735, 0.593811)),
    ],
)
def test_quaternion_test_vectors(
    euler_enu: tuple[float, float, float], q_ned_expected: tuple[float, ...]
) -> None:
    q_ned = q_enu_flu_to_ned_frd(euler_to_quat(*euler_enu))
    assert q_ned == pytest.approx(q_ned_expected, abs=1e-6)


@given(vec)
def test_vector_round_trips(v: tuple[float, float, float]) -> None:
    assert ned_to_enu(enu_to_ned(v)) == v
    assert frd_to_flu(flu_to_frd(v)) == v


def test_vector_examples() -> None:
    assert enu_to_ned((1.0, 2.0, 3.0)) == (2.0, 1.0, -3.0)  # east 1, north 2, up 3
    assert flu_to_frd((0.0, 0.0, 9.81)) == (0.0, -0.0, -9.81)  # level at rest: HIL_SENSOR zacc < 0


@given(st.floats(-3.1, 3.1), st.floats(-1.5, 1.5), st.floats(-3.1, 3.1))
def test_attitude_conversion_is_consistent(phi: float, theta: float, psi: float) -> None:
    q_enu = euler_to_quat(phi, theta, psi)
    q_ned = q_enu_flu_to_ned_frd(q_enu)
    # round trip (up to the sign of the quaternion)
    back = q_ned_frd_to_enu_flu(q_ned)
    assert abs(sum(a * b for a, b in zip(back, q_enu, strict=True))) == pytest.approx(1.0, abs=1e-12)
    # R_ned_frd = T R_enu_flu D
    T = np.array([[0, 1, 0], [1, 0, 0], [0, 0, -1]], dtype=float)
    D = np.diag([1.0, -1.0, -1.0])
    R_enu = np.array(quat_to_matrix(q_enu)).reshape(3, 3)
    R_ned = np.array(quat_to_matrix(q_ned)).reshape(3, 3)
    assert np.allclose(R_ned, T @ R_enu @ D, atol=1e-12)
    # a body vector rotated to the world agrees in both frame pairs
    v_flu = (0.3, -0.7, 1.1)
    assert quat_rotate(q_ned, flu_to_frd(v_flu)) == pytest.approx(
        enu_to_ned(quat_rotate(q_enu, v_flu)), abs=1e-12
    )
    # Euler conversion agrees with the quaternion one
    e_ned = euler_enu_to_ned(phi, theta, psi)
    assert abs(math.remainder(quat_to_euler(q_ned)[0] - e_ned[0], 2 * math.pi)) < 1e-9
    assert quat_to_euler(q_ned)[1] == pytest.approx(e_ned[1], abs=1e-9)
    assert abs(math.remainder(quat_to_euler(q_ned)[2] - e_ned[2], 2 * math.pi)) < 1e-9
    assert euler_ned_to_enu(*e_ned)[1] == pytest.approx(theta)


def test_headings() -> None:
    assert heading_deg(math.pi / 2) == pytest.approx(0.0)  # nose north
    assert heading_deg(0.0) == pytest.approx(90.0)  # nose east
    assert heading_deg(math.pi) == pytest.approx(270.0)
    assert yaw_enu_to_ned(0.0) == pytest.approx(math.pi / 2)


@pytest.mark.parametrize("frame", [Frame.X, Frame.PLUS])
def test_motor_order_round_trip_and_wiring_table(frame: Frame) -> None:
    values = (1.0, 2.0, 3.0, 4.0)
    assert wire_to_seed(frame, seed_to_wire(frame, values)) == values
    vehicle = load_builtin_vehicle(frame)
    rotors = vehicle.rotors
    # frames-and-wiring §2: positions and spins of each output channel
    expected = {
        Frame.X: [
            ("front-right", Spin.CCW),
            ("rear-left", Spin.CCW),
            ("front-left", Spin.CW),
            ("rear-right", Spin.CW),
        ],
        Frame.PLUS: [("right", Spin.CCW), ("left", Spin.CCW), ("front", Spin.CW), ("back", Spin.CW)],
    }[frame]
    for channel, (where, spin) in enumerate(expected):
        rotor = rotors[WIRE_TO_SEED[frame][channel] - 1]
        x, y, _ = rotor.position_flu_m
        assert rotor.spin is spin
        if "front" in where:
            assert x > 0
        if "rear" in where or where == "back":
            assert x < 0
        if "right" in where:
            assert y < 0
        if "left" in where:
            assert y > 0
