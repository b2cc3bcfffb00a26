"""AUTO.MISSION through the navigator: a real :class:`MissionStore` and :class:`MissionExecutor`, flown by
the ideal vehicle of ``nav_bench``: waypoints, landing and return items, the end of a mission, speed
items, leaving and resuming."""

from __future__ import annotations

import math

import pytest

from autopilot.nav.mission import Command, MissionState
from autopilot.nav.types import FlightMode, LandedState, NavOutput, Result
from tests.unit.nav_bench import Flight, command, positional, waypoint


def speed_xy(out: NavOutput) -> float:
    sp = out.setpoint
    assert sp is not None
    vel = sp.vel_enu_m_s or (0.0, 0.0, 0.0)
    return math.hypot(vel[0], vel[1])


def closest_approach(outs: list[NavOutput], point: tuple[float, float, float]) -> float:
    return min(math.dist(o.setpoint.pos_enu_m, point) for o in outs if o.setpoint and o.setpoint.pos_enu_m)


def test_mission_mode_is_refused_without_a_mission() -> None:
    flight = Flight()
    flight.airborne(5.0)
    refused = flight.nav.set_mode(FlightMode.AUTO_MISSION, flight.t_us, flight.state)
    assert (refused.result, refused.reason) == (Result.DENIED, "Mission denied: no valid mission")
    assert flight.nav.mode is FlightMode.AUTO_LOITER


def test_waypoints_are_flown_in_order_then_the_mission_holds() -> None:
    flight = Flight()
    flight.airborne(5.0)
    a, b = (0.0, 20.0, 10.0), (20.0, 20.0, 10.0)
    flight.upload(
        [
            waypoint(0, flight.geo(0.0, 20.0), 10.0),
            waypoint(1, flight.geo(20.0, 20.0), 10.0, radius_m=0.1, yaw_deg=90),
        ]
    )
    assert flight.executor.current() == (0, 2, MissionState.NOT_STARTED)
    assert flight.nav.set_mode(FlightMode.AUTO_MISSION, flight.t_us, flight.state).ok
    outs = flight.run_until(lambda out: out.mode is not FlightMode.AUTO_MISSION, 60.0)
    assert flight.events[-2:] == ["Mode AUTO.MISSION", "Mission finished: holding"]
    assert flight.nav.mode is FlightMode.AUTO_LOITER
    assert flight.executor.pop_reached() == [0, 1]
    assert flight.executor.current() == (1, 2, MissionState.COMPLETE)
    assert closest_approach(outs, a) < 2.0  # NAV_ACC_RAD
    assert max(speed_xy(o) for o in outs) == pytest.approx(5.0, abs=1e-6)  # MPC_XY_CRUISE
    # the last waypoint's heading: 90° compass is east, ENU yaw 0
    held = flight.run(10.0)[-1].setpoint
    assert held is not None
    assert math.dist(held.pos_enu_m, b) < 0.1 + 0.02  # within its acceptance radius (and degE7 rounding)
    assert held.yaw_rad == pytest.approx(0.0, abs=1e-9)
    assert flight.pos[2] == pytest.approx(10.0, abs=1e-6)


def test_a_mission_armed_on_the_ground_takes_off_with_its_takeoff_item() -> None:
    flight = Flight(pos=(2.0, 3.0, 0.0))
    flight.step()
    flight.upload([
        positional(0, Command.NAV_TAKEOFF, (0, 0), 6.0),
        waypoint(1, flight.geo(2.0, 13.0), 6.0, radius_m=0.1),
    ])  # fmt: skip
    assert flight.nav.set_mode(
        FlightMode.AUTO_MISSION, flight.t_us, flight.state
    ).ok  # disarmed: selected only
    assert flight.nav.commander.arm(flight.t_us, flight.state).ok
    first = flight.step()
    assert first.landed is LandedState.IN_AIR  # AUTO.MISSION flies from the ground
    assert first.setpoint is not None
    outs = [first, *flight.run_until(lambda out: out.mode is FlightMode.AUTO_LOITER, 60.0)]
    # the takeoff goes straight up over where it started, then on to the waypoint
    climb = [o for o in outs if o.setpoint and o.setpoint.pos_enu_m and o.setpoint.pos_enu_m[2] < 5.0]
    assert all(o.setpoint.pos_enu_m[:2] == (2.0, 3.0) for o in climb if o.setpoint and o.setpoint.pos_enu_m)
    assert flight.executor.pop_reached() == [0, 1]
    flight.run(5.0)
    assert math.dist(flight.pos, (2.0, 13.0, 6.0)) < 0.1 + 0.02


