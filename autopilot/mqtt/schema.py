"""What the bridge publishes: topic names and the JSON of every telemetry stream (documented in the README).

One :class:`VehicleView` per system id folds that vehicle's MAVLink messages into the latest value of
each stream; :meth:`VehicleView.payload` turns it into the JSON object published. Key names carry their
unit (``alt_amsl_m``, ``north_m_s``, ``roll_deg``), so a consumer never has to guess MAVLink's scaled
integers; velocities keep MAVLink's north-east-down axes because that is what the names say.

Pure: no sockets, no clock (times are arguments), no MQTT client.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from pymavlink.dialects.v20 import common as m2

from autopilot.mavlink.codec import MAVLinkMessage
from autopilot.mavlink.px4_modes import PX4_MODE, PX4_UNSUPPORTED, px4_mode_name

STREAMS = ("position", "velocity", "attitude", "battery", "state", "mission", "health", "statustext")
"""Telemetry streams, each on ``P/<sysid>/telemetry/<stream>``."""

DEFAULT_RATES_HZ: dict[str, float] = {
    "position": 5.0,
    "velocity": 5.0,
    "attitude": 5.0,
    "battery": 1.0,
    "state": 2.0,
    "mission": 2.0,
    "health": 1.0,
    "statustext": 0.0,  # 0: every message (an operator must see each warning), still counted and buffered
}
"""Publish-rate limit of each stream [Hz]; ``--rate STREAM=HZ`` overrides (0 = every update)."""

PX4_MODE_NUMBERS: dict[str, tuple[int, int]] = {
    **{mode.value: pair for mode, pair in PX4_MODE.items()},
    **{name: pair for pair, name in PX4_UNSUPPORTED.items()},
}
"""PX4 mode name (``POSCTL``, ``AUTO.LOITER`` …) → (main, sub) custom mode, for ``set_mode``."""

_ARMED = m2.MAV_MODE_FLAG_SAFETY_ARMED
_CUSTOM = m2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
_LOOP_KEYS = {
    "LOOP_P50": "loop_late_p50_us",
    "LOOP_P99": "loop_late_p99_us",
    "LOOP_MAX": "loop_late_max_us",
    "LOOP_OVR": "loop_overruns",
    "LOOP_STALL": "loop_stalls",
}
_SENSOR_NAMES = {
    m2.MAV_SYS_STATUS_SENSOR_3D_GYRO: "gyro",
    m2.MAV_SYS_STATUS_SENSOR_3D_ACCEL: "accel",
    m2.MAV_SYS_STATUS_SENSOR_3D_MAG: "mag",
    m2.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE: "baro",
    m2.MAV_SYS_STATUS_SENSOR_GPS: "gps",
    m2.MAV_SYS_STATUS_SENSOR_RC_RECEIVER: "rc",
    m2.MAV_SYS_STATUS_AHRS: "ahrs",
    m2.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS: "motors",
    m2.MAV_SYS_STATUS_GEOFENCE: "geofence",
    m2.MAV_SYS_STATUS_SENSOR_BATTERY: "battery",
}


def telemetry_topic(prefix: str, sysid: int, stream: str) -> str:
    """``P/<sysid>/telemetry/<stream>``."""
    return f"{prefix}/{sysid}/telemetry/{stream}"


def mode_name(custom_mode: int) -> str:
    """PX4's name of a ``HEARTBEAT.custom_mode`` (``main << 16 | sub << 24``)."""
    return px4_mode_name((custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF)


def _finite(x: float, digits: int) -> float | None:
    """JSON has no NaN: unknown values are ``null``."""
    return round(x, digits) if math.isfinite(x) else None


@dataclass(slots=True)
class VehicleView:
    """The latest value of every stream of one vehicle (mutable; owned by the bridge).

    Attributes:
        sysid: the vehicle's MAVLink system id.
        time_boot_ms: the newest ``time_boot_ms`` seen from it [ms] (messages without one, such as
            SYS_STATUS, are stamped with it).
        last_heartbeat_s: bridge-clock time of its last HEARTBEAT [s], None before the first.
        values: stream → its fields (without ``time_boot_ms`` and ``seq``).
        statustexts: STATUSTEXT fields not yet published, oldest first.
    """

    sysid: int
    time_boot_ms: int = 0
    last_heartbeat_s: float | None = None
    values: dict[str, dict[str, Any]] = field(default_factory=dict)
    statustexts: list[dict[str, Any]] = field(default_factory=list)

    def update(self, msg: MAVLinkMessage, now_s: float) -> tuple[str, ...]:
        """Fold one message in; returns the streams it changed.

        Args:
            msg: a decoded message whose source system is :attr:`sysid`.
            now_s: the bridge's monotonic clock [s].
        """
        t = getattr(msg, "time_boot_ms", None)
        if isinstance(t, int) and t > 0:
            self.time_boot_ms = t
        handler = _HANDLERS.get(msg.get_msgId())
        if handler is None:
            return ()
        if msg.get_msgId() == m2.MAVLINK_MSG_ID_HEARTBEAT:
            self.last_heartbeat_s = now_s
        return handler(self, msg)

    def payload(self, stream: str, seq: int) -> dict[str, Any] | None:
        """The JSON object to publish for ``stream`` (None before its first message)."""
        if stream == "statustext":
            if not self.statustexts:
                return None
            return {"time_boot_ms": self.time_boot_ms, "seq": seq, **self.statustexts.pop(0)}
        fields = self.values.get(stream)
        if fields is None:
            return None
        return {"time_boot_ms": self.time_boot_ms, "seq": seq, **fields}

    def _set(self, stream: str, **fields: Any) -> tuple[str, ...]:
        self.values.setdefault(stream, {}).update(fields)
        return (stream,)


def _global_position_int(v: VehicleView, msg: MAVLinkMessage) -> tuple[str, ...]:
    v._set(
        "position",
        lat_deg=msg.lat / 1e7,
        lon_deg=msg.lon / 1e7,
        alt_amsl_m=msg.alt / 1000.0,
        rel_alt_m=msg.relative_alt / 1000.0,
    )
    v._set("velocity", north_m_s=msg.vx / 100.0, east_m_s=msg.vy / 100.0, down_m_s=msg.vz / 100.0)
    return ("position", "velocity")


def _attitude(v: VehicleView, msg: MAVLinkMessage) -> tuple[str, ...]:
    return v._set(
        "attitude",
        roll_deg=_finite(math.degrees(msg.roll), 3),
        pitch_deg=_finite(math.degrees(msg.pitch), 3),
        yaw_deg=_finite(math.degrees(msg.yaw), 3),
    )


def _sys_status(v: VehicleView, msg: MAVLinkMessage) -> tuple[str, ...]:
    voltage = None if msg.voltage_battery == 0xFFFF else msg.voltage_battery / 1000.0
    remaining = None if msg.battery_remaining < 0 else msg.battery_remaining
    present, enabled, healthy = (
        msg.onboard_control_sensors_present,
        msg.onboard_control_sensors_enabled,
        msg.onboard_control_sensors_health,
    )
    unhealthy = sorted(
        name for bit, name in _SENSOR_NAMES.items() if present & enabled & bit and not healthy & bit
    )
    v._set("battery", voltage_v=voltage, remaining_pct=remaining)
    v._set(
        "health",
        sensors_present=present,
        sensors_enabled=enabled,
        sensors_health=healthy,
        sensors_unhealthy=unhealthy,
    )
    return ("battery", "health")


def _heartbeat(v: VehicleView, msg: MAVLinkMessage) -> tuple[str, ...]:
    mode = mode_name(msg.custom_mode) if msg.base_mode & _CUSTOM else None
    return v._set("state", armed=bool(msg.base_mode & _ARMED), mode=mode)


def _extended_sys_state(v: VehicleView, msg: MAVLinkMessage) -> tuple[str, ...]:
    landed = msg.landed_state
    return v._set(
        "state",
        landed=landed == m2.MAV_LANDED_STATE_ON_GROUND,
        in_air=landed
        in (m2.MAV_LANDED_STATE_IN_AIR, m2.MAV_LANDED_STATE_TAKEOFF, m2.MAV_LANDED_STATE_LANDING),
    )


def _mission_current(v: VehicleView, msg: MAVLinkMessage) -> tuple[str, ...]:
    total = getattr(msg, "total", 0xFFFF)
    return v._set("mission", current=msg.seq, total=None if total == 0xFFFF else total)


def _named_value_float(v: VehicleView, msg: MAVLinkMessage) -> tuple[str, ...]:
    name = msg.name.rstrip("\x00") if isinstance(msg.name, str) else msg.name.decode(errors="replace")
    key = _LOOP_KEYS.get(name)
    if key is None:
        return ()
    value = msg.value
    return v._set(
        "health", **{key: int(value) if key.endswith(("overruns", "stalls")) else _finite(value, 1)}
    )


def _statustext(v: VehicleView, msg: MAVLinkMessage) -> tuple[str, ...]:
    text = msg.text if isinstance(msg.text, str) else msg.text.decode(errors="replace")
    v.statustexts.append({"severity": int(msg.severity), "text": text.rstrip("\x00")})
    return ("statustext",)


_HANDLERS = {
    m2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: _global_position_int,
    m2.MAVLINK_MSG_ID_ATTITUDE: _attitude,
    m2.MAVLINK_MSG_ID_SYS_STATUS: _sys_status,
    m2.MAVLINK_MSG_ID_HEARTBEAT: _heartbeat,
    m2.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: _extended_sys_state,
    m2.MAVLINK_MSG_ID_MISSION_CURRENT: _mission_current,
    m2.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT: _named_value_float,
    m2.MAVLINK_MSG_ID_STATUSTEXT: _statustext,
}
HANDLED_MESSAGES = frozenset(_HANDLERS)
"""Message ids :meth:`VehicleView.update` uses (the bridge decodes no others)."""


@dataclass(slots=True)
class RateLimiter:
    """Publish at most once per ``1/rate_hz`` per stream, never losing the last update.

    An update arriving inside the interval is marked pending and published when the interval ends
    (:meth:`due`), so a consumer always ends up with the newest value and sees it with the least delay
    the rate allows.
    """

    rate_hz: float
    last_s: float = -math.inf
    pending: bool = False

    def offer(self, now_s: float) -> bool:
        """An update arrived at ``now_s`` [s]: True to publish it now, else it is left pending."""
        if self.rate_hz <= 0.0 or now_s - self.last_s >= 1.0 / self.rate_hz:
            self.last_s = now_s
            self.pending = False
            return True
        self.pending = True
        return False

    def due(self, now_s: float) -> bool:
        """True (once) when a pending update may now be published."""
        if self.pending and now_s - self.last_s >= 1.0 / self.rate_hz:
            self.last_s = now_s
            self.pending = False
            return True
        return False
