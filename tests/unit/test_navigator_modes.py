"""The navigator's modes, flown by an ideal vehicle (``nav_bench.Flight``): takeoff, land, RTL, hold,
reposition, offboard, mode refusals, speed changes and the continuity of the shared smoother.

Mission flying through AUTO.MISSION is in ``test_navigator_mission.py``.
"""

from __future__ import annotations

import itertools
import math

import pytest

from autopilot.nav.modes.land import SLOW_ALT_M
from autopilot.nav.modes.rtl import RtlPhase
from autopilot.nav.types import FlightMode, LandedState, NavOutput, OffboardTarget, Result
from autopilot.rotation import euler_to_quat
from tests.unit.nav_bench import DT_S, Flight

TAKEOFF_ALT = 2.5  # MIS_TAKEOFF_ALT default
CRUISE = 5.0  # MPC_XY_CRUISE default
DOWN = 1.5  # MPC_Z_V_AUTO_DN default
LAND_SPEED = 0.7  # MPC_LAND_SPEED default
ACC_RAD = 2.0  # NAV_ACC_RAD default


def horizontal_speed(out: NavOutput) -> float:
    assert out.setpoint is not None
    vel = out.setpoint.vel_enu_m_s or (0.0, 0.0, 0.0)
    return math.hypot(vel[0], vel[1])


# --- takeoff ------------------------------------------------------------------------------------------------


def test_takeoff_climbs_to_mis_takeoff_alt_above_home_and_hands_over_to_loiter() -> None:
    flight = Flight(pos=(3.0, -2.0, 1.0))  # home is 1 m up (a roof)
    flight.ready()
    assert flight.nav.home is not None
    assert flight.nav.home.pos_enu_m == (3.0, -2.0, 1.0)
    assert flight.nav.takeoff(flight.t_us, flight.state, None).ok  # None: MIS_TAKEOFF_ALT
    assert flight.nav.mode is FlightMode.AUTO_TAKEOFF
    assert flight.nav.landed is LandedState.TAKEOFF
    progress = [flight.nav.takeoff_progress()]
    outs = []
    while flight.nav.mode is FlightMode.AUTO_TAKEOFF:
        outs.append(flight.step())
        progress.append(flight.nav.takeoff_progress())
        assert len(outs) < 500
    assert progress[0] == 0
    assert progress == sorted(progress)  # never goes back
    assert 95 <= progress[-1] <= 99  # 100 is the final ACK's, not the climb's
    assert flight.nav.mode is FlightMode.AUTO_LOITER
    assert flight.nav.landed is LandedState.IN_AIR
    assert flight.events[-1] == "Takeoff complete: holding"
    assert flight.events[-2] == f"Takeoff to {TAKEOFF_ALT:.1f} m"
    # straight up, and the climb ends at the takeoff height, where AUTO.LOITER holds
    for out in outs:
        assert out.setpoint is not None
        assert out.setpoint.pos_enu_m is not None
        assert out.setpoint.pos_enu_m[:2] == (3.0, -2.0)
    flight.run(3.0)
    assert flight.pos == pytest.approx((3.0, -2.0, 1.0 + TAKEOFF_ALT), abs=1e-9)


def test_takeoff_to_a_commanded_height_and_its_refusals() -> None:
    flight = Flight()
    flight.step()
    refused = flight.nav.takeoff(flight.t_us, flight.state, 5.0)
    assert (refused.result, refused.reason) == (Result.TEMPORARILY_REJECTED, "Takeoff denied: arm first")
    flight.ready()
    none = flight.nav.takeoff(flight.t_us, None, 5.0)
    assert none.reason == "Takeoff denied: no position estimate"
    for bad in (0.2, 1500.0):
        out_of_range = flight.nav.takeoff(flight.t_us, flight.state, bad)
        assert out_of_range.result is Result.DENIED
        assert out_of_range.reason == f"Takeoff denied: altitude {bad:g} m out of range"
    assert flight.nav.mode is FlightMode.AUTO_LOITER
    assert flight.nav.takeoff(flight.t_us, flight.state, math.nan).ok  # NaN: MIS_TAKEOFF_ALT
    assert flight.nav.takeoff_mode.target_z == TAKEOFF_ALT
    assert flight.nav.takeoff(flight.t_us, flight.state, 6.0).ok
    flight.run_until(lambda out: out.mode is FlightMode.AUTO_LOITER, 30.0)
    flight.run(3.0)
    assert flight.pos[2] == pytest.approx(6.0, abs=1e-9)


