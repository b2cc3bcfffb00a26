"""Allocation with limits: clipping, channel priority (seed step 21–22) and rotor speeds (eq. 37)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from autopilot.airframe import Frame, Vehicle, load_builtin_vehicle
from autopilot.control.allocation import Allocator
from autopilot.messages import RotorCommand, WrenchSetpoint

PLUS = load_builtin_vehicle(Frame.PLUS)
X = load_builtin_vehicle(Frame.X)


def achieved(vehicle: Vehicle, cmd: RotorCommand) -> WrenchSetpoint:
    """The wrench the command's rotor thrusts actually produce."""
    return Allocator(vehicle).wrench_of(cmd.thrust_n)


def roll_wrench(vehicle: Vehicle, thrust_n: float, u2: float) -> WrenchSetpoint:
    """A wrench whose roll demand u2 = τx/l is ``u2`` newtons (seed eq. 31)."""
    return WrenchSetpoint(0, thrust_n, (u2 * vehicle.moment_arm_m, 0.0, 0.0))


@pytest.mark.parametrize("vehicle", [PLUS, X], ids=["plus", "x"])
def test_unsaturated_both_modes_equal_the_exact_inverse(vehicle: Vehicle) -> None:
    w = WrenchSetpoint(0, vehicle.weight_n, (0.05, -0.04, 0.01))
    for priority in (True, False):
        alloc = Allocator(vehicle, priority=priority)
        cmd = alloc.allocate(w)
        assert not cmd.saturated
        assert cmd.thrust_n == pytest.approx(alloc.thrusts_unlimited(alloc.demands(w)), abs=1e-12)
        assert achieved(vehicle, cmd).thrust_n == pytest.approx(w.thrust_n)
        assert achieved(vehicle, cmd).torque_flu_nm == pytest.approx(w.torque_flu_nm, abs=1e-12)
        # eq. (37): ω = √(F/kf)
        assert cmd.speed_rad_s == pytest.approx([math.sqrt(f / vehicle.kf_n_s2) for f in cmd.thrust_n])


def test_plus_plain_clipping_climbs_while_under_rolling() -> None:
    # GIVEN a + frame in a gentle descent (ΣF = 0.8 mg) and a roll demand that drives F4 below zero
    thrust = 0.8 * PLUS.weight_n
    u2 = 7.0  # F2 = ΣF/4 + 3.5 N stays under F_max = 7.07 N, F4 = ΣF/4 − 3.5 N < 0
    plain = Allocator(PLUS, priority=False).allocate(roll_wrench(PLUS, thrust, u2))
    # THEN clipping F4 at zero raises ΣF above the demand and delivers less roll (step 22)
    assert plain.saturated
    assert plain.thrust_n[3] == 0.0
    assert achieved(PLUS, plain).thrust_n > thrust + 0.5
    assert achieved(PLUS, plain).torque_flu_nm[0] < 0.95 * u2 * PLUS.moment_arm_m


def test_plus_priority_delivers_roll_exactly_while_feasible() -> None:
    thrust = 0.8 * PLUS.weight_n
    u2 = 7.0  # spread 7 N ≤ F_max 7.07 N: feasible with a higher collective
    cmd = Allocator(PLUS, priority=True).allocate(roll_wrench(PLUS, thrust, u2))
    assert cmd.saturated  # collective had to move
    assert achieved(PLUS, cmd).torque_flu_nm[0] == pytest.approx(u2 * PLUS.moment_arm_m, rel=1e-12)
    assert achieved(PLUS, cmd).torque_flu_nm[1:] == pytest.approx((0.0, 0.0), abs=1e-12)
    assert all(0.0 <= f <= PLUS.thrust_max_per_rotor_n for f in cmd.thrust_n)


def test_priority_scales_roll_pitch_together_when_infeasible() -> None:
    # GIVEN a roll+pitch demand whose spread exceeds F_max on +
    l = PLUS.moment_arm_m
    w = WrenchSetpoint(0, PLUS.weight_n, (10.0 * l, 5.0 * l, 0.0))
    cmd = Allocator(PLUS).allocate(w)
    tx, ty, _ = achieved(PLUS, cmd).torque_flu_nm
    # THEN the direction of the roll/pitch torque is kept (ratio 2:1) at reduced magnitude
    assert tx / ty == pytest.approx(2.0, rel=1e-9)
    assert tx < 10.0 * l


def test_x_pure_roll_does_not_saturate_where_plus_does() -> None:
    # Same physical roll torque on both frames at equal L, at hover thrust.
    tau_x = 2.0  # N·m: + needs ΔF = τ/(2L) = 4 N > F_hover ≈ 3.68 N; X needs τ/(2√2 L) ≈ 2.83 N
    assert PLUS.centre_to_rotor_m == X.centre_to_rotor_m
    w = WrenchSetpoint(0, PLUS.weight_n, (tau_x, 0.0, 0.0))
    plus_cmd = Allocator(PLUS, priority=False).allocate(w)
    x_cmd = Allocator(X, priority=False).allocate(w)
    assert plus_cmd.saturated
    assert not x_cmd.saturated
    assert achieved(X, x_cmd).torque_flu_nm[0] == pytest.approx(tau_x)


