"""Commands from MQTT: JSON in, COMMAND_LONG/COMMAND_INT out, COMMAND_ACK back, with retries.

``P/<sysid>/command/<name>`` carries ``{"id": "...", "ts_ms": <Unix ms, optional>, ...arguments}``.
:func:`parse_command` checks it and says why when it cannot be sent; :class:`CommandTracker` sends it,
retransmits it as MAVSDK does (0.5 s timeout, 3 retries, confirmation counting up; IN_PROGRESS answers
keep it alive for 3 s each) and gives the outcome: MAVLink's result name, or ``TIMEOUT``.

A command is refused without being sent when it cannot be a fresh operator request: an MQTT retained
message, an ``id`` already seen (a QoS 1 redelivery), or a ``ts_ms`` more than ``max_age_s`` away from
the bridge's wall clock (a redelivery from a queue that waited out an outage). Pure: times are arguments.
"""

from __future__ import annotations

import json
import math
from collections import OrderedDict
from dataclasses import dataclass
from typing import Any

from pymavlink.dialects.v20 import common as m2

from autopilot.mqtt.schema import PX4_MODE_NUMBERS

COMMANDS = ("arm", "disarm", "takeoff", "land", "rtl", "hold", "goto", "mission_start", "set_mode")
"""Names accepted on ``P/<sysid>/command/<name>``."""

MAV_RESULT_NAMES: dict[int, str] = {
    value: entry.name.removeprefix("MAV_RESULT_")
    for value, entry in m2.enums["MAV_RESULT"].items()
    if entry.name != "MAV_RESULT_ENUM_END"
}
"""MAVLink's MAV_RESULT value → name without the prefix (``ACCEPTED``, ``DENIED`` …)."""

# Outcomes decided by the bridge itself (never sent to the vehicle, or never answered by it).
PARSE_ERROR = "PARSE_ERROR"
STALE = "STALE"
DUPLICATE = "DUPLICATE"
BUSY = "BUSY"  # the same MAVLink command to the same vehicle is still waiting for its answer
NO_VEHICLE = "NO_VEHICLE"
TIMEOUT = "TIMEOUT"

ACK_TIMEOUT_S = 0.5
RETRIES = 3
IN_PROGRESS_TIMEOUT_S = 3.0
_MAX_ID_LEN = 128
_IDS_REMEMBERED = 4096
_HOLD = PX4_MODE_NUMBERS["AUTO.LOITER"]


class CommandError(ValueError):
    """A command payload that cannot be sent; the text is the ``error`` of its ack."""


@dataclass(frozen=True, slots=True)
class MavCommand:
    """One MAVLink command to send.

    Attributes:
        command: MAV_CMD value.
        params: param1..param7 (for COMMAND_INT, params 5 and 6 are lat/lon in degrees·1e7 as ints).
        as_int: send COMMAND_INT (global position in ``frame``) instead of COMMAND_LONG.
        frame: MAV_FRAME of a COMMAND_INT.
    """

    command: int
    params: tuple[float, float, float, float, float, float, float]
    as_int: bool = False
    frame: int = m2.MAV_FRAME_GLOBAL


@dataclass(frozen=True, slots=True)
class ParsedCommand:
    """A checked command: its request id, name and the MAVLink command."""

    request_id: str
    name: str
    mav: MavCommand


def request_id_of(payload: bytes) -> str | None:
    """The ``id`` of a payload, if one can be read, so even a refusal names its request."""
    try:
        obj = json.loads(payload)
    except (ValueError, UnicodeDecodeError):
        return None
    rid = obj.get("id") if isinstance(obj, dict) else None
    return rid if isinstance(rid, str) and 0 < len(rid) <= _MAX_ID_LEN else None


def _number(obj: dict[str, Any], key: str, lo: float, hi: float, default: float | None = None) -> float:
    value = obj.get(key, default)
    if value is None:
        raise CommandError(f"{key!r} is required")
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise CommandError(f"{key!r} must be a finite number, got {value!r}")
    if not lo <= value <= hi:
        raise CommandError(f"{key!r} = {value} is outside {lo}..{hi}")
    return float(value)