@pytest.mark.xfail(
    strict=True,
    reason="AUTO.TAKEOFF in the air flies to MIS_TAKEOFF_ALT even below the vehicle: a takeoff command at "
    "10 m descends to 2.5 m (PX4 keeps the current altitude: 'Already higher than takeoff altitude')",
)
def test_takeoff_commanded_in_the_air_never_descends() -> None:
    flight = Flight()
    flight.airborne(10.0)
    assert flight.nav.takeoff(flight.t_us, flight.state, None).ok
    flight.run(10.0)
    assert flight.pos[2] >= 10.0 - 1e-6


# --- land ---------------------------------------------------------------------------------------------------


def test_land_descends_at_the_auto_speed_then_at_the_land_speed_below_3_m() -> None:
    flight = Flight()
    flight.airborne(12.0)
    flight.put((0.3, -0.2, 12.0))  # blown off the hold: the landing is below the trajectory, not the vehicle
    xy = (0.0, 0.0)
    assert flight.nav.land(flight.t_us, flight.state).ok
    assert flight.nav.land_mode.xy == xy
    assert flight.nav.landed is LandedState.LANDING
    samples: list[tuple[float, float]] = []  # (height, vertical speed of the setpoint)
    while flight.nav.armed:
        out = flight.step()
        if out.setpoint is not None:
            assert out.setpoint.pos_enu_m is not None
            assert out.setpoint.pos_enu_m[:2] == xy
            vel = out.setpoint.vel_enu_m_s or (0.0, 0.0, 0.0)
            samples.append((flight.pos[2], vel[2]))
        assert len(samples) < 2000
    fast = [v for z, v in samples if SLOW_ALT_M + 1.0 < z < 10.0]
    slow = [v for z, v in samples if 0.1 < z < SLOW_ALT_M - 1.0]
    assert fast
    assert slow
    assert all(v == pytest.approx(-DOWN, abs=1e-6) for v in fast)
    assert all(v == pytest.approx(-LAND_SPEED, abs=1e-6) for v in slow)
    assert min(v for _, v in samples) >= -DOWN - 1e-9  # never faster than MPC_Z_V_AUTO_DN
    assert flight.events[-2:] == ["Landing", "Landed"]


def test_land_is_refused_on_the_ground() -> None:
    flight = Flight()
    flight.ready()
    refused = flight.nav.land(flight.t_us, flight.state)
    assert (refused.result, refused.reason) == (Result.TEMPORARILY_REJECTED, "Land denied: not flying")
    assert flight.nav.mode is FlightMode.AUTO_LOITER


# --- return to launch ---------------------------------------------------------------------------------------


def rtl_phases(flight: Flight) -> list[tuple[RtlPhase, NavOutput]]:
    """Fly the return until the disarm; (phase the period began in, output) of every period."""
    seen = []
    while flight.nav.armed:
        phase = flight.nav.rtl_mode.phase
        seen.append((phase, flight.step()))
        assert len(seen) < 10_000
    return seen


def test_rtl_climbs_returns_at_rtl_return_alt_and_lands_at_home() -> None:
    flight = Flight({"RTL_RETURN_ALT": 15.0}, pos=(1.0, 1.0, 0.0))
    flight.airborne(10.0)
    assert flight.nav.reposition(flight.t_us, flight.state, (31.0, 41.0, 10.0), None).ok
    flight.run(30.0)
    assert flight.pos == pytest.approx((31.0, 41.0, 10.0))
    assert flight.nav.rtl(flight.t_us, flight.state).ok
    assert flight.nav.mode is FlightMode.AUTO_RTL
    assert flight.nav.rtl_mode.phase is RtlPhase.CLIMB
    seen = rtl_phases(flight)
    phases = [p for p, _ in seen]
    assert [p for k, p in enumerate(phases) if k == 0 or phases[k - 1] is not p] == [
        RtlPhase.CLIMB, RtlPhase.RETURN, RtlPhase.LAND,
    ]  # fmt: skip
    climb = [o for p, o in seen if p is RtlPhase.CLIMB]
    ret = [o for p, o in seen if p is RtlPhase.RETURN]
    land = [o for p, o in seen if p is RtlPhase.LAND and o.setpoint is not None]
    for out in climb:  # straight up over where it was
        assert out.setpoint is not None
        assert out.setpoint.pos_enu_m is not None
        assert out.setpoint.pos_enu_m[:2] == pytest.approx((31.0, 41.0))
    # the climb ends within NAV_MC_ALT_RAD of the return height; the return flies at it
    first_return = ret[0].setpoint
    assert first_return is not None
    assert first_return.pos_enu_m is not None
    assert first_return.pos_enu_m[2] >= 15.0 - 0.8
    assert flight.nav.guidance.hold is not None
    assert max(horizontal_speed(o) for o in ret) == pytest.approx(CRUISE, abs=1e-6)
    last_return = ret[-1].setpoint
    assert last_return is not None
    assert last_return.pos_enu_m is not None
    assert last_return.pos_enu_m[2] == pytest.approx(15.0)
    assert math.dist(last_return.pos_enu_m[:2], (1.0, 1.0)) < ACC_RAD  # within NAV_ACC_RAD of home
    for out in land:  # and descends over home
        assert out.setpoint is not None
        assert out.setpoint.pos_enu_m is not None
        assert math.dist(out.setpoint.pos_enu_m[:2], (1.0, 1.0)) < ACC_RAD
    assert flight.pos == pytest.approx((1.0, 1.0, 0.0), abs=1e-9)
    assert flight.events[-3:] == ["Returning to launch", "RTL: landing at home", "Landed"]