def test_a_land_item_lands_where_the_mission_is_and_disarms() -> None:
    flight = Flight()
    flight.airborne(5.0)
    flight.upload([
        waypoint(0, flight.geo(15.0, 0.0), 8.0, radius_m=0.1),
        positional(1, Command.NAV_LAND, (0, 0), 0.0),  # lat/lon 0: where the mission is
    ])  # fmt: skip
    assert flight.nav.set_mode(FlightMode.AUTO_MISSION, flight.t_us, flight.state).ok
    flight.run_until(lambda out: out.mode is FlightMode.AUTO_LAND, 60.0)
    assert flight.nav.landed is LandedState.LANDING
    assert flight.executor.current() == (1, 2, MissionState.COMPLETE)
    flight.run_until(lambda out: not out.armed, 60.0)
    assert flight.pos == pytest.approx((15.0, 0.0, 0.0), abs=0.1)
    assert flight.events[-2:] == ["Landing", "Landed"]
    assert flight.executor.pop_reached() == [0, 1]


def test_a_return_item_returns_to_launch_and_lands_at_home() -> None:
    flight = Flight({"RTL_RETURN_ALT": 12.0}, pos=(-1.0, -1.0, 0.0))
    flight.airborne(5.0)
    flight.upload([waypoint(0, flight.geo(20.0, 10.0), 8.0), command(1, Command.NAV_RETURN_TO_LAUNCH)])
    assert flight.nav.set_mode(FlightMode.AUTO_MISSION, flight.t_us, flight.state).ok
    flight.run_until(lambda out: out.mode is FlightMode.AUTO_RTL, 60.0)
    assert flight.events[-1] == "Returning to launch"
    flight.run_until(lambda out: not out.armed, 120.0)
    assert flight.pos == pytest.approx((-1.0, -1.0, 0.0), abs=1e-6)
    assert "RTL: landing at home" in flight.events
    assert flight.executor.current()[2] == MissionState.COMPLETE


def test_a_speed_item_limits_the_legs_after_it() -> None:
    flight = Flight()
    flight.airborne(5.0)
    flight.upload([
        command(0, Command.DO_CHANGE_SPEED, 1.0, 2.0),
        waypoint(1, flight.geo(0.0, 30.0), 5.0),
        command(2, Command.DO_CHANGE_SPEED, 1.0, -1.0),  # back to the cruise speed
        waypoint(3, flight.geo(0.0, 0.0), 5.0),
    ])  # fmt: skip
    assert flight.nav.set_mode(FlightMode.AUTO_MISSION, flight.t_us, flight.state).ok
    first_leg = flight.run_until(lambda out: flight.executor.current()[0] == 3, 60.0)
    assert max(speed_xy(o) for o in first_leg) == pytest.approx(2.0, abs=1e-6)
    second_leg = flight.run_until(lambda out: out.mode is not FlightMode.AUTO_MISSION, 60.0)
    assert max(speed_xy(o) for o in second_leg) == pytest.approx(5.0, abs=1e-6)


def test_a_zero_speed_item_flies_at_the_cruise_speed() -> None:
    # PX4 takes a speed <= 0 as the default speed; a speed limit of 0 would have nothing to fly by
    flight = Flight()
    flight.airborne(5.0)
    flight.upload([command(0, Command.DO_CHANGE_SPEED, 1.0, 0.0), waypoint(1, flight.geo(0.0, 30.0), 5.0)])
    assert flight.nav.set_mode(FlightMode.AUTO_MISSION, flight.t_us, flight.state).ok
    outs = flight.run_until(lambda out: out.mode is not FlightMode.AUTO_MISSION, 60.0)
    assert flight.executor.pop_reached() == [0, 1]
    assert max(speed_xy(o) for o in outs if o.setpoint is not None) == pytest.approx(5.0, abs=1e-6)  # cruise