def parse_command(name: str, payload: bytes, ground_amsl_m: float | None) -> ParsedCommand:
    """Check one command and build its MAVLink form.

    Args:
        name: the last topic level (one of :data:`COMMANDS`).
        payload: the MQTT payload (UTF-8 JSON object).
        ground_amsl_m: the vehicle's home altitude AMSL [m] (for ``takeoff``), None if not known yet.

    Raises:
        CommandError: with the reason, for the ack's ``error``.
    """
    try:
        obj = json.loads(payload)
    except (ValueError, UnicodeDecodeError) as e:
        raise CommandError(f"payload is not UTF-8 JSON: {e}") from None
    if not isinstance(obj, dict):
        raise CommandError("payload must be a JSON object")
    rid = obj.get("id")
    if not isinstance(rid, str) or not 0 < len(rid) <= _MAX_ID_LEN:
        raise CommandError(f"'id' must be a string of 1..{_MAX_ID_LEN} characters")
    nan = math.nan
    if name == "arm":
        mav = MavCommand(m2.MAV_CMD_COMPONENT_ARM_DISARM, (1.0, 0, 0, 0, 0, 0, 0))
    elif name == "disarm":
        mav = MavCommand(m2.MAV_CMD_COMPONENT_ARM_DISARM, (0.0, 0, 0, 0, 0, 0, 0))
    elif name == "takeoff":
        alt_m = _number(obj, "alt_m", 0.5, 1000.0)
        if ground_amsl_m is None:
            raise CommandError("takeoff: the vehicle's home altitude is not known yet (no position received)")
        mav = MavCommand(m2.MAV_CMD_NAV_TAKEOFF, (-1.0, 0, 0, nan, nan, nan, ground_amsl_m + alt_m))
    elif name == "land":
        mav = MavCommand(m2.MAV_CMD_NAV_LAND, (0, 0, 0, nan, nan, nan, nan))
    elif name == "rtl":
        mav = MavCommand(m2.MAV_CMD_NAV_RETURN_TO_LAUNCH, (0, 0, 0, 0, 0, 0, 0))
    elif name == "hold":
        mav = MavCommand(
            m2.MAV_CMD_DO_SET_MODE, (float(m2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), *_HOLD, 0, 0, 0, 0)
        )
    elif name == "goto":
        lat = _number(obj, "lat_deg", -90.0, 90.0)
        lon = _number(obj, "lon_deg", -180.0, 180.0)
        alt = _number(obj, "alt_amsl_m", -500.0, 10000.0)
        yaw = _number(obj, "yaw_deg", -360.0, 360.0, nan) if obj.get("yaw_deg") is not None else nan
        # DO_REPOSITION as COMMAND_INT (MAVSDK's goto_location): param4 yaw [rad, NED], x/y degE7, z AMSL
        mav = MavCommand(
            m2.MAV_CMD_DO_REPOSITION,
            (
                -1.0,
                float(m2.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE),
                0.0,
                math.radians(yaw),
                round(lat * 1e7),
                round(lon * 1e7),
                alt,
            ),
            as_int=True,
        )
    elif name == "mission_start":
        mav = MavCommand(m2.MAV_CMD_MISSION_START, (0, 0, 0, 0, 0, 0, 0))
    elif name == "set_mode":
        mode = obj.get("mode")
        if mode not in PX4_MODE_NUMBERS:
            raise CommandError(f"'mode' must be one of {sorted(PX4_MODE_NUMBERS)}, got {mode!r}")
        main, sub = PX4_MODE_NUMBERS[mode]
        mav = MavCommand(
            m2.MAV_CMD_DO_SET_MODE, (float(m2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), main, sub, 0, 0, 0, 0)
        )
    else:
        raise CommandError(f"unknown command {name!r}; one of {', '.join(COMMANDS)}")
    return ParsedCommand(rid, name, mav)


def staleness(payload: bytes, retained: bool, wall_ms: int, max_age_s: float) -> str | None:
    """Why a command must not be run although it parsed (retained, or ``ts_ms`` too old), else None."""
    if retained:
        return "retained message: a command must be sent live, not left on the broker"
    obj = json.loads(payload)
    ts = obj.get("ts_ms") if isinstance(obj, dict) else None
    if ts is None:
        return None
    if isinstance(ts, bool) or not isinstance(ts, int | float) or not math.isfinite(ts):
        return f"'ts_ms' must be a number of milliseconds since the Unix epoch, got {ts!r}"
    age_s = (wall_ms - ts) / 1000.0
    if abs(age_s) > max_age_s:
        return f"sent {age_s:.1f} s ago (limit {max_age_s:g} s): a stale redelivery is not run"
    return None


