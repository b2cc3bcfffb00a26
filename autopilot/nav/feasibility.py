"""Is an uploaded mission flyable inside the geofence? (PX4's ``MissionFeasibilityChecker``, pure.)

PX4 checks every positional item of a new mission against the geofence and refuses a mission that
would leave it, so the operator learns it on the ground rather than from a breach failsafe in the
air (``src/modules/navigator/MissionFeasibility/FeasibilityChecker.cpp``, ``checkGeofence``). We do
the same at upload, before the store swaps the plan in: the upload ends with a MISSION_ACK and a
STATUSTEXT naming the item, and the old mission stays (``safety-and-security.md`` A6):

* horizontally outside the fence zones or farther than ``GF_MAX_HOR_DIST`` from home →
  ``MAV_MISSION_INVALID_PARAM5_X`` (x/y is the field at fault);
* higher than ``GF_MAX_VER_DIST`` above home → ``MAV_MISSION_INVALID_PARAM7``.

Not checked: ``GF_ACTION`` 0 (the fence does nothing, so it restricts nothing, as in PX4); items
without a position, and items at lat/lon 0/0 ("here"); before the local origin is known (no GNSS fix
yet) the zones cannot be placed, and before home is known the distance limits have no centre: the
mission is then accepted and the in-flight fence failsafe still guards it. Fence and mission are
uploaded separately; a fence uploaded after the mission is enforced in flight only.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

from autopilot.nav.commander import Commander
from autopilot.nav.geofence import Geofence, ToLocal
from autopilot.nav.mission_model import MissionItem, MissionResult, MissionType, Rejection
from autopilot.nav.types import Home
from autopilot.params import ParamStore


def mission_fence_problem(
    items: Sequence[MissionItem],
    fence: Geofence,
    home: Home | None,
    to_local: ToLocal,
    home_amsl_m: float | None,
    params: ParamStore,
) -> Rejection | None:
    """The first item of a mission plan the geofence forbids, as a rejection (None: all inside).

    Args:
        items: the mission plan being uploaded.
        fence: the stored fence zones, already loaded in the local frame.
        home: home in the local frame (None: the distance limits are not checked).
        to_local: geodetic (deg, deg, m AMSL) → local ENU [m], None before the origin is known.
        home_amsl_m: home altitude [m AMSL] (None: AMSL items are not checked vertically).
        params: ``GF_ACTION``, ``GF_MAX_HOR_DIST`` [m], ``GF_MAX_VER_DIST`` [m].
    """
    if params.get_int("GF_ACTION") == 0:
        return None
    max_hor_m, max_ver_m = params.get("GF_MAX_HOR_DIST"), params.get("GF_MAX_VER_DIST")
    home_enu_m = home.pos_enu_m if home is not None else None
    for item in items:
        if not item.has_position or (item.x == 0 and item.y == 0):
            continue
        point = to_local(item.latitude_deg, item.longitude_deg, 0.0)
        if point is None:
            return None  # no origin yet: nothing can be placed
        # the horizontal checks first, at home height so the vertical limit cannot trigger here
        level = (point[0], point[1], home_enu_m[2] if home_enu_m is not None else 0.0)
        why = fence.breach(level, home_enu_m, max_hor_m, 0.0)
        if why is not None:
            return Rejection(MissionResult.INVALID_PARAM5_X, f"item {item.seq} {why}")
        if home_enu_m is None or max_ver_m <= 0.0:
            continue
        above_home_m = item.z if item.altitude_is_relative else None
        if above_home_m is None and home_amsl_m is not None:
            above_home_m = item.z - home_amsl_m
        if above_home_m is not None and above_home_m > max_ver_m:
            why = f"item {item.seq} more than {max_ver_m:g} m above home"
            return Rejection(MissionResult.INVALID_PARAM7, why)
    return None


PlanCheck = Callable[[int, Sequence[MissionItem]], Rejection | None]
"""(plan type, items) → why the plan may not be stored, or None (:attr:`MissionStore.feasible`)."""


def fence_check(commander: Commander, to_local: ToLocal, home_amsl_m: Callable[[], float | None],
                params: ParamStore) -> PlanCheck:  # fmt: skip
    """A plan check for :class:`~autopilot.nav.mission.MissionStore` that runs
    :func:`mission_fence_problem` on mission uploads against ``commander``'s fence and home (fence and
    rally plans pass)."""

    def check(mission_type: int, items: Sequence[MissionItem]) -> Rejection | None:
        if mission_type != MissionType.MISSION:
            return None
        commander.load_fence(commander.geofence)  # a fence uploaded a moment ago counts
        return mission_fence_problem(
            items, commander.geofence, commander.home, to_local, home_amsl_m(), params
        )

    return check
