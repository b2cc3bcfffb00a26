"""The mission executor on its own: what each item makes the vehicle fly, when an item is reached, the
MISSION_CURRENT fields, pause/resume and restart. Items are built as the mission service stores them
(:class:`MissionItem` into a real :class:`MissionStore`); positions go through a real LocalFrame."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from autopilot.geodesy import LocalFrame
from autopilot.messages import VehicleState
from autopilot.nav.mission import Command, Frame, MissionItem, MissionState, MissionStore, MissionType
from autopilot.nav.mission_executor import MissionExecutor
from autopilot.nav.types import Home, MissionGoto, MissionLand, MissionRtl, Result
from autopilot.params import ParamStore
from autopilot.rotation import Vec3
from tests.unit.nav_bench import NAN, ORIGIN_LLA, T0_US, command, positional, state_at, waypoint

HOME = Home((0.0, 0.0, 2.0), 0.0)  # home 2 m above the local origin
FRAME = LocalFrame(*ORIGIN_LLA)
HOME_AMSL = FRAME.enu_to_geodetic(*HOME.pos_enu_m)[2]
DEGE7_M = 0.02  # what rounding positions to degE7 may move them by [m]


def geo(east_m: float, north_m: float) -> tuple[int, int]:
    lat, lon, _ = FRAME.enu_to_geodetic(east_m, north_m, 0.0)
    return round(lat * 1e7), round(lon * 1e7)


class Bench:
    """An executor over a store; the origin and home altitude can be withheld."""

    def __init__(self, items: list[MissionItem], params: dict[str, float] | None = None) -> None:
        self.store = MissionStore()
        self.origin_known = True
        self.home_known = True
        self.executor = MissionExecutor(self.store, ParamStore(params or {}), self._to_local, self._home_amsl)
        if items:
            self.store.replace(MissionType.MISSION, items)

    def _to_local(self, lat: float, lon: float, alt: float) -> Vec3 | None:
        return FRAME.geodetic_to_enu(lat, lon, alt) if self.origin_known else None

    def _home_amsl(self) -> float | None:
        return HOME_AMSL if self.home_known else None

    def target(self, t_us: int, state: VehicleState) -> MissionGoto | MissionLand | MissionRtl | None:
        return self.executor.target(t_us, state, HOME)

    def goto(self, t_us: int, state: VehicleState) -> MissionGoto:
        step = self.target(t_us, state)
        assert isinstance(step, MissionGoto), step
        return step

    def started(self) -> Bench:
        assert self.executor.start(T0_US, state_at(T0_US)).ok
        return self


def at(pos: Vec3, t_us: int = T0_US, yaw: float = 0.0) -> VehicleState:
    return state_at(t_us, pos, yaw=yaw)


# --- what each item flies -----------------------------------------------------------------------------------


def test_waypoint_target_in_the_local_frame_above_home() -> None:
    bench = Bench([waypoint(0, geo(30.0, -40.0), 10.0)]).started()
    step = bench.goto(T0_US, at((0.0, 0.0, 2.0)))
    assert step.pos_enu_m == pytest.approx((30.0, -40.0, 12.0), abs=DEGE7_M)  # 10 m above home
    assert step.speed_m_s is None  # the cruise speed
    assert step.yaw_rad == 0.0  # yaw NaN: the heading it has


def test_waypoint_in_an_amsl_frame_and_over_the_current_position() -> None:
    lat, lon = geo(5.0, 5.0)
    amsl = MissionItem(
        0, Frame.GLOBAL_INT, Command.NAV_WAYPOINT, 1, 1, 0, 0, 0, NAN, lat, lon, HOME_AMSL + 7.0
    )
    here = MissionItem(1, Frame.GLOBAL_RELATIVE_ALT_INT, Command.NAV_WAYPOINT, 0, 1, 0, 0, 0, NAN, 0, 0, 4.0)
    bench = Bench([amsl, here]).started()
    assert bench.goto(T0_US, at((0.0, 0.0, 2.0))).pos_enu_m == pytest.approx((5.0, 5.0, 9.0), abs=DEGE7_M)
    # reached: item 1 (lat/lon 0, 0) begins at once, over where the vehicle is then, 4 m above home
    assert bench.goto(T0_US, at((5.0, 5.0, 9.0))).pos_enu_m == (5.0, 5.0, 6.0)
    assert bench.executor.current()[0] == 1
    assert bench.goto(T0_US, at((6.0, 4.0, 8.0))).pos_enu_m == (5.0, 5.0, 6.0)  # fixed when it began


@pytest.mark.parametrize(("yaw_deg", "yaw_enu"), [(0.0, math.pi / 2), (90.0, 0.0), (180.0, -math.pi / 2)])
def test_waypoint_yaw_is_a_compass_heading(yaw_deg: float, yaw_enu: float) -> None:
    bench = Bench([waypoint(0, geo(0.0, 10.0), 5.0, yaw_deg=yaw_deg)]).started()
    assert bench.goto(T0_US, at((0.0, 0.0, 7.0), yaw=1.0)).yaw_rad == pytest.approx(yaw_enu)


@pytest.mark.parametrize(("radius", "accepted_within"), [(NAN, 2.0), (0.0, 2.0), (5.0, 5.0), (0.5, 0.5)])
def test_waypoint_acceptance_radius_param2_else_nav_acc_rad(radius: float, accepted_within: float) -> None:
    items = [waypoint(0, geo(0.0, 20.0), 5.0, radius_m=radius), waypoint(1, geo(0.0, 40.0), 5.0)]
    bench = Bench(items).started()
    bench.goto(T0_US, at((0.0, 0.0, 7.0)))
    outside = accepted_within + 0.1
    bench.goto(T0_US, at((0.0, 20.0 - outside, 7.0)))
    assert bench.executor.current()[0] == 0
    assert bench.executor.pop_reached() == []
    step = bench.goto(T0_US, at((0.0, 20.0 - accepted_within + 0.1, 7.0)))
    assert step.pos_enu_m == pytest.approx((0.0, 40.0, 7.0), abs=DEGE7_M)  # on to the next one at once
    assert bench.executor.pop_reached() == [0]
    assert bench.executor.pop_reached() == []  # once


def test_waypoint_needs_the_height_within_nav_mc_alt_rad() -> None:
    bench = Bench([waypoint(0, geo(0.0, 0.0), 10.0), waypoint(1, geo(9.0, 0.0), 10.0)]).started()
    bench.goto(T0_US, at((0.0, 0.0, 12.0 - 0.81)))  # over it, 0.81 m low (NAV_MC_ALT_RAD 0.8)
    assert bench.executor.current()[0] == 0
    bench.goto(T0_US, at((0.0, 0.0, 12.0 - 0.79)))
    assert bench.executor.current()[0] == 1


def test_waypoint_hold_time_counts_from_the_arrival() -> None:
    bench = Bench([waypoint(0, geo(0.0, 10.0), 5.0, hold_s=3.0), waypoint(1, geo(0.0, 20.0), 5.0)]).started()
    there = (0.0, 10.0, 7.0)
    bench.goto(T0_US, at((0.0, 0.0, 7.0)))  # on the way: the clock does not run
    arrived_us = T0_US + 10_000_000
    for t in (arrived_us, arrived_us + 2_999_999):
        assert bench.goto(t, at(there, t)).pos_enu_m == pytest.approx(there, abs=DEGE7_M)
        assert bench.executor.current()[0] == 0
    step = bench.goto(arrived_us + 3_000_000, at(there))
    assert step.pos_enu_m == pytest.approx((0.0, 20.0, 7.0), abs=DEGE7_M)
    assert bench.executor.pop_reached() == [0]


def test_takeoff_item_climbs_over_where_it_began() -> None:
    bench = Bench([positional(0, Command.NAV_TAKEOFF, geo(50.0, 50.0), 6.0), waypoint(1, geo(0, 9), 6.0)])
    bench.started()
    step = bench.goto(T0_US, at((1.0, 2.0, 2.0)))
    assert step.pos_enu_m == (1.0, 2.0, 8.0)  # its own latitude and longitude are not flown to
    assert bench.goto(T0_US, at((1.5, 2.5, 5.0))).pos_enu_m == (1.0, 2.0, 8.0)  # fixed when it began
    bench.goto(T0_US, at((1.0, 2.0, 7.5)))
    assert bench.executor.pop_reached() == [0]


def test_loiter_time_item_waits_there_for_param1_seconds() -> None:
    bench = Bench([
        positional(0, Command.NAV_LOITER_TIME, geo(10.0, 0.0), 5.0, p1=2.0),
        command(1, Command.NAV_RETURN_TO_LAUNCH),
    ]).started()  # fmt: skip
    there = (10.0, 0.0, 7.0)
    assert bench.goto(T0_US, at((0.0, 0.0, 7.0))).pos_enu_m == pytest.approx(there, abs=DEGE7_M)
    bench.goto(T0_US + 1_000_000, at(there))
    bench.goto(T0_US + 2_999_999, at(there))
    assert isinstance(bench.target(T0_US + 3_000_000, at(there)), MissionRtl)
    assert bench.executor.pop_reached() == [0, 1]


def test_delay_item_holds_the_position_it_began_at() -> None:
    bench = Bench([command(0, Command.NAV_DELAY, 1.5), waypoint(1, geo(0.0, 30.0), 5.0)]).started()
    here = (3.0, 4.0, 6.0)
    step = bench.goto(T0_US, at(here, yaw=0.4))
    assert step.pos_enu_m == here
    assert step.yaw_rad == pytest.approx(0.4)
    assert bench.goto(T0_US + 1_499_999, at((3.2, 4.0, 6.0))).pos_enu_m == here
    step = bench.goto(T0_US + 1_500_000, at((3.2, 4.0, 6.0)))
    assert step.pos_enu_m == pytest.approx((0.0, 30.0, 7.0), abs=DEGE7_M)
    assert bench.executor.pop_reached() == [0]


def test_change_speed_applies_to_the_following_items_and_minus_one_restores_cruise() -> None:
    bench = Bench([
        command(0, Command.DO_CHANGE_SPEED, 1.0, 3.0),
        waypoint(1, geo(0.0, 10.0), 5.0),
        command(2, Command.DO_CHANGE_SPEED, 1.0, -1.0),
        waypoint(3, geo(0.0, 20.0), 5.0),
    ]).started()  # fmt: skip
    assert bench.goto(T0_US, at((0.0, 0.0, 7.0))).speed_m_s == 3.0
    assert bench.executor.current()[0] == 1
    step = bench.goto(T0_US, at((0.0, 10.0, 7.0)))  # reached 1; 2 passes at once
    assert step.speed_m_s is None
    assert step.pos_enu_m == pytest.approx((0.0, 20.0, 7.0), abs=DEGE7_M)
    assert bench.executor.pop_reached() == [0, 1, 2]


def test_a_zero_speed_item_gives_no_zero_speed_limit() -> None:
    bench = Bench([command(0, Command.DO_CHANGE_SPEED, 1.0, 0.0), waypoint(1, geo(0.0, 10.0), 5.0)]).started()
    speed = bench.goto(T0_US, at((0.0, 0.0, 7.0))).speed_m_s
    assert speed is None or speed > 0.0


def test_camera_and_gimbal_items_are_passed_over() -> None:
    bench = Bench([
        command(0, Command.DO_GIMBAL_MANAGER_CONFIGURE, -2.0, -2.0),
        command(1, Command.DO_GIMBAL_MANAGER_PITCHYAW, -45.0, 0.0),
        command(2, Command.IMAGE_START_CAPTURE, 0.0, 0.0),
        command(3, Command.DO_SET_ROI_NONE),
        waypoint(4, geo(0.0, 10.0), 5.0),
        command(5, Command.VIDEO_STOP_CAPTURE),
    ]).started()  # fmt: skip
    assert bench.goto(T0_US, at((0.0, 0.0, 7.0))).pos_enu_m == pytest.approx((0.0, 10.0, 7.0), abs=DEGE7_M)
    assert bench.executor.pop_reached() == [0, 1, 2, 3]
    assert bench.target(T0_US, at((0.0, 10.0, 7.0))) is None  # the last item passes too: finished
    assert bench.executor.pop_reached() == [4, 5]
    assert bench.executor.current() == (5, 6, MissionState.COMPLETE)


@pytest.mark.parametrize(
    ("cmd", "step_type"), [(Command.NAV_LAND, MissionLand), (Command.NAV_RETURN_TO_LAUNCH, MissionRtl)]
)
def test_land_and_return_items_hand_over_and_complete_the_mission(cmd: int, step_type: type) -> None:
    last = positional(1, cmd, (0, 0), 0.0) if cmd == Command.NAV_LAND else command(1, cmd)
    bench = Bench([waypoint(0, geo(0.0, 5.0), 5.0), last]).started()
    assert isinstance(bench.target(T0_US, at((0.0, 5.0, 7.0))), step_type)
    assert bench.executor.pop_reached() == [0, 1]
    assert bench.executor.current() == (1, 2, MissionState.COMPLETE)
    assert bench.target(T0_US, at((0.0, 5.0, 7.0))) is None


def test_without_an_origin_or_home_altitude_the_item_waits_where_the_vehicle_is() -> None:
    bench = Bench([waypoint(0, geo(0.0, 10.0), 5.0)]).started()
    bench.origin_known = False
    here = (1.0, 1.0, 4.0)
    step = bench.goto(T0_US, at(here, yaw=0.2))
    assert step.pos_enu_m == here
    assert step.yaw_rad == pytest.approx(0.2)
    bench.origin_known = True
    bench.home_known = False
    assert bench.goto(T0_US, at(here)).pos_enu_m == here
    bench.home_known = True
    assert bench.goto(T0_US, at(here)).pos_enu_m == pytest.approx((0.0, 10.0, 7.0), abs=DEGE7_M)
    assert bench.executor.pop_reached() == []


# --- progress, pause, restart -------------------------------------------------------------------------------


def test_current_reports_no_mission_not_started_active_paused_and_complete() -> None:
    bench = Bench([])
    assert bench.executor.current() == (0, 0, MissionState.NO_MISSION)
    assert not bench.executor.has_mission()
    refused = bench.executor.start(T0_US, at((0.0, 0.0, 0.0)))
    assert (refused.result, refused.reason) == (Result.DENIED, "Mission denied: no mission stored")
    bench.store.replace(MissionType.MISSION, [waypoint(0, geo(0, 10), 5.0), waypoint(1, geo(0, 20), 5.0)])
    assert bench.executor.has_mission()
    assert bench.executor.current() == (0, 2, MissionState.NOT_STARTED)
    bench.started()
    assert bench.executor.current() == (0, 2, MissionState.ACTIVE)
    bench.goto(T0_US, at((0.0, 10.0, 7.0)))
    assert bench.executor.current() == (1, 2, MissionState.ACTIVE)
    bench.executor.pause()
    assert bench.executor.current() == (1, 2, MissionState.PAUSED)
    assert bench.executor.start(T0_US, at((0.0, 12.0, 7.0))).ok  # resumes at item 1
    assert bench.goto(T0_US, at((0.0, 12.0, 7.0))).pos_enu_m == pytest.approx((0.0, 20.0, 7.0), abs=DEGE7_M)
    assert bench.target(T0_US, at((0.0, 20.0, 7.0))) is None
    assert bench.executor.current() == (1, 2, MissionState.COMPLETE)
    bench.executor.pause()  # a finished mission stays finished
    assert bench.executor.current()[2] == MissionState.COMPLETE


def test_start_after_completion_restarts_from_the_first_item() -> None:
    bench = Bench([waypoint(0, geo(0, 10), 5.0), waypoint(1, geo(0, 20), 5.0)]).started()
    bench.goto(T0_US, at((0.0, 10.0, 7.0)))
    assert bench.target(T0_US, at((0.0, 20.0, 7.0))) is None
    assert bench.executor.pop_reached() == [0, 1]
    assert bench.executor.start(T0_US, at((0.0, 20.0, 7.0))).ok
    assert bench.executor.current() == (0, 2, MissionState.ACTIVE)
    assert bench.goto(T0_US, at((0.0, 20.0, 7.0))).pos_enu_m == pytest.approx((0.0, 10.0, 7.0), abs=DEGE7_M)


def test_the_item_marked_current_at_upload_is_where_the_mission_starts() -> None:
    items = [waypoint(0, geo(0, 10), 5.0), waypoint(1, geo(0, 20), 5.0), waypoint(2, geo(0, 30), 5.0)]
    items = [replace(i, current=int(i.seq == 2)) for i in items]
    bench = Bench(items).started()
    assert bench.executor.current() == (2, 3, MissionState.ACTIVE)
    assert bench.goto(T0_US, at((0.0, 0.0, 7.0))).pos_enu_m == pytest.approx((0.0, 30.0, 7.0), abs=DEGE7_M)


def test_a_new_upload_resets_the_progress_and_the_speed() -> None:
    bench = Bench([command(0, Command.DO_CHANGE_SPEED, 1.0, 2.0), waypoint(1, geo(0, 10), 5.0)]).started()
    assert bench.goto(T0_US, at((0.0, 0.0, 7.0))).speed_m_s == 2.0
    bench.store.replace(MissionType.MISSION, [waypoint(0, geo(10, 0), 5.0)])
    assert bench.executor.current() == (0, 1, MissionState.NOT_STARTED)
    bench.started()
    step = bench.goto(T0_US, at((0.0, 0.0, 7.0)))
    assert step.speed_m_s is None
    assert step.pos_enu_m == pytest.approx((10.0, 0.0, 7.0), abs=DEGE7_M)
    bench.store.clear(MissionType.MISSION)
    assert bench.executor.current() == (0, 0, MissionState.NO_MISSION)
    assert bench.target(T0_US, at((0.0, 0.0, 7.0))) is None