def test_rtl_from_above_the_return_altitude_returns_at_its_own_height() -> None:
    flight = Flight({"RTL_RETURN_ALT": 5.0})
    flight.airborne(12.0)
    flight.nav.reposition(flight.t_us, flight.state, (20.0, 0.0, 12.0), None)
    flight.run(15.0)
    assert flight.nav.rtl(flight.t_us, flight.state).ok
    seen = rtl_phases(flight)
    ret = [o for p, o in seen if p is RtlPhase.RETURN]
    for out in ret:
        assert out.setpoint is not None
        assert out.setpoint.pos_enu_m is not None
        assert out.setpoint.pos_enu_m[2] == pytest.approx(12.0)
    assert flight.pos == pytest.approx((0.0, 0.0, 0.0))


def test_rtl_refusals() -> None:
    flight = Flight()
    flight.ready()
    refused = flight.nav.rtl(flight.t_us, flight.state)
    assert (refused.result, refused.reason) == (Result.TEMPORARILY_REJECTED, "RTL denied: not flying")
    flight.airborne(3.0)
    flight.nav.commander.home = None
    no_home = flight.nav.rtl(flight.t_us, flight.state)
    assert (no_home.result, no_home.reason) == (Result.DENIED, "RTL denied: no home position")
    assert flight.nav.mode is FlightMode.AUTO_LOITER


# --- hold and reposition ------------------------------------------------------------------------------------


def test_posctl_and_loiter_hold_where_they_were_entered() -> None:
    flight = Flight()
    flight.airborne(5.0)
    assert flight.nav.set_mode(FlightMode.POSCTL, flight.t_us, flight.state).ok
    here = flight.pos
    for out in flight.run(5.0):
        assert out.mode is FlightMode.POSCTL
        assert out.setpoint is not None
        assert out.setpoint.pos_enu_m == here
    assert flight.events[-1] == "Mode POSCTL"
    # pushed away (a gust), the hold brings it back to the same point
    flight.put((here[0] + 1.0, here[1], here[2]))
    flight.run(5.0)
    assert flight.pos == pytest.approx(here, abs=1e-6)


def test_reposition_moves_the_hold_with_its_heading_and_is_refused_on_the_ground() -> None:
    flight = Flight()
    flight.ready()
    refused = flight.nav.reposition(flight.t_us, flight.state, (5.0, 5.0, 5.0), None)
    assert (refused.result, refused.reason) == (
        Result.TEMPORARILY_REJECTED,
        "Reposition denied: take off first",
    )
    flight.airborne(5.0)
    bad = flight.nav.reposition(flight.t_us, flight.state, (math.inf, 0.0, 5.0), None)
    assert (bad.result, bad.reason) == (Result.DENIED, "Reposition denied: target not finite")
    assert flight.nav.set_mode(FlightMode.POSCTL, flight.t_us, flight.state).ok
    assert flight.nav.reposition(flight.t_us, flight.state, (-10.0, 20.0, 8.0), 3 * math.pi / 2).ok
    assert flight.nav.mode is FlightMode.AUTO_LOITER
    outs = flight.run(15.0)
    assert flight.pos == pytest.approx((-10.0, 20.0, 8.0))
    assert outs[-1].setpoint is not None
    assert outs[-1].setpoint.yaw_rad == pytest.approx(-math.pi / 2)  # wrapped to (−π, π]
    assert max(horizontal_speed(o) for o in outs) <= CRUISE + 1e-9


