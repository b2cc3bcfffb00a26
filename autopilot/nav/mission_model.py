"""The plans' data model — mission, geofence and rally items — as pure data (no MAVLink library here).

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
"""

from __future__ import annotations

import enum
import struct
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
