"""The mission's geofence feasibility check at upload (autopilot.nav.feasibility), on the nav bench."""

from __future__ import annotations

import pytest

from autopilot.nav.feasibility import fence_check, mission_fence_problem
from autopilot.nav.geofence import Geofence, Zone
from autopilot.nav.mission import MissionItem, MissionType, PlanRejectedError
from autopilot.nav.mission_model import Command, Frame, MissionResult
from autopilot.nav.types import Home
from autopilot.params import ParamStore
from tests.unit.nav_bench import ORIGIN_LLA, Flight, waypoint

HOME = Home((0.0, 0.0, 0.0), 0.0)
HOME_AMSL_M = ORIGIN_LLA[2]
FLIGHT = Flight()  # its local frame places the test points


def _fence(*zones: Zone) -> Geofence:
    fence = Geofence()
    fence.zones = zones
    return fence


def _problem(
    items: list[MissionItem], fence: Geofence, home: Home | None = HOME, **params: float
) -> tuple[MissionResult, str] | None:
    to_local = FLIGHT.frame.geodetic_to_enu
    got = mission_fence_problem(items, fence, home, to_local, HOME_AMSL_M, ParamStore(params))
    return None if got is None else (got.result, got.detail)


SQUARE = Zone(True, ((-50.0, -50.0), (50.0, -50.0), (50.0, 50.0), (-50.0, 50.0)))
HOLE = Zone(False, center_en_m=(20.0, 0.0), radius_m=5.0)


def test_a_mission_inside_the_fence_passes() -> None:
    items = [waypoint(0, FLIGHT.geo(10.0, 10.0), 10.0), waypoint(1, FLIGHT.geo(-40.0, 40.0), 10.0)]
    assert _problem(items, _fence(SQUARE, HOLE)) is None


@pytest.mark.parametrize(
    ("east_m", "north_m", "why"),
    [(60.0, 0.0, "item 1 outside the fence"), (20.0, 2.0, "item 1 inside an exclusion zone")],
)
def test_the_first_item_outside_is_named(east_m: float, north_m: float, why: str) -> None:
    items = [
        waypoint(0, FLIGHT.geo(10.0, 10.0), 10.0),
        waypoint(1, FLIGHT.geo(east_m, north_m), 10.0),
        waypoint(2, FLIGHT.geo(90.0, 0.0), 10.0),
    ]
    assert _problem(items, _fence(SQUARE, HOLE)) == (MissionResult.INVALID_PARAM5_X, why)


def test_distance_and_height_limits_from_home() -> None:
    far = [waypoint(0, FLIGHT.geo(0.0, 120.0), 10.0)]
    assert _problem(far, _fence(), GF_MAX_HOR_DIST=100.0) == (
        MissionResult.INVALID_PARAM5_X,
        "item 0 more than 100 m from home",
    )
    high = [waypoint(0, FLIGHT.geo(0.0, 20.0), 60.0)]
    assert _problem(high, _fence(), GF_MAX_VER_DIST=50.0) == (
        MissionResult.INVALID_PARAM7,
        "item 0 more than 50 m above home",
    )
    # the same height given AMSL (frame 0): 60 m above home's altitude
    lat, lon = FLIGHT.geo(0.0, 20.0)
    amsl = MissionItem(0, Frame.GLOBAL, Command.NAV_WAYPOINT, 1, 1, 0, 0, 0, 0, lat, lon, HOME_AMSL_M + 60.0)
    assert _problem([amsl], _fence(), GF_MAX_VER_DIST=50.0) is not None
    assert _problem([amsl], _fence(), GF_MAX_VER_DIST=70.0) is None


def test_nothing_is_checked_when_it_cannot_or_should_not_be() -> None:
    outside = [waypoint(0, FLIGHT.geo(200.0, 0.0), 10.0)]
    # GF_ACTION 0: the fence does nothing, so it restricts nothing
    assert _problem(outside, _fence(SQUARE), GF_ACTION=0) is None
    # "here" (lat/lon 0/0) and items without a position
    assert _problem([waypoint(0, (0, 0), 10.0)], _fence(SQUARE)) is None
    # no home: the distance limit has no centre (the zones still apply)
    assert _problem(outside, _fence(), home=None, GF_MAX_HOR_DIST=50.0) is None
    assert _problem(outside, _fence(SQUARE), home=None) is not None
    # no local origin: nothing can be placed
    no_origin = mission_fence_problem(outside, _fence(SQUARE), HOME, lambda *_: None, None, ParamStore({}))
    assert no_origin is None


def test_the_store_refuses_a_mission_leaving_the_stored_fence_and_keeps_the_old_one() -> None:
    flight = Flight()
    c = flight.nav.commander
    c.home = HOME
    c.load_fence = lambda fence: fence.load(flight.store, flight.frame.geodetic_to_enu)
    flight.store.feasible = fence_check(c, flight.frame.geodetic_to_enu, flight.home_amsl, flight.params)
    lat, lon = flight.geo(0.0, 0.0)
    circle = MissionItem(
        0, Frame.GLOBAL, Command.NAV_FENCE_CIRCLE_INCLUSION, 0, 1, 30.0, 0, 0, 0, lat, lon, 0.0,
        MissionType.FENCE,
    )  # fmt: skip
    good = [waypoint(0, flight.geo(10.0, 0.0), 10.0)]
    flight.store.replace(MissionType.MISSION, good)  # no fence yet
    flight.store.replace(MissionType.FENCE, [circle])  # fence and rally plans are not checked
    with pytest.raises(PlanRejectedError) as refused:
        flight.store.replace(MissionType.MISSION, [waypoint(0, flight.geo(40.0, 0.0), 10.0)])
    assert refused.value.rejection.result is MissionResult.INVALID_PARAM5_X
    assert flight.store.items(MissionType.MISSION) == tuple(good)