def test_change_speed_limits_the_horizontal_speed_and_minus_one_restores_the_cruise() -> None:
    flight = Flight()
    flight.airborne(5.0)
    for bad in (0.05, 30.0):
        refused = flight.nav.change_speed(bad)
        assert (refused.result, refused.reason) == (Result.DENIED, f"Speed {bad:g} m/s out of range")
    assert flight.nav.change_speed(2.0).ok
    assert flight.nav.guidance.limits().vel_xy_m_s == 2.0
    flight.nav.reposition(flight.t_us, flight.state, (60.0, 0.0, 5.0), None)
    assert max(horizontal_speed(o) for o in flight.run(20.0)) == pytest.approx(2.0, abs=1e-9)
    for restore in (-1.0, math.nan):
        assert flight.nav.change_speed(3.0).ok
        assert flight.nav.change_speed(restore).ok
        assert flight.nav.guidance.speed_override is None
        assert flight.nav.guidance.limits().vel_xy_m_s == CRUISE
    flight.nav.reposition(flight.t_us, flight.state, (0.0, 0.0, 5.0), None)
    assert max(horizontal_speed(o) for o in flight.run(20.0)) == pytest.approx(CRUISE, abs=1e-9)


# --- offboard -----------------------------------------------------------------------------------------------


def test_offboard_needs_a_setpoint_younger_than_com_of_loss_t() -> None:
    flight = Flight({"COM_OF_LOSS_T": 0.5})
    flight.airborne(3.0)
    none = flight.nav.set_mode(FlightMode.OFFBOARD, flight.t_us, flight.state)
    assert (none.result, none.reason) == (Result.TEMPORARILY_REJECTED, "Offboard denied: no recent setpoint")
    flight.nav.offboard_setpoint(OffboardTarget(flight.t_us - 500_001, pos_enu_m=(0.0, 0.0, 3.0)))
    stale = flight.nav.set_mode(FlightMode.OFFBOARD, flight.t_us, flight.state)
    assert stale.result is Result.TEMPORARILY_REJECTED
    flight.nav.offboard_setpoint(OffboardTarget(flight.t_us - 500_000, pos_enu_m=(0.0, 0.0, 3.0)))
    assert flight.nav.set_mode(FlightMode.OFFBOARD, flight.t_us, flight.state).ok
    assert flight.nav.mode is FlightMode.OFFBOARD


def test_offboard_flies_the_setpoint_unsmoothed_holds_when_it_is_lost_and_resumes() -> None:
    flight = Flight()
    flight.airborne(3.0)
    target = OffboardTarget(flight.t_us, pos_enu_m=(2.0, 1.0, 4.0), yaw_rad=1.0, yaw_rate_rad_s=0.1)
    flight.nav.offboard_setpoint(target)
    assert flight.nav.set_mode(FlightMode.OFFBOARD, flight.t_us, flight.state).ok
    out = flight.step()
    assert out.setpoint is not None
    assert out.setpoint.pos_enu_m == (2.0, 1.0, 4.0)  # the position loop gets it as it is
    assert (out.setpoint.yaw_rad, out.setpoint.yaw_rate_rad_s) == (1.0, 0.1)
    velocity = OffboardTarget(flight.t_us, vel_enu_m_s=(1.0, 0.0, 0.0))
    flight.nav.offboard_setpoint(velocity)
    out = flight.step()
    assert out.setpoint is not None
    assert out.setpoint.pos_enu_m is None  # velocity only
    assert out.setpoint.vel_enu_m_s == (1.0, 0.0, 0.0)
    assert out.setpoint.yaw_rad == 1.0  # the last commanded heading is kept
    # no newer setpoint: within COM_OF_LOSS_T (1 s) offboard goes on, then holds where it is
    flight.run_until(lambda o: o.mode is not FlightMode.OFFBOARD, 2.0)
    assert 1_000_000 < flight.t_us - velocity.timestamp_us <= 1_000_000 + 20_000
    # the failsafe's Hold (COM_OBL_RC_ACT 0: Position, which is Hold without RC), not deferred
    assert flight.events[-1] == "Failsafe: offboard lost: hold"
    assert flight.nav.mode is FlightMode.AUTO_LOITER
    assert flight.nav.user_mode is FlightMode.OFFBOARD
    lost_at = flight.pos
    flight.run(5.0)
    assert math.dist(flight.pos, lost_at) < 1.0  # brakes from 1 m/s and holds near there
    final = flight.run(1.0)[-1].setpoint
    assert final is not None
    assert final.vel_enu_m_s == (0.0, 0.0, 0.0)
    # setpoints again: the operator's OFFBOARD resumes (PX4: the fallback clears with its condition)
    flight.nav.offboard_setpoint(OffboardTarget(flight.t_us, pos_enu_m=(0.0, 0.0, 5.0)))
    flight.run_until(lambda o: o.mode is FlightMode.OFFBOARD, 0.1)
    assert "Failsafe cleared: offboard lost" in flight.events


