"""The commander on its own: arming and its checks, home, the landed state, the automatic disarms.

A real :class:`Navigator` is the commander's listener (its mode's own arming checks); the vehicle is
a :class:`VehicleState` we put where we want, with simulated times.
"""

from __future__ import annotations

import pytest

from autopilot.nav.commander import Commander, Readiness
from autopilot.nav.navigator import Navigator
from autopilot.nav.types import Events, FlightMode, LandedState, OffboardTarget, Result
from autopilot.params import ParamStore
from tests.unit.nav_bench import T0_US, TICK_US, Flight, state_at

LIMIT_S = 10.0  # COM_DISARM_PRFLT default


def navigator(**params: float) -> Navigator:
    return Navigator(ParamStore(params))


# --- arming ------------------------------------------------------------------------------------------------


def test_arming_is_denied_without_an_estimate_and_allowed_when_forced() -> None:
    nav = navigator()
    c = nav.commander
    refused = c.arm(T0_US, None)
    assert refused.result is Result.TEMPORARILY_REJECTED
    assert refused.reason == "Arming denied: no position estimate yet"
    assert not c.armed
    assert nav.events.drain() == ()
    forced = c.arm(T0_US, None, force=True)
    assert forced.ok
    assert c.armed
    assert c.home is None  # nowhere to put it
    assert nav.events.drain() == ("Armed",)
    # armed, but without an estimate nothing flies: the rotors stay stopped
    assert c.update(T0_US + TICK_US, None, nav.mode, 0.0) is Readiness.DISARMED
    assert c.armed


def test_arming_again_is_accepted_and_changes_nothing() -> None:
    nav = navigator()
    c = nav.commander
    assert c.arm(T0_US, state_at(T0_US, (1.0, 2.0, 0.0))).ok
    assert c.arm(T0_US + 5 * TICK_US, state_at(T0_US, (7.0, 7.0, 0.0))).ok
    assert c.home is not None
    assert c.home.pos_enu_m == (1.0, 2.0, 0.0)
    assert nav.events.drain() == ("Armed",)


def test_offboard_without_setpoints_cannot_be_armed_even_forced() -> None:
    nav = navigator()
    st = state_at(T0_US)
    nav.offboard_setpoint(OffboardTarget(T0_US, pos_enu_m=(0.0, 0.0, 2.0)))
    assert nav.set_mode(FlightMode.OFFBOARD, T0_US, st).ok
    nav.offboard_mode.target = None  # the setpoints are gone again
    for force in (False, True):
        refused = nav.commander.arm(T0_US, st, force=force)
        assert refused.result is Result.TEMPORARILY_REJECTED
        assert refused.reason == "Arming denied: offboard mode without setpoints"
    nav.offboard_setpoint(OffboardTarget(T0_US, pos_enu_m=(0.0, 0.0, 2.0)))
    assert nav.commander.arm(T0_US, st).ok


def test_mission_mode_without_a_mission_cannot_be_armed() -> None:
    flight = Flight()
    nav = flight.nav
    flight.upload([])  # an empty plan: no mission
    nav.mode = FlightMode.AUTO_MISSION  # (set_mode refuses it; a cleared mission leaves the mode)
    refused = nav.commander.arm(T0_US, flight.state)
    assert refused.result is Result.TEMPORARILY_REJECTED
    assert refused.reason == "Arming denied: no valid mission"
    assert not nav.commander.armed


def test_arming_starts_the_trajectory_at_the_vehicle_at_rest() -> None:
    nav = navigator()
    st = state_at(T0_US, (3.0, -4.0, 1.0), yaw=0.5)
    assert nav.guidance.smoother is None
    assert nav.commander.arm(T0_US, st).ok
    sm = nav.guidance.smoother
    assert sm is not None
    assert sm.pos_enu_m == (3.0, -4.0, 1.0)
    assert sm.at_rest
    assert sm.yaw_rad == pytest.approx(0.5)
    assert nav.guidance.hold == (3.0, -4.0, 1.0)


# --- home ---------------------------------------------------------------------------------------------------


