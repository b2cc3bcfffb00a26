"""What a plan may hold: the checks of an uploaded item and of a whole plan (pure).

What is accepted (:func:`validate_item`) is what the executor can fly, plus camera/gimbal/ROI items a
quadcopter without payload can safely acknowledge and skip (§7: "ack and skip
1000/1001/2000/2001/2500/2501/206"). Items that would change the flight path if skipped
(``DO_JUMP``, ``CONDITION_*``, ``LOITER_UNLIM``, ``DO_VTOL_TRANSITION`` …) are refused with
``MAV_MISSION_UNSUPPORTED`` at upload, so the operator learns it on the ground instead of in the air.
NaN in param1..4 means "unset / use default" for many commands and is accepted
(``safety-and-security.md`` §1.3: "Do not reject NaN blindly"); ±Inf never is.

A fence circle of radius 0 is accepted: MAVSDK's ``GeofenceData`` carries polygons *and* circles, and
its official ``examples/geofence.py`` uploads ``Circle(Point(0, 0), 0, INCLUSION)`` as the placeholder
"if you don't want to set the circular geofence". PX4 stores a circle's radius as sent
(``src/modules/mavlink/mavlink_mission.cpp``, ``parse_mavlink_mission_item``: ``circle_radius =
param1``, no check) and, when it builds its fence, drops every area that does not contain home
(``src/modules/navigator/geofence.cpp``, ``_updateFence`` → ``checkHomeRequirementsForGeofence``;
``insideCircle`` is ``d² < r²``, false for every point when r = 0): the placeholder is stored and
returned, never an area. This vehicle keeps fences verbatim and enforces none, so neither can it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from autopilot.nav.mission_model import (
    COMMANDS_BY_TYPE,
    DEG_E7,
    GLOBAL_FRAMES,
    MAX_ABS_ALTITUDE_M,
    MAX_LAT_E7,
    MAX_LON_E7,
    POSITION_COMMANDS,
    TERRAIN_FRAMES,
    Command,
    Frame,
    MissionItem,
    MissionResult,
    MissionType,
    Rejection,
)

_POLYGON_COMMANDS = frozenset(
    {Command.NAV_FENCE_POLYGON_VERTEX_INCLUSION, Command.NAV_FENCE_POLYGON_VERTEX_EXCLUSION}
)
_CIRCLE_COMMANDS = frozenset({Command.NAV_FENCE_CIRCLE_INCLUSION, Command.NAV_FENCE_CIRCLE_EXCLUSION})

_PARAM_RESULTS = (
    MissionResult.INVALID_PARAM1,
    MissionResult.INVALID_PARAM2,
    MissionResult.INVALID_PARAM3,
    MissionResult.INVALID_PARAM4,
)


def validate_item(item: MissionItem) -> Rejection | None:
    """None when ``item`` can be stored, else the MISSION_ACK result and reason, checked in this order:

    1. mission_type is MISSION, FENCE or RALLY (``INVALID`` otherwise);
    2. ``current`` and ``autocontinue`` are 0 or 1 (``INVALID``);
    3. the command is allowed in that plan (``UNSUPPORTED``, see :data:`COMMANDS_BY_TYPE`);
    4. the frame: positional commands need a global frame 0/3/5/6, the others 2 (MISSION) or a global
       frame; terrain frames 10/11 and local frames are refused (``UNSUPPORTED_FRAME``);
    5. param1..4: NaN accepted (unset), ±Inf refused (``INVALID_PARAMn``), plus a few command rules
       (loiter time ≥ 0, polygon vertex count an integer ≥ 3, circle radius ≥ 0 …; radius 0 is
       MAVSDK's placeholder circle, see the module docstring);
    6. positional commands: |lat| ≤ 90°, |lon| ≤ 180° (``INVALID_PARAM5_X``/``PARAM6_Y``) and a finite
       altitude |z| ≤ :data:`MAX_ABS_ALTITUDE_M` (``INVALID_PARAM7``); other commands: z may be NaN
       (MAVSDK sends it for DO_CHANGE_SPEED and IMAGE_START_CAPTURE), not ±Inf.
    """
    if item.mission_type not in COMMANDS_BY_TYPE:
        return Rejection(MissionResult.INVALID, f"mission type {item.mission_type} unknown")
    if item.current not in (0, 1):
        return Rejection(MissionResult.INVALID, f"current must be 0 or 1, not {item.current}")
    if item.autocontinue not in (0, 1):
        return Rejection(MissionResult.INVALID, f"autocontinue must be 0 or 1, not {item.autocontinue}")
    if item.command not in COMMANDS_BY_TYPE[item.mission_type]:
        plan = MissionType(item.mission_type).name.lower()
        return Rejection(MissionResult.UNSUPPORTED, f"command {item.command} not supported in {plan}")
    positional = item.command in POSITION_COMMANDS
    if item.frame not in GLOBAL_FRAMES and (positional or item.frame != Frame.MISSION):
        if item.frame in TERRAIN_FRAMES:
            return Rejection(MissionResult.UNSUPPORTED_FRAME, "terrain altitude frame not supported")
        return Rejection(MissionResult.UNSUPPORTED_FRAME, f"frame {item.frame} not supported")
    params = (item.param1, item.param2, item.param3, item.param4)
    for index, value in enumerate(params):
        if math.isinf(value):
            return Rejection(_PARAM_RESULTS[index], f"param{index + 1} infinite")
    problem = _command_param_problem(item)
    if problem is not None:
        return problem
    if not positional:
        if math.isinf(item.z):
            return Rejection(MissionResult.INVALID_PARAM7, "param7 infinite")
        return None
    if not -MAX_LAT_E7 <= item.x <= MAX_LAT_E7:
        return Rejection(MissionResult.INVALID_PARAM5_X, f"latitude {item.x * DEG_E7:.7f} out of range")
    if not -MAX_LON_E7 <= item.y <= MAX_LON_E7:
        return Rejection(MissionResult.INVALID_PARAM6_Y, f"longitude {item.y * DEG_E7:.7f} out of range")
    if not math.isfinite(item.z) or abs(item.z) > MAX_ABS_ALTITUDE_M:
        return Rejection(MissionResult.INVALID_PARAM7, f"altitude {item.z} m invalid")
    return None


def _command_param_problem(item: MissionItem) -> Rejection | None:
    """Command-specific parameter rules (the executor relies on them)."""
    command, p1, p2 = item.command, item.param1, item.param2
    if command == Command.NAV_WAYPOINT:
        if p1 < 0:  # hold time; NaN compares False and is accepted (no hold)
            return Rejection(MissionResult.INVALID_PARAM1, f"hold time {p1} s negative")
        if p2 < 0:  # acceptance radius
            return Rejection(MissionResult.INVALID_PARAM2, f"acceptance radius {p2} m negative")
    elif command == Command.NAV_LOITER_TIME:
        if not (math.isfinite(p1) and p1 >= 0):
            return Rejection(MissionResult.INVALID_PARAM1, f"loiter time {p1} s invalid")
    elif command == Command.NAV_DELAY:
        if not (math.isfinite(p1) and (p1 >= 0 or p1 == -1)):  # −1: wait until the time of day in p2..p4
            return Rejection(MissionResult.INVALID_PARAM1, f"delay {p1} s invalid")
    elif command == Command.DO_CHANGE_SPEED:
        if not (math.isfinite(p2) and (p2 >= 0 or p2 in (-1, -2))):  # −1 no change, −2 default speed
            return Rejection(MissionResult.INVALID_PARAM2, f"speed {p2} m/s invalid")
    elif command in _POLYGON_COMMANDS:
        if not (math.isfinite(p1) and p1 >= 3 and p1 == int(p1)):
            return Rejection(MissionResult.INVALID_PARAM1, f"polygon vertex count {p1} invalid")
    elif command in _CIRCLE_COMMANDS and not (math.isfinite(p1) and p1 >= 0):  # 0: a placeholder
        return Rejection(MissionResult.INVALID_PARAM1, f"circle radius {p1} m invalid")
    return None


def validate_plan(mission_type: int, items: Sequence[MissionItem]) -> Rejection | None:
    """None when ``items`` can replace the ``mission_type`` plan, else why not.

    Checks every item (:func:`validate_item`), ``seq`` = 0 … n−1 (``INVALID_SEQUENCE``), that every
    item belongs to ``mission_type`` (``INVALID``) and, for a fence, the structure: each polygon is a
    run of exactly ``param1`` consecutive vertices of one command with the same ``param1``
    (``INVALID_PARAM1``), and there is at most one return point (``INVALID``).
    """
    if mission_type not in COMMANDS_BY_TYPE:
        return Rejection(MissionResult.INVALID, f"mission type {mission_type} unknown")
    for index, item in enumerate(items):
        if item.seq != index:
            return Rejection(MissionResult.INVALID_SEQUENCE, f"item {index} has seq {item.seq}")
        if item.mission_type != mission_type:
            return Rejection(MissionResult.INVALID, f"item {index} has mission type {item.mission_type}")
        rejection = validate_item(item)
        if rejection is not None:
            return Rejection(rejection.result, f"item {index}: {rejection.detail}")
    if mission_type == MissionType.FENCE:
        return _fence_structure_problem(items)
    return None


def _fence_structure_problem(items: Sequence[MissionItem]) -> Rejection | None:
    index = 0
    return_points = 0
    while index < len(items):
        item = items[index]
        if item.command == Command.NAV_FENCE_RETURN_POINT:
            return_points += 1
            if return_points > 1:
                return Rejection(MissionResult.INVALID, f"item {index}: second fence return point")
        if item.command in _POLYGON_COMMANDS:
            vertices = int(item.param1)
            polygon = items[index : index + vertices]
            if len(polygon) < vertices or any(
                v.command != item.command or v.param1 != item.param1 for v in polygon
            ):
                return Rejection(
                    MissionResult.INVALID_PARAM1,
                    f"item {index}: polygon of {vertices} vertices is not {vertices} consecutive items",
                )
            index += vertices
        else:
            index += 1
    return None
