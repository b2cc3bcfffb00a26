"""The stored plans — mission, geofence and rally points — as pure data (no MAVLink library here).

A :class:`MissionItem` is one ``MISSION_ITEM_INT`` kept **verbatim**: the fields a GCS uploaded are the
fields it downloads again, frame included (MAVSDK 4.1.0 uploads waypoints in ``GLOBAL_RELATIVE_ALT``
(3) and fences in ``GLOBAL`` (0) where older clients use the ``_INT`` frames 6 and 5; both spellings
are stored as sent). :class:`MissionStore` holds the three plans of MAVLink's ``MAV_MISSION_TYPE``
and the current mission item; the mission service (``autopilot.mavlink.mission_service``) fills it,
the mission executor reads it.

Frames (``mavsdk-vehicle-interface.md`` §0.9 and §7): 0 ≡ 5 (altitude above mean sea level) and
3 ≡ 6 (altitude above home) are synonyms, and ``x``/``y`` are **always** degrees × 1e7, whatever the
frame. (The MAVLink guide says a non-INT frame in ``MISSION_ITEM_INT`` should in theory carry unscaled
degrees; every client in practice, MAVSDK 4.1.0 included, scales them, and PX4 reads them scaled.)
Terrain-relative frames 10/11 are refused (this vehicle has no terrain data), local frames too.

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

import enum
import math
import struct
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import NamedTuple

# --- MAVLink enums used here (values of mavlink common.xml; checked against pymavlink in the tests) ---


class MissionType(enum.IntEnum):
    """MAV_MISSION_TYPE: which of the three plans a mission-protocol message is about."""

    MISSION = 0
    FENCE = 1
    RALLY = 2
    ALL = 255  # only for MISSION_CLEAR_ALL


PLAN_TYPES: tuple[MissionType, ...] = (MissionType.MISSION, MissionType.FENCE, MissionType.RALLY)
"""The three stored plans (``ALL`` is not a plan)."""


class MissionResult(enum.IntEnum):
    """MAV_MISSION_RESULT: the ``type`` of a MISSION_ACK."""

    ACCEPTED = 0
    ERROR = 1
    UNSUPPORTED_FRAME = 2
    UNSUPPORTED = 3
    NO_SPACE = 4
    INVALID = 5
    INVALID_PARAM1 = 6
    INVALID_PARAM2 = 7
    INVALID_PARAM3 = 8
    INVALID_PARAM4 = 9
    INVALID_PARAM5_X = 10
    INVALID_PARAM6_Y = 11
    INVALID_PARAM7 = 12
    INVALID_SEQUENCE = 13
    DENIED = 14
    OPERATION_CANCELLED = 15

    @property
    def mavlink_name(self) -> str:
        """The MAVLink enum entry name, e.g. ``MAV_MISSION_INVALID_PARAM5_X``."""
        return f"MAV_MISSION_{self.name}"


class MissionState(enum.IntEnum):
    """MISSION_STATE: ``MISSION_CURRENT.mission_state`` (MAVSDK's "finished" needs COMPLETE)."""

    UNKNOWN = 0
    NO_MISSION = 1
    NOT_STARTED = 2
    ACTIVE = 3
    PAUSED = 4
    COMPLETE = 5


class Frame(enum.IntEnum):
    """The MAV_FRAME values that matter to mission items."""

    GLOBAL = 0  # altitude AMSL; ≡ GLOBAL_INT
    MISSION = 2  # no position: x, y, z are free command parameters
    GLOBAL_RELATIVE_ALT = 3  # altitude above home; ≡ GLOBAL_RELATIVE_ALT_INT
    GLOBAL_INT = 5
    GLOBAL_RELATIVE_ALT_INT = 6
    GLOBAL_TERRAIN_ALT = 10  # refused: no terrain data
    GLOBAL_TERRAIN_ALT_INT = 11  # refused: no terrain data


GLOBAL_FRAMES: frozenset[int] = frozenset(
    {Frame.GLOBAL, Frame.GLOBAL_RELATIVE_ALT, Frame.GLOBAL_INT, Frame.GLOBAL_RELATIVE_ALT_INT}
)
"""Frames whose x, y, z are latitude·1e7, longitude·1e7 and altitude in metres."""
RELATIVE_ALT_FRAMES: frozenset[int] = frozenset({Frame.GLOBAL_RELATIVE_ALT, Frame.GLOBAL_RELATIVE_ALT_INT})
"""Global frames whose altitude is above home (the others are above mean sea level)."""
TERRAIN_FRAMES: frozenset[int] = frozenset({Frame.GLOBAL_TERRAIN_ALT, Frame.GLOBAL_TERRAIN_ALT_INT})


class Command(enum.IntEnum):
    """The MAV_CMD values accepted in a plan (everything else is ``MAV_MISSION_UNSUPPORTED``)."""

    NAV_WAYPOINT = 16
    NAV_LOITER_TIME = 19
    NAV_RETURN_TO_LAUNCH = 20
    NAV_LAND = 21
    NAV_TAKEOFF = 22
    NAV_DELAY = 93
    DO_CHANGE_SPEED = 178
    DO_SET_ROI_LOCATION = 195
    DO_SET_ROI_WPNEXT_OFFSET = 196
    DO_SET_ROI_NONE = 197
    DO_DIGICAM_CONTROL = 203
    DO_MOUNT_CONTROL = 205
    DO_SET_CAM_TRIGG_DIST = 206
    SET_CAMERA_MODE = 530
    SET_CAMERA_ZOOM = 531
    SET_CAMERA_FOCUS = 532
    DO_GIMBAL_MANAGER_PITCHYAW = 1000
    DO_GIMBAL_MANAGER_CONFIGURE = 1001
    IMAGE_START_CAPTURE = 2000
    IMAGE_STOP_CAPTURE = 2001
    VIDEO_START_CAPTURE = 2500
    VIDEO_STOP_CAPTURE = 2501
    NAV_FENCE_RETURN_POINT = 5000
    NAV_FENCE_POLYGON_VERTEX_INCLUSION = 5001
    NAV_FENCE_POLYGON_VERTEX_EXCLUSION = 5002
    NAV_FENCE_CIRCLE_INCLUSION = 5003
    NAV_FENCE_CIRCLE_EXCLUSION = 5004
    NAV_RALLY_POINT = 5100


EXECUTED_COMMANDS: frozenset[int] = frozenset(
    {
        Command.NAV_WAYPOINT,
        Command.NAV_LOITER_TIME,
        Command.NAV_RETURN_TO_LAUNCH,
        Command.NAV_LAND,
        Command.NAV_TAKEOFF,
        Command.NAV_DELAY,
        Command.DO_CHANGE_SPEED,
    }
)
"""Mission commands the executor flies."""

SKIPPED_COMMANDS: frozenset[int] = frozenset(
    {
        Command.DO_SET_ROI_LOCATION,
        Command.DO_SET_ROI_WPNEXT_OFFSET,
        Command.DO_SET_ROI_NONE,
        Command.DO_DIGICAM_CONTROL,
        Command.DO_MOUNT_CONTROL,
        Command.DO_SET_CAM_TRIGG_DIST,
        Command.SET_CAMERA_MODE,
        Command.SET_CAMERA_ZOOM,
        Command.SET_CAMERA_FOCUS,
        Command.DO_GIMBAL_MANAGER_PITCHYAW,
        Command.DO_GIMBAL_MANAGER_CONFIGURE,
        Command.IMAGE_START_CAPTURE,
        Command.IMAGE_STOP_CAPTURE,
        Command.VIDEO_START_CAPTURE,
        Command.VIDEO_STOP_CAPTURE,
    }
)
"""Camera, gimbal and region-of-interest items: accepted and stored, passed over by the executor."""

FENCE_COMMANDS: frozenset[int] = frozenset(
    {
        Command.NAV_FENCE_RETURN_POINT,
        Command.NAV_FENCE_POLYGON_VERTEX_INCLUSION,
        Command.NAV_FENCE_POLYGON_VERTEX_EXCLUSION,
        Command.NAV_FENCE_CIRCLE_INCLUSION,
        Command.NAV_FENCE_CIRCLE_EXCLUSION,
    }
)
RALLY_COMMANDS: frozenset[int] = frozenset({Command.NAV_RALLY_POINT})

COMMANDS_BY_TYPE: dict[int, frozenset[int]] = {
    MissionType.MISSION: EXECUTED_COMMANDS | SKIPPED_COMMANDS,
    MissionType.FENCE: FENCE_COMMANDS,
    MissionType.RALLY: RALLY_COMMANDS,
}
"""Commands allowed in each plan (a fence vertex in a mission is as wrong as a waypoint in a fence)."""

POSITION_COMMANDS: frozenset[int] = frozenset(
    {
        Command.NAV_WAYPOINT,
        Command.NAV_LOITER_TIME,
        Command.NAV_LAND,
        Command.NAV_TAKEOFF,
        Command.DO_SET_ROI_LOCATION,
        Command.NAV_RALLY_POINT,
    }
    | FENCE_COMMANDS
)
"""Commands whose x, y, z are a position: they need a global frame and an in-range, finite position."""

_POLYGON_COMMANDS = frozenset(
    {Command.NAV_FENCE_POLYGON_VERTEX_INCLUSION, Command.NAV_FENCE_POLYGON_VERTEX_EXCLUSION}
)
_CIRCLE_COMMANDS = frozenset({Command.NAV_FENCE_CIRCLE_INCLUSION, Command.NAV_FENCE_CIRCLE_EXCLUSION})

MAX_LAT_E7 = 900_000_000
MAX_LON_E7 = 1_800_000_000
MAX_ABS_ALTITUDE_M = 10_000.0
"""Largest |z| of a positional item, metres (AMSL or above home). Far above anything a quadcopter flies
(Everest is 8 849 m AMSL), far below the 1e6 m of the malformed-input dictionary."""
DEG_E7 = 1e-7


# --- the item ----------------------------------------------------------------------------------------

_F32 = struct.Struct("<f")


def _f32_bits(value: float) -> bytes:
    """The four bytes ``value`` has in a float32 message field (NaN payload included)."""
    try:
        return _F32.pack(value)
    except OverflowError:  # not representable as float32: cannot have come off the wire
        return struct.pack("<d", value)


@dataclass(frozen=True, slots=True)
class MissionItem:
    """One MISSION_ITEM_INT exactly as received (addressing fields left out).

    Attributes:
        seq: index in its plan, 0 … count−1.
        frame: MAV_FRAME as sent (0/5, 3/6 synonyms kept apart, see the module doc).
        command: MAV_CMD.
        current: 1 on the item the GCS marked current (uploads), else 0.
        autocontinue: 1 to continue to the next item when this one completes.
        param1: command parameter 1 (NaN often means "unset").
        param2: command parameter 2.
        param3: command parameter 3.
        param4: command parameter 4 (yaw in degrees for the NAV commands).
        x: latitude in degrees × 1e7 for global frames, else free integer parameter 5.
        y: longitude in degrees × 1e7 for global frames, else free integer parameter 6.
        z: altitude in metres for global frames (AMSL or above home by frame), else parameter 7.
        mission_type: MAV_MISSION_TYPE of the plan the item belongs to.
    """

    seq: int
    frame: int
    command: int
    current: int
    autocontinue: int
    param1: float
    param2: float
    param3: float
    param4: float
    x: int
    y: int
    z: float
    mission_type: int = MissionType.MISSION

    @property
    def has_position(self) -> bool:
        """True when x, y, z are a position (NAV_WAYPOINT, fence vertices, rally points …)."""
        return self.command in POSITION_COMMANDS

    @property
    def altitude_is_relative(self) -> bool:
        """True for frames 3/6 (altitude above home), False for 0/5 (AMSL) and non-global frames."""
        return self.frame in RELATIVE_ALT_FRAMES

    @property
    def latitude_deg(self) -> float:
        """``x`` as degrees (meaningful for global frames only)."""
        return self.x * DEG_E7

    @property
    def longitude_deg(self) -> float:
        """``y`` as degrees (meaningful for global frames only)."""
        return self.y * DEG_E7

    def wire_equal(self, other: MissionItem) -> bool:
        """True when both would go out as the same bytes (floats compared as float32 bit patterns, so
        NaN equals NaN, unlike ``==``)."""
        return (
            self.seq == other.seq
            and self.frame == other.frame
            and self.command == other.command
            and self.current == other.current
            and self.autocontinue == other.autocontinue
            and self.x == other.x
            and self.y == other.y
            and self.mission_type == other.mission_type
            and all(
                _f32_bits(a) == _f32_bits(b)
                for a, b in (
                    (self.param1, other.param1),
                    (self.param2, other.param2),
                    (self.param3, other.param3),
                    (self.param4, other.param4),
                    (self.z, other.z),
                )
            )
        )


# --- validation ----------------------------------------------------------------------------------------


class Rejection(NamedTuple):
    """Why an item or plan is refused: the MISSION_ACK code and a short human-readable reason.

    Attributes:
        result: the MAV_MISSION_RESULT to answer with (never ACCEPTED).
        detail: one line for a STATUSTEXT or a log (no item number: the caller adds it).
    """

    result: MissionResult
    detail: str

    def __str__(self) -> str:
        return f"{self.result.mavlink_name}: {self.detail}"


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


class PlanRejectedError(ValueError):
    """Raised by :meth:`MissionStore.replace` for a plan :func:`validate_plan` refuses."""

    def __init__(self, rejection: Rejection) -> None:
        super().__init__(str(rejection))
        self.rejection = rejection
        """The MISSION_ACK result and the reason."""


# --- the store -----------------------------------------------------------------------------------------


class MissionStore:
    """The three plans (mission, fence, rally) and the current mission item.

    Plans are replaced whole (an upload that fails halfway never shows), only ever hold items that
    pass :func:`validate_plan`, and are handed out as immutable tuples, so a reader (a download in
    progress, the executor) keeps a consistent snapshot even while a new plan is stored.
    """

    __slots__ = ("_current_seq", "_generations", "_plans")

    def __init__(self) -> None:
        self._plans: dict[int, tuple[MissionItem, ...]] = dict.fromkeys(PLAN_TYPES, ())
        self._generations: dict[int, int] = dict.fromkeys(PLAN_TYPES, 0)
        self._current_seq = 0

    @staticmethod
    def _plan_type(mission_type: int) -> int:
        if mission_type not in COMMANDS_BY_TYPE:
            raise ValueError(f"mission type {mission_type} is not MISSION, FENCE or RALLY")
        return mission_type

    def items(self, mission_type: int) -> tuple[MissionItem, ...]:
        """The stored plan of ``mission_type`` (empty when none). ValueError for ALL or unknown types."""
        return self._plans[self._plan_type(mission_type)]

    def count(self, mission_type: int) -> int:
        """Number of items in the ``mission_type`` plan."""
        return len(self.items(mission_type))

    def generation(self, mission_type: int) -> int:
        """Counter bumped by every replace or clear of the ``mission_type`` plan (change detection)."""
        return self._generations[self._plan_type(mission_type)]

    def replace(self, mission_type: int, items: Iterable[MissionItem]) -> None:
        """Store ``items`` as the whole ``mission_type`` plan, atomically.

        For the mission, the current item becomes the first one uploaded with ``current == 1``
        (item 0 when none is). Raises :class:`PlanRejectedError` (a ValueError; the old plan is kept) when
        :func:`validate_plan` refuses the items.
        """
        plan_type = self._plan_type(mission_type)
        plan = tuple(items)
        rejection = validate_plan(plan_type, plan)
        if rejection is not None:
            raise PlanRejectedError(rejection)
        self._plans[plan_type] = plan
        self._generations[plan_type] += 1
        if plan_type == MissionType.MISSION:
            self._current_seq = next((item.seq for item in plan if item.current == 1), 0)

    def clear(self, mission_type: int) -> None:
        """Empty the ``mission_type`` plan (``MissionType.ALL``: all three)."""
        types = PLAN_TYPES if mission_type == MissionType.ALL else (self._plan_type(mission_type),)
        for plan_type in types:
            self._plans[plan_type] = ()
            self._generations[plan_type] += 1
            if plan_type == MissionType.MISSION:
                self._current_seq = 0

    @property
    def current_seq(self) -> int:
        """Index of the current mission item (0 when there is no mission)."""
        return self._current_seq

    def set_current(self, seq: int) -> bool:
        """Make mission item ``seq`` current; False (and no change) unless 0 ≤ seq < mission count."""
        if not 0 <= seq < len(self._plans[MissionType.MISSION]):
            return False
        self._current_seq = seq
        return True