def test_home_is_provisional_until_arming_then_stays_where_the_vehicle_armed() -> None:
    nav = navigator()
    c = nav.commander
    assert c.home is None
    c.update(T0_US, None, nav.mode, 0.0)
    assert c.home is None  # no estimate, no home
    c.update(T0_US + TICK_US, state_at(T0_US, (1.0, 1.0, 0.0), yaw=0.3), nav.mode, 0.0)
    assert c.home is not None
    assert c.home.pos_enu_m == (1.0, 1.0, 0.0)
    assert c.home.yaw_rad == pytest.approx(0.3)
    c.update(T0_US + 2 * TICK_US, state_at(T0_US, (2.0, 1.0, 0.0)), nav.mode, 0.0)
    assert c.home.pos_enu_m == (2.0, 1.0, 0.0)  # provisional: follows the estimate
    assert c.arm(T0_US + 3 * TICK_US, state_at(T0_US, (5.0, 6.0, 0.5), yaw=-1.0)).ok
    assert c.home.pos_enu_m == (5.0, 6.0, 0.5)
    assert c.home.yaw_rad == pytest.approx(-1.0)
    assert c.disarm(T0_US + 4 * TICK_US).ok
    c.update(T0_US + 5 * TICK_US, state_at(T0_US, (9.0, 9.0, 0.0)), nav.mode, 0.0)
    assert c.home.pos_enu_m == (5.0, 6.0, 0.5)  # after a flight home stays where it was armed


def test_do_set_home_is_kept_across_arming_with_the_previous_heading() -> None:
    nav = navigator()
    c = nav.commander
    c.update(T0_US, state_at(T0_US, (1.0, 1.0, 0.0), yaw=0.7), nav.mode, 0.0)
    assert c.set_home((10.0, 20.0, 3.0)).ok
    assert c.home is not None
    assert c.home.pos_enu_m == (10.0, 20.0, 3.0)
    assert c.home.yaw_rad == pytest.approx(0.7)
    c.update(T0_US + TICK_US, state_at(T0_US, (2.0, 2.0, 0.0)), nav.mode, 0.0)
    assert c.home.pos_enu_m == (10.0, 20.0, 3.0)  # no longer provisional
    assert c.arm(T0_US + 2 * TICK_US, state_at(T0_US, (2.0, 2.0, 0.0))).ok
    assert c.home.pos_enu_m == (10.0, 20.0, 3.0)
    assert c.home_z() == 3.0


def test_set_home_refuses_a_non_finite_position() -> None:
    c = navigator().commander
    refused = c.set_home((float("nan"), 0.0, 0.0))
    assert refused.result is Result.DENIED
    assert refused.reason == "Home not finite"
    assert c.home is None
    assert c.home_z() == 0.0


# --- disarming ----------------------------------------------------------------------------------------------


def test_disarm_on_the_ground_is_accepted() -> None:
    flight = Flight()
    flight.ready()
    assert flight.nav.commander.disarm(flight.t_us).ok
    assert not flight.nav.armed
    assert flight.nav.commander.disarm(flight.t_us).ok  # already disarmed: accepted
    assert flight.nav.events.drain()[-1:] == ("Disarmed",)


def test_disarm_in_the_air_is_refused_unless_forced_which_kills() -> None:
    flight = Flight()
    flight.airborne(5.0)
    c = flight.nav.commander
    assert c.landed is LandedState.IN_AIR
    refused = c.disarm(flight.t_us)
    assert refused.result is Result.DENIED
    assert refused.reason == "Disarming denied: vehicle is flying (use force to kill)"
    assert c.armed
    assert c.disarm(flight.t_us, force=True).ok
    assert not c.armed
    assert c.landed is LandedState.ON_GROUND
    assert flight.step().events == ("Killed in the air",)
    assert flight.nav.guidance.smoother is None  # no trajectory any more


# --- the automatic disarms --------------------------------------------------------------------------------