@dataclass(slots=True)
class Pending:
    """A command waiting for its COMMAND_ACK."""

    sysid: int
    parsed: ParsedCommand
    received_s: float
    deadline_s: float
    confirmation: int = 0


@dataclass(frozen=True, slots=True)
class Outcome:
    """A finished command, for ``P/<sysid>/command_ack``."""

    sysid: int
    request_id: str | None
    name: str
    result: str
    latency_ms: float
    error: str | None = None

    def payload(self) -> dict[str, Any]:
        """The ack's JSON object."""
        out: dict[str, Any] = {
            "id": self.request_id,
            "command": self.name,
            "result": self.result,
            "latency_ms": round(self.latency_ms, 2),
        }
        if self.error is not None:
            out["error"] = self.error
        return out


class CommandTracker:
    """Commands in flight, keyed by (system id, MAV_CMD) as COMMAND_ACK is; remembers request ids."""

    def __init__(self) -> None:
        self._pending: dict[tuple[int, int], Pending] = {}
        self._seen_ids: OrderedDict[tuple[int, str], None] = OrderedDict()

    @property
    def in_flight(self) -> int:
        """Commands sent and not yet answered."""
        return len(self._pending)

    def submit(self, sysid: int, parsed: ParsedCommand, now_s: float) -> Outcome | Pending:
        """Start a command: a :class:`Pending` to send now, or an :class:`Outcome` refusing it."""
        key = (sysid, parsed.request_id)
        if key in self._seen_ids:
            return Outcome(
                sysid,
                parsed.request_id,
                parsed.name,
                DUPLICATE,
                0.0,
                "this id was already received: a redelivery is not run twice",
            )
        self._seen_ids[key] = None
        while len(self._seen_ids) > _IDS_REMEMBERED:
            self._seen_ids.popitem(last=False)
        if (sysid, parsed.mav.command) in self._pending:
            return Outcome(
                sysid,
                parsed.request_id,
                parsed.name,
                BUSY,
                0.0,
                "the vehicle has not answered the previous command of this kind yet",
            )
        pending = Pending(sysid, parsed, now_s, now_s + ACK_TIMEOUT_S)
        self._pending[(sysid, parsed.mav.command)] = pending
        return pending

    def on_ack(self, sysid: int, command: int, result: int, now_s: float) -> Outcome | None:
        """A COMMAND_ACK arrived: the outcome if it is final, None if in progress or not ours."""
        pending = self._pending.get((sysid, command))
        if pending is None:
            return None
        if result == m2.MAV_RESULT_IN_PROGRESS:
            pending.deadline_s = now_s + IN_PROGRESS_TIMEOUT_S
            pending.confirmation = RETRIES  # a long action is running: never send it again
            return None
        del self._pending[(sysid, command)]
        name = MAV_RESULT_NAMES.get(result, f"RESULT_{result}")
        return Outcome(
            sysid, pending.parsed.request_id, pending.parsed.name, name, (now_s - pending.received_s) * 1000.0
        )

    def poll(self, now_s: float) -> tuple[list[Pending], list[Outcome]]:
        """Retransmissions due now (confirmation already counted up) and commands that timed out."""
        resend: list[Pending] = []
        expired: list[Outcome] = []
        for key, p in list(self._pending.items()):
            if now_s < p.deadline_s:
                continue
            if p.confirmation < RETRIES:
                p.confirmation += 1
                p.deadline_s = now_s + ACK_TIMEOUT_S
                resend.append(p)
                continue
            del self._pending[key]
            expired.append(
                Outcome(
                    p.sysid,
                    p.parsed.request_id,
                    p.parsed.name,
                    TIMEOUT,
                    (now_s - p.received_s) * 1000.0,
                    "no COMMAND_ACK from the vehicle",
                )
            )
        return resend, expired