def test_leaving_the_mission_pauses_it_and_mission_again_resumes_at_the_current_item() -> None:
    flight = Flight()
    flight.airborne(5.0)
    flight.upload([
        waypoint(0, flight.geo(0.0, 10.0), 5.0),
        waypoint(1, flight.geo(10.0, 10.0), 5.0),
        waypoint(2, flight.geo(10.0, 0.0), 5.0),
    ])  # fmt: skip
    assert flight.nav.set_mode(FlightMode.AUTO_MISSION, flight.t_us, flight.state).ok
    flight.run_until(lambda out: flight.executor.current()[0] == 1, 60.0)
    flight.run(1.0)  # on the way to item 1
    assert flight.nav.set_mode(FlightMode.AUTO_LOITER, flight.t_us, flight.state).ok
    assert flight.executor.current() == (1, 3, MissionState.PAUSED)
    stopped_at = flight.run(5.0)[-1].setpoint
    assert stopped_at is not None
    assert stopped_at.pos_enu_m is not None
    assert math.dist(stopped_at.pos_enu_m, (10.0, 10.0, 5.0)) > 3.0  # held short of item 1
    assert flight.nav.set_mode(FlightMode.AUTO_MISSION, flight.t_us, flight.state).ok
    assert flight.executor.current() == (1, 3, MissionState.ACTIVE)
    flight.run_until(lambda out: out.mode is not FlightMode.AUTO_MISSION, 60.0)
    assert flight.executor.pop_reached() == [0, 1, 2]


@pytest.mark.xfail(
    strict=True,
    reason="set_mode pauses the mission runner only for modes it switches to itself: RTL, LAND, TAKEOFF "
    "(and DO_REPOSITION) leave AUTO.MISSION without MissionRunner.pause(), so MISSION_CURRENT keeps "
    "reporting ACTIVE while the vehicle returns",
)
def test_rtl_during_a_mission_pauses_it() -> None:
    flight = Flight()
    flight.airborne(5.0)
    flight.upload([waypoint(0, flight.geo(0.0, 30.0), 5.0), waypoint(1, flight.geo(30.0, 30.0), 5.0)])
    assert flight.nav.set_mode(FlightMode.AUTO_MISSION, flight.t_us, flight.state).ok
    flight.run(2.0)
    assert flight.executor.current()[2] == MissionState.ACTIVE
    assert flight.nav.set_mode(FlightMode.AUTO_RTL, flight.t_us, flight.state).ok
    flight.step()
    assert flight.nav.mode is FlightMode.AUTO_RTL
    assert flight.executor.current()[2] == MissionState.PAUSED


@pytest.mark.xfail(
    strict=True,
    reason="the end of the mission holds where the trajectory was when the last waypoint was accepted "
    "(up to NAV_ACC_RAD short of it, 2 m by default), not at the last waypoint as PX4 loiters",
)
def test_the_finished_mission_holds_at_its_last_waypoint() -> None:
    flight = Flight()
    flight.airborne(5.0)
    flight.upload([waypoint(0, flight.geo(0.0, 30.0), 5.0)])  # default acceptance radius
    assert flight.nav.set_mode(FlightMode.AUTO_MISSION, flight.t_us, flight.state).ok
    flight.run_until(lambda out: out.mode is not FlightMode.AUTO_MISSION, 60.0)
    flight.run(10.0)
    assert math.dist(flight.pos, (0.0, 30.0, 5.0)) < 0.5


@pytest.mark.xfail(
    strict=True,
    reason="a NAV_LAND item's latitude/longitude are ignored (MissionLand carries no position): the vehicle "
    "lands where the previous item left it instead of at the item's location (MAV_CMD_NAV_LAND: land at "
    "location; PX4 flies there first)",
)
def test_a_land_item_with_a_position_lands_there() -> None:
    flight = Flight()
    flight.airborne(5.0)
    flight.upload([
        waypoint(0, flight.geo(0.0, 10.0), 5.0, radius_m=0.1),
        positional(1, Command.NAV_LAND, flight.geo(15.0, 10.0), 0.0),
    ])  # fmt: skip
    assert flight.nav.set_mode(FlightMode.AUTO_MISSION, flight.t_us, flight.state).ok
    flight.run_until(lambda out: not out.armed, 120.0)
    assert math.dist(flight.pos[:2], (15.0, 10.0)) < 1.0