def test_offboard_attitude_target_bypasses_the_position_loop() -> None:
    flight = Flight()
    flight.airborne(3.0)
    q = euler_to_quat(0.1, 0.0, 0.5)
    flight.nav.offboard_setpoint(OffboardTarget(flight.t_us, q_enu_flu=q, thrust_norm=0.6))
    assert flight.nav.set_mode(FlightMode.OFFBOARD, flight.t_us, flight.state).ok
    out = flight.step()
    assert out.setpoint is None
    assert out.attitude == (q, 0.6)
    assert out.armed
    assert not out.idle
    # without a thrust the collective thrust is 0
    flight.nav.offboard_setpoint(OffboardTarget(flight.t_us, q_enu_flu=q))
    assert flight.step().attitude == (q, 0.0)
    # stale: back to a position setpoint and then to AUTO.LOITER
    flight.run_until(lambda o: o.mode is FlightMode.AUTO_LOITER, 2.0)
    assert flight.outputs[-1].attitude is None


# --- mode changes -------------------------------------------------------------------------------------------


def test_set_mode_refusals_and_the_same_mode_again() -> None:
    flight = Flight()
    flight.ready()
    nav = flight.nav
    assert nav.set_mode(FlightMode.AUTO_LOITER, flight.t_us, flight.state).ok  # already: no event
    refusals = {
        FlightMode.OFFBOARD: (Result.TEMPORARILY_REJECTED, "Offboard denied: no recent setpoint"),
        FlightMode.AUTO_MISSION: (Result.DENIED, "Mission denied: no valid mission"),
        FlightMode.AUTO_LAND: (Result.TEMPORARILY_REJECTED, "Land denied: not flying"),
        FlightMode.AUTO_RTL: (Result.TEMPORARILY_REJECTED, "RTL denied: not flying"),
    }
    for mode, expected in refusals.items():
        outcome = nav.set_mode(mode, flight.t_us, flight.state)
        assert (outcome.result, outcome.reason) == expected, mode
        assert nav.mode is FlightMode.AUTO_LOITER
    nav.commander.disarm(flight.t_us)
    takeoff = nav.set_mode(FlightMode.AUTO_TAKEOFF, flight.t_us, flight.state)
    assert (takeoff.result, takeoff.reason) == (Result.TEMPORARILY_REJECTED, "Takeoff denied: arm first")
    assert nav.set_mode(FlightMode.POSCTL, flight.t_us, flight.state).ok
    assert nav.events.drain()[-1] == "Mode POSCTL"


def test_the_setpoint_is_continuous_across_mode_changes() -> None:
    flight = Flight({"RTL_RETURN_ALT": 12.0})
    flight.airborne(8.0)
    nav = flight.nav

    def fly_then(seconds: float, change: object) -> None:
        flight.run(seconds)
        assert callable(change)
        outcome = change()
        assert outcome.ok, outcome

    fly_then(0.0, lambda: nav.reposition(flight.t_us, flight.state, (80.0, 0.0, 8.0), None))
    fly_then(4.0, lambda: nav.set_mode(FlightMode.POSCTL, flight.t_us, flight.state))  # at cruise speed
    fly_then(0.5, lambda: nav.rtl(flight.t_us, flight.state))  # still braking
    fly_then(3.0, lambda: nav.set_mode(FlightMode.AUTO_LOITER, flight.t_us, flight.state))
    fly_then(0.3, lambda: nav.land(flight.t_us, flight.state))
    flight.run(2.0)
    sps = [o.setpoint for o in flight.outputs[-int(10.8 / DT_S) :]]
    assert all(sp is not None and sp.pos_enu_m is not None for sp in sps)
    limits = nav.guidance.limits()
    for prev, cur in itertools.pairwise(sps):
        assert prev is not None
        assert cur is not None
        assert prev.pos_enu_m is not None
        assert cur.pos_enu_m is not None
        step = math.dist(prev.pos_enu_m, cur.pos_enu_m)
        assert step <= math.hypot(limits.vel_xy_m_s, limits.vel_up_m_s) * DT_S + 1e-9
        dv = math.dist(prev.vel_enu_m_s or (0, 0, 0), cur.vel_enu_m_s or (0, 0, 0))
        assert dv <= math.hypot(limits.acc_xy_m_s2, limits.acc_z_m_s2) * DT_S + 1e-9
    assert max(horizontal_speed(o) for o in flight.outputs[-int(10.8 / DT_S) :]) > 0.9 * CRUISE
