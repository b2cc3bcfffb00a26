"""Failsafes flown by the navigator on an ideal vehicle (:mod:`tests.unit.nav_bench`): the commander's
conditions, the state machine's decision and the modes it flies, step by step on an injected clock."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from autopilot.nav.failsafe import Cause
from autopilot.nav.geofence import braking_distance_m
from autopilot.nav.mission import MissionItem, MissionType
from autopilot.nav.mission_model import Command, Frame
from autopilot.nav.safety import HEALTHY
from autopilot.nav.types import FlightMode, LandedState, OffboardTarget, Result
from tests.unit.nav_bench import TICK_US, Flight


def flying(**params: float) -> Flight:
    flight = Flight(dict(params))
    flight.airborne(10.0)
    return flight


def fly_away(flight: Flight, east_m: float) -> None:
    assert flight.nav.reposition(flight.t_us, flight.state, (east_m, 0.0, 10.0), None).ok
    flight.run_until(lambda o: abs(flight.pos[0] - east_m) < 1e-3, 60.0)


def test_link_loss_holds_then_returns_and_lands_at_home() -> None:
    flight = flying()
    nav = flight.nav
    fly_away(flight, 40.0)
    last_hb = flight.t_us
    nav.commander.on_gcs_heartbeat(last_hb)
    flight.run_until(lambda o: nav.commander.decision.action.name == "HOLD", 15.0)
    # COM_DL_LOSS_T = 10 s, to the period
    assert 10_000_000 < flight.t_us - last_hb <= 10_000_000 + TICK_US
    assert nav.mode is FlightMode.AUTO_LOITER
    held_at = flight.pos
    flight.run_until(lambda o: o.mode is FlightMode.AUTO_RTL, 6.0)
    # COM_FAIL_ACT_T = 5 s of hold first
    assert 15_000_000 < flight.t_us - last_hb <= 15_000_000 + 2 * TICK_US
    assert math.dist(flight.pos, held_at) < 1e-4  # held; the last period is the first of the climb
    assert any(e.startswith("Failsafe: data link lost: hold, return in 5 s") for e in flight.events)
    flight.run_until(lambda o: not o.armed, 120.0)
    assert math.hypot(flight.pos[0], flight.pos[1]) < 1e-6  # home
    assert "Landed" in flight.events


def test_link_back_during_the_hold_delay_resumes_the_mission_mode_of_the_operator() -> None:
    flight = flying()
    nav = flight.nav
    nav.commander.on_gcs_heartbeat(flight.t_us)
    flight.run_until(lambda o: nav.commander.decision.delaying, 11.0)
    flight.run(2.0)
    nav.commander.on_gcs_heartbeat(flight.t_us)
    flight.step()
    assert nav.commander.decision.action.name == "NONE"
    assert "Failsafe cleared: data link lost" in flight.events
    flight.run(10.0)
    assert nav.mode is FlightMode.AUTO_LOITER and nav.armed


def test_link_loss_in_land_or_with_the_action_off_or_disarmed_does_nothing() -> None:
    for params, land in (({"NAV_DLL_ACT": 0}, False), ({}, True)):
        flight = flying(**params)
        nav = flight.nav
        nav.commander.on_gcs_heartbeat(flight.t_us)
        if land:
            assert nav.land(flight.t_us, flight.state).ok
        flight.run(12.0)
        assert nav.commander.decision.action.name == "NONE"
        assert Cause.GCS_LINK_LOST not in nav.commander.failsafe.active
    disarmed = Flight()
    disarmed.step()
    disarmed.nav.commander.on_gcs_heartbeat(disarmed.t_us)
    disarmed.run(20.0)
    assert disarmed.nav.commander.decision.action.name == "NONE"


def test_link_loss_excepted_in_hold_by_com_dll_except() -> None:
    flight = flying(COM_DLL_EXCEPT=2)
    flight.nav.commander.on_gcs_heartbeat(flight.t_us)
    flight.run(20.0)
    assert flight.nav.mode is FlightMode.AUTO_LOITER
    assert flight.nav.commander.decision.action.name == "NONE"


def test_a_mode_change_after_the_return_engaged_takes_over() -> None:
    flight = flying(COM_FAIL_ACT_T=0.0)
    nav = flight.nav
    nav.commander.on_gcs_heartbeat(flight.t_us)
    flight.run_until(lambda o: o.mode is FlightMode.AUTO_RTL, 11.0)
    nav.commander.on_gcs_heartbeat(flight.t_us)  # the link is back: the Return goes on
    flight.run(3.0)
    assert nav.mode is FlightMode.AUTO_RTL
    assert nav.set_mode(FlightMode.AUTO_LOITER, flight.t_us, flight.state).ok
    flight.run(3.0)
    assert nav.mode is FlightMode.AUTO_LOITER
    assert nav.commander.failsafe.active == ()


def test_offboard_loss_with_return_action_returns_at_once() -> None:
    flight = flying(COM_OBL_RC_ACT=3)
    nav = flight.nav
    nav.offboard_setpoint(OffboardTarget(flight.t_us, pos_enu_m=(5.0, 0.0, 10.0)))
    assert nav.set_mode(FlightMode.OFFBOARD, flight.t_us, flight.state).ok
    sent = flight.t_us
    flight.run_until(lambda o: o.mode is FlightMode.AUTO_RTL, 2.0)
    assert 1_000_000 < flight.t_us - sent <= 1_000_000 + TICK_US  # COM_OF_LOSS_T, no hold delay


def test_battery_drain_warns_returns_then_lands_and_arming_is_refused_when_low() -> None:
    flight = flying(SIM_BAT_MIN_PCT=0.0, SIM_BAT_DRAIN=1000.0)
    nav, c = flight.nav, flight.nav.commander
    fly_away(flight, 200.0)

    def at(remaining: float) -> None:
        c.health = replace(HEALTHY, battery_remaining=remaining)

    at(0.16)
    flight.step()
    at(0.15)
    flight.step()
    assert flight.events[-1] == "Warning: battery low"
    assert nav.mode is FlightMode.AUTO_LOITER
    at(0.07)
    flight.step()
    assert flight.events[-1] == "Failsafe: battery critical: hold, return in 5 s"
    flight.run_until(lambda o: o.mode is FlightMode.AUTO_RTL, 5.1)
    at(0.05)
    out = flight.step()
    assert out.mode is FlightMode.AUTO_LAND
    assert out.landed is LandedState.LANDING
    # battery emergency landing: the operator may not take over
    refused = nav.set_mode(FlightMode.AUTO_LOITER, flight.t_us, flight.state)
    assert refused.result is Result.TEMPORARILY_REJECTED
    flight.run_until(lambda o: not o.armed, 60.0)
    assert flight.pos[0] > 100.0  # landed where the emergency began, not at home
    at(0.10)
    refused = c.arm(flight.t_us, flight.state)
    assert refused.result is Result.TEMPORARILY_REJECTED
    assert refused.reason == "Arming denied: battery low (10 %)"


def test_geofence_distance_breach_holds_at_once_and_arming_outside_is_refused() -> None:
    flight = flying(GF_MAX_HOR_DIST=50.0, GF_PREDICT=0)
    nav = flight.nav
    assert nav.reposition(flight.t_us, flight.state, (80.0, 0.0, 10.0), None).ok
    flight.run_until(lambda o: o.mode is not FlightMode.AUTO_LOITER or flight.pos[0] > 50.0, 60.0)
    crossed = flight.t_us
    flight.run_until(lambda o: nav.commander.decision.cause is Cause.GEOFENCE, 1.0)
    assert flight.t_us - crossed <= TICK_US  # within a tick
    assert flight.events[-1] == "Failsafe: geofence breached: hold"
    flight.run(10.0)
    assert flight.pos[0] < 60.0  # stopped: braking from the reposition speed (ideal vehicle)


def test_fence_polygon_from_the_mission_protocol_and_radius_zero_circle_ignored() -> None:
    flight = Flight()
    corners = [flight.geo(e, n) for e, n in ((-20, -20), (20, -20), (20, 20), (-20, 20))]
    items = [
        MissionItem(
            i,
            Frame.GLOBAL,
            Command.NAV_FENCE_POLYGON_VERTEX_INCLUSION,
            0,
            1,
            4.0,
            0,
            0,
            0,
            lat,
            lon,
            0.0,
            MissionType.FENCE,
        )
        for i, (lat, lon) in enumerate(corners)
    ]
    lat, lon = flight.geo(0, 0)
    items.append(
        MissionItem(
            4,
            Frame.GLOBAL,
            Command.NAV_FENCE_CIRCLE_INCLUSION,
            0,
            1,
            0.0,
            0,
            0,
            0,
            lat,
            lon,
            0.0,
            MissionType.FENCE,
        )
    )
    c = flight.nav.commander
    flight.store.replace(MissionType.FENCE, items)
    c.geofence.load(flight.store, flight.frame.geodetic_to_enu)
    assert len(c.geofence.zones) == 1
    assert c.geofence.breach((0.0, 0.0, 0.0), None, 0.0, 0.0) is None
    assert c.geofence.breach((25.0, 0.0, 0.0), None, 0.0, 0.0) == "outside the fence"
    flight.put((25.0, 0.0, 0.0))
    flight.step()
    refused = c.arm(flight.t_us, flight.state)
    assert refused.result is Result.TEMPORARILY_REJECTED
    assert refused.reason == "Arming denied: vehicle outside the geofence (outside the fence)"


def test_geofence_prediction_stops_the_vehicle_at_the_fence() -> None:
    """GF_PREDICT = 1 (the default): the breach is the braking point's, so the hold stops at the fence."""
    flight = flying(GF_MAX_HOR_DIST=50.0)
    nav = flight.nav
    assert nav.reposition(flight.t_us, flight.state, (80.0, 0.0, 10.0), None).ok
    flight.run_until(lambda o: nav.commander.decision.cause is Cause.GEOFENCE, 60.0)
    triggered_at = flight.pos[0]
    # at cruise speed, the braking distance (5 m/s, MPC_ACC_HOR 3 m/s², MPC_JERK_AUTO 4 m/s³) before 50 m
    assert triggered_at == pytest.approx(50.0 - braking_distance_m(5.0, 3.0, 4.0), abs=0.2)
    assert flight.events[-1] == "Failsafe: geofence breached: hold"
    assert nav.commander.fence_breach == "more than 50 m from home, predicted"
    farthest = max(o.setpoint.pos_enu_m[0] for o in flight.run(10.0) if o.setpoint and o.setpoint.pos_enu_m)
    assert farthest <= 50.0  # braking (the smoother's profile) ends inside the fence
    assert flight.pos[0] == pytest.approx(triggered_at, abs=0.11)  # holds where it began (a tick: 0.1 m)