@pytest.mark.parametrize("limit_s", [LIMIT_S, 2.5])
def test_preflight_disarm_comes_exactly_after_com_disarm_prflt(limit_s: float) -> None:
    nav = navigator(COM_DISARM_PRFLT=limit_s)
    c = nav.commander
    st = state_at(T0_US)
    assert c.arm(T0_US, st).ok
    nav.events.drain()
    limit_us = round(limit_s * 1e6)
    for t in (T0_US + TICK_US, T0_US + limit_us // 2, T0_US + limit_us):
        assert c.update(t, st, nav.mode, 0.5) is Readiness.IDLE, t
        assert c.armed
    assert nav.events.drain() == ()
    assert c.update(T0_US + limit_us + 1, st, nav.mode, 0.5) is Readiness.DISARMED
    assert not c.armed
    assert nav.events.drain() == ("Disarmed: no takeoff",)


@pytest.mark.parametrize("limit_s", [0.0, -1.0])
def test_preflight_disarm_is_off_at_zero_or_less(limit_s: float) -> None:
    nav = navigator(COM_DISARM_PRFLT=limit_s)
    st = state_at(T0_US)
    assert nav.commander.arm(T0_US, st).ok
    assert nav.commander.update(T0_US + 300_000_000, st, nav.mode, 0.5) is Readiness.IDLE
    assert nav.commander.armed


def test_touchdown_while_landing_disarms() -> None:
    flight = Flight()
    flight.airborne(4.0)
    assert flight.nav.land(flight.t_us, flight.state).ok
    assert flight.nav.landed is LandedState.LANDING
    flight.run_until(lambda out: flight.pos[2] == flight.ground_z, 30.0)
    assert flight.nav.armed  # touched down: the land detector needs about a second of evidence
    after_touchdown = flight.run_until(lambda out: not out.armed, 5.0)
    assert 0.9 <= len(after_touchdown) * TICK_US / 1e6 <= 2.0
    assert flight.events[-2:] == ["Landing", "Landed"]
    assert flight.nav.landed is LandedState.ON_GROUND
    assert flight.nav.mode is FlightMode.AUTO_LOITER  # AUTO.LAND gives way on the ground


def test_hovering_on_the_ground_in_landing_does_not_disarm_while_the_thrust_is_high() -> None:
    nav = navigator()
    c = nav.commander
    st = state_at(T0_US)
    assert c.arm(T0_US, st).ok
    up = state_at(T0_US, (0.0, 0.0, 2.0))
    c.landed = LandedState.TAKEOFF
    assert c.update(T0_US + TICK_US, up, FlightMode.AUTO_TAKEOFF, 1.0) is Readiness.FLYING
    c.landed = LandedState.LANDING
    t = T0_US + TICK_US
    for _ in range(200):  # 4 s at rest on the ground, but at hover thrust: no touchdown evidence
        t += TICK_US
        assert c.update(t, st, FlightMode.AUTO_LAND, 1.0) is Readiness.FLYING
    assert c.armed


# --- the landed state ---------------------------------------------------------------------------------------


def test_takeoff_becomes_in_air_above_half_a_metre() -> None:
    nav = navigator()
    c = nav.commander
    assert c.arm(T0_US, state_at(T0_US)).ok
    c.landed = LandedState.TAKEOFF  # (what AUTO.TAKEOFF sets on entering)
    t = T0_US
    for z, expected in ((0.2, LandedState.TAKEOFF), (0.5, LandedState.TAKEOFF), (0.51, LandedState.IN_AIR)):
        t += TICK_US
        assert c.update(t, state_at(t, (0.0, 0.0, z)), FlightMode.AUTO_TAKEOFF, 1.0) is Readiness.FLYING
        assert c.landed is expected, z
    assert c.in_air


def test_takeoff_left_for_another_mode_counts_as_in_air() -> None:
    nav = navigator()
    c = nav.commander
    assert c.arm(T0_US, state_at(T0_US)).ok
    c.landed = LandedState.TAKEOFF
    assert (
        c.update(T0_US + TICK_US, state_at(T0_US, (0.0, 0.0, 0.1)), FlightMode.POSCTL, 1.0)
        is Readiness.FLYING
    )
    assert c.landed is LandedState.IN_AIR


@pytest.mark.parametrize("mode", [FlightMode.OFFBOARD, FlightMode.AUTO_MISSION])
def test_offboard_and_mission_fly_from_the_ground(mode: FlightMode) -> None:
    nav = navigator()
    c = nav.commander
    st = state_at(T0_US)
    assert c.arm(T0_US, st).ok
    assert c.update(T0_US + TICK_US, st, FlightMode.AUTO_LOITER, 0.5) is Readiness.IDLE
    assert c.landed is LandedState.ON_GROUND
    assert c.update(T0_US + 2 * TICK_US, st, mode, 0.5) is Readiness.FLYING
    assert c.landed is LandedState.IN_AIR
    # and they are never disarmed for "no takeoff"
    assert c.update(T0_US + round(2 * LIMIT_S * 1e6), st, mode, 0.5) is Readiness.FLYING
    assert c.armed


@pytest.mark.xfail(
    strict=True,
    reason="OFFBOARD/AUTO.MISSION set IN_AIR at once on the ground and only LANDING ever ends it: the land "
    "detector's 'landed' is ignored, so a vehicle armed in OFFBOARD that never left the ground cannot be "
    "disarmed without force (PX4 allows a disarm whenever the land detector says landed)",
)
def test_armed_in_offboard_but_still_on_the_ground_can_be_disarmed() -> None:
    nav = navigator()
    st = state_at(T0_US)
    nav.offboard_setpoint(OffboardTarget(T0_US, pos_enu_m=(0.0, 0.0, 0.0)))
    assert nav.set_mode(FlightMode.OFFBOARD, T0_US, st).ok
    assert nav.commander.arm(T0_US, st).ok
    t = T0_US
    for _ in range(150):  # 3 s resting on the ground at low thrust: the land detector says landed
        t += TICK_US
        nav.offboard_setpoint(OffboardTarget(t, pos_enu_m=(0.0, 0.0, 0.0)))
        nav.update(t, state_at(t), TICK_US / 1e6, 0.3)
    assert nav.commander.disarm(t).ok


def test_readiness_over_a_flight() -> None:
    nav = navigator()
    c = nav.commander
    st = state_at(T0_US)
    assert c.update(T0_US, st, nav.mode, 0.0) is Readiness.DISARMED  # disarmed
    assert c.arm(T0_US, st).ok
    assert c.update(T0_US + TICK_US, st, nav.mode, 0.5) is Readiness.IDLE  # armed, waiting on the ground
    assert c.update(T0_US + 2 * TICK_US, None, nav.mode, 0.5) is Readiness.DISARMED  # estimate lost
    assert nav.takeoff(T0_US, st, 3.0).ok
    assert c.update(T0_US + 3 * TICK_US, st, nav.mode, 1.0) is Readiness.FLYING
    assert c.disarm(T0_US + 4 * TICK_US, force=True).ok
    assert c.update(T0_US + 5 * TICK_US, st, nav.mode, 0.0) is Readiness.DISARMED


def test_events_come_in_the_order_they_happened() -> None:
    flight = Flight()
    flight.ready()
    assert flight.nav.takeoff(flight.t_us, flight.state, 3.0).ok
    first = flight.step()
    assert first.events == ("Armed", "Takeoff to 3.0 m")
    flight.run_until(lambda out: out.mode is FlightMode.AUTO_LOITER, 30.0)
    assert flight.nav.rtl(flight.t_us, flight.state).ok
    flight.run_until(lambda out: not out.armed, 120.0)
    assert flight.events == [
        "Armed", "Takeoff to 3.0 m", "Takeoff complete: holding", "Returning to launch",
        "RTL: landing at home", "Landed",
    ]  # fmt: skip
    assert flight.nav.events.drain() == ()  # each event goes out once


def test_reset_forgets_the_flight_but_keeps_the_listener() -> None:
    events = Events()
    params = ParamStore()
    nav = Navigator(params)
    c = Commander(params, events)
    c.bind(nav)
    st = state_at(T0_US, (4.0, 4.0, 0.0))
    c.update(T0_US, st, nav.mode, 0.0)
    assert c.arm(T0_US, st).ok
    assert c.set_home((1.0, 1.0, 1.0)).ok
    c.reset()
    assert not c.armed
    assert c.home is None
    assert c.landed is LandedState.ON_GROUND
    # the listener is still asked: OFFBOARD without setpoints refuses the arming
    nav.mode = FlightMode.OFFBOARD
    refused = c.arm(T0_US, st)
    assert refused.reason == "Arming denied: offboard mode without setpoints"
    # and still told: arming starts the navigator's trajectory
    nav.mode = FlightMode.AUTO_LOITER
    nav.guidance.smoother = None
    assert c.arm(T0_US, st).ok
    assert nav.guidance.smoother is not None
    assert c.home is not None
    assert c.home.pos_enu_m == (4.0, 4.0, 0.0)  # DO_SET_HOME was forgotten
    assert events.drain() == ("Armed", "Armed")