@pytest.mark.parametrize("vehicle", [PLUS, X], ids=["plus", "x"])
def test_yaw_yields_to_roll_and_pitch(vehicle: Vehicle) -> None:
    # GIVEN a feasible roll demand and an infeasibly large yaw demand
    l = vehicle.moment_arm_m
    w = WrenchSetpoint(0, vehicle.weight_n, (5.0 * l, 0.0, 2.0))
    cmd = Allocator(vehicle).allocate(w)
    # THEN roll is exact, yaw is reduced but keeps its sign, and limits hold
    assert cmd.saturated
    assert achieved(vehicle, cmd).torque_flu_nm[0] == pytest.approx(5.0 * l, rel=1e-9)
    assert 0.0 < achieved(vehicle, cmd).torque_flu_nm[2] < 2.0
    assert all(-1e-12 <= f <= vehicle.thrust_max_per_rotor_n + 1e-12 for f in cmd.thrust_n)


@pytest.mark.parametrize("vehicle", [PLUS, X], ids=["plus", "x"])
def test_collective_absorbs_the_rest(vehicle: Vehicle) -> None:
    l = vehicle.moment_arm_m
    w = WrenchSetpoint(0, 10.0 * vehicle.weight_n, (2.0 * l, 0.0, 0.0))  # far more thrust than possible
    cmd = Allocator(vehicle).allocate(w)
    assert achieved(vehicle, cmd).torque_flu_nm[0] == pytest.approx(2.0 * l, rel=1e-9)
    assert max(cmd.thrust_n) == pytest.approx(vehicle.thrust_max_per_rotor_n)
    assert achieved(vehicle, cmd).thrust_n < 4 * vehicle.thrust_max_per_rotor_n


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_demand_is_refused(bad: float) -> None:
    alloc = Allocator(X)
    with pytest.raises(ValueError, match="non-finite"):
        alloc.allocate(WrenchSetpoint(0, bad, (0.0, 0.0, 0.0)))
    with pytest.raises(ValueError, match="non-finite"):
        alloc.allocate(WrenchSetpoint(0, 10.0, (0.0, bad, 0.0)))


finite = st.floats(min_value=-30.0, max_value=30.0)


@settings(max_examples=300, deadline=None, derandomize=True)
@given(
    st.sampled_from([PLUS, X]),
    st.floats(min_value=-5.0, max_value=60.0),
    finite,
    finite,
    finite,
    st.booleans(),
)
def test_limits_always_hold_and_feasible_roll_pitch_is_exact(
    vehicle: Vehicle, thrust: float, u2: float, u3: float, yaw_nm: float, priority: bool
) -> None:
    l = vehicle.moment_arm_m
    w = WrenchSetpoint(0, thrust, (u2 * l, u3 * l, yaw_nm * 0.01))
    alloc = Allocator(vehicle, priority=priority)
    cmd = alloc.allocate(w)
    f_max = vehicle.thrust_max_per_rotor_n
    assert all(0.0 <= f <= f_max for f in cmd.thrust_n)
    assert all(0.0 <= s <= vehicle.rotor_speed_max_rad_s * (1 + 1e-12) for s in cmd.speed_rad_s)
    if priority:
        rp = np.array(alloc.thrusts_unlimited((0.0, u2, u3, 0.0)))
        if rp.max() - rp.min() <= f_max:
            assert achieved(vehicle, cmd).torque_flu_nm[0] == pytest.approx(u2 * l, rel=1e-9, abs=1e-9)
            assert achieved(vehicle, cmd).torque_flu_nm[1] == pytest.approx(u3 * l, rel=1e-9, abs=1e-9)


@settings(max_examples=300, deadline=None, derandomize=True)
@given(st.sampled_from([PLUS, X]), st.floats(min_value=0.0, max_value=40.0), finite, finite, finite)
def test_yaw_fast_path_equals_the_pairwise_bound(
    vehicle: Vehicle, thrust: float, u2: float, u3: float, yaw_nm: float
) -> None:
    # The ±a yaw-weight shortcut of step 2 must give exactly what the general pairwise bound gives.
    fast = Allocator(vehicle)
    general = Allocator(vehicle)
    general._yaw_split = None  # force the general path
    l = vehicle.moment_arm_m
    w = WrenchSetpoint(0, thrust, (u2 * l, u3 * l, yaw_nm * 0.05))
    assert fast.allocate(w).thrust_n == pytest.approx(general.allocate(w).thrust_n, abs=1e-12)
