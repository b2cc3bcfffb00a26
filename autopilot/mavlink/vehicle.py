"""The PX4-personality vehicle on one MAVLink link: identity, commands, streams (sans-I/O).

One :class:`VehicleService` per link (PX4 has per-link stream rates); all of them act on the one
:class:`~autopilot.nav.navigator.Navigator`. Commands are answered with COMMAND_ACK addressed to the
sender within the same call; a retransmitted command (same sender, command and parameters within
``_DEDUPE_S``) gets the same ACK again without being executed twice. Refusals come with a STATUSTEXT
saying why. Frames: MAVLink NED/AMSL in, ENU local out, via :mod:`autopilot.mavlink.frames` and the
estimator origin's :class:`~autopilot.geodesy.LocalFrame`.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink2

from autopilot.mavlink.codec import MavlinkCodec, MAVLinkMessage
from autopilot.mavlink.frames import ned_to_enu, q_ned_frd_to_enu_flu, yaw_ned_to_enu
from autopilot.mavlink.protocol_version import (
    MAVLINK_MSG_ID_PROTOCOL_VERSION,
    protocol_version_message,
    register,
)
from autopilot.mavlink.px4_modes import mode_from_px4, px4_mode_name
from autopilot.mavlink.service import Address, Outgoing
from autopilot.mavlink.telemetry import (
    DEFAULT_STREAMS_HZ,
    TelemetrySnapshot,
    build,
    heartbeat,
    loop_health_values,
)
from autopilot.messages import VehicleState
from autopilot.nav.navigator import Navigator
from autopilot.nav.types import FlightMode, OffboardTarget, Outcome, Result

m2 = mavlink2
register()  # PROTOCOL_VERSION (id 300), absent from pymavlink 2.4.50's dialects, for encode and decode
_DEDUPE_S = 1.5
_FORCE_MAGIC = 21196
_GLOBAL_FRAMES_AMSL = {m2.MAV_FRAME_GLOBAL, m2.MAV_FRAME_GLOBAL_INT}
_GLOBAL_FRAMES_REL = {m2.MAV_FRAME_GLOBAL_RELATIVE_ALT, m2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT}
_RESULT = {
    Result.ACCEPTED: m2.MAV_RESULT_ACCEPTED,
    Result.DENIED: m2.MAV_RESULT_DENIED,
    Result.TEMPORARILY_REJECTED: m2.MAV_RESULT_TEMPORARILY_REJECTED,
    Result.UNSUPPORTED: m2.MAV_RESULT_UNSUPPORTED,
    Result.FAILED: m2.MAV_RESULT_FAILED,
}
CAPABILITIES = (
    m2.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    | m2.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | m2.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
    | m2.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
    | m2.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
    | m2.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
    | m2.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    | m2.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
    | m2.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY
)
FLIGHT_SW_VERSION = (1 << 24) | (15 << 16) | (0 << 8) | 255  # reported as 1.15.0 official (PX4 numbering)

# type_mask bits of SET_POSITION_TARGET_*
_IGNORE_POS = 0b111
_IGNORE_VEL = 0b111 << 3
_IGNORE_ACC = 0b111 << 6
_FORCE_SET = 1 << 9
_IGNORE_YAW = 1 << 10
_IGNORE_YAW_RATE = 1 << 11
# plausibility bounds of offboard fields (beyond them a setpoint is a bug or an attack, not a command)
_MAX_POS_M = 1.0e5
_MAX_VEL_M_S = 100.0
_MAX_ACC_M_S2 = 100.0
# type_mask bits of SET_ATTITUDE_TARGET
_ATT_IGNORE_THRUST = 1 << 6
_ATT_IGNORE_ATTITUDE = 1 << 7


@dataclass(slots=True)
class _Pending:
    msg: MAVLinkMessage
    sender: Address
    next_us: int


_PROGRESS_PERIOD_US = 1_000_000


@dataclass(slots=True)
class _Stream:
    interval_us: int
    next_us: int = 0


def _params(msg: MAVLinkMessage) -> tuple[float, ...]:
    return (msg.param1, msg.param2, msg.param3, msg.param4)


def _bits(values: tuple[float, ...]) -> bytes:
    return struct.pack(f"<{len(values)}f", *values)


class VehicleService:
    """Identity, commands, offboard setpoints and telemetry streams on one link."""

    def __init__(
        self,
        codec: MavlinkCodec,
        *,
        system_id: int,
        navigator: Navigator,
        snapshot: Callable[[], TelemetrySnapshot],
        state: Callable[[], VehicleState | None],
        clock_us: Callable[[], int],
        component_id: int = 1,
        streams_hz: dict[int, float] | None = None,
        on_reboot: Callable[[], None] | None = None,
        mission_current: Callable[[], MAVLinkMessage | None] | None = None,
    ) -> None:
        self._codec = codec
        self._mav = codec.mav
        self.system_id = system_id
        self.component_id = component_id
        self._nav = navigator
        self._snapshot = snapshot
        self._state = state
        self._clock_us = clock_us
        self._on_reboot = on_reboot
        self._mission_current = mission_current
        rates = dict(DEFAULT_STREAMS_HZ if streams_hz is None else streams_hz)
        self._defaults = {mid: round(1e6 / hz) for mid, hz in rates.items() if hz > 0}
        # staggered first due times, so streams of equal rate do not all fall due in the same poll
        self._streams = {mid: _Stream(us, i * 7_919) for i, (mid, us) in enumerate(self._defaults.items())}
        self._next_heartbeat_us = 0
        self._recent: dict[bytes, tuple[float, list[Outgoing]]] = {}
        self._last_key: dict[tuple[int, int], bytes] = {}
        self._pending: dict[tuple[int, int], _Pending] = {}
        self._pending_text: list[str] = []
        self.commands_handled = 0

    # --- helpers --------------------------------------------------------------------------------------

    def statustext(
        self, text: str, severity: int = m2.MAV_SEVERITY_INFO, to: Address | None = None
    ) -> Outgoing:
        """STATUSTEXT (cut to the 50-byte field)."""
        return Outgoing(self._mav.statustext_encode(severity, text.encode()[:50]), to)

    def _ack(self, msg: MAVLinkMessage, result: int, sender: Address, progress: int = 0) -> Outgoing:
        ack = self._mav.command_ack_encode(
            msg.command, result, progress, 0, msg.get_srcSystem(), msg.get_srcComponent()
        )
        return Outgoing(ack, sender)

    def _outcome(self, msg: MAVLinkMessage, outcome: Outcome, sender: Address) -> list[Outgoing]:
        out = [self._ack(msg, _RESULT[outcome.result], sender)]
        if outcome.reason:
            sev = m2.MAV_SEVERITY_INFO if outcome.ok else m2.MAV_SEVERITY_WARNING
            out.append(self.statustext(outcome.reason, sev, sender))
        return out

    def _refuse(
        self, msg: MAVLinkMessage, sender: Address, reason: str, result: int = m2.MAV_RESULT_DENIED
    ) -> list[Outgoing]:
        return [self._ack(msg, result, sender), self.statustext(reason, m2.MAV_SEVERITY_WARNING, sender)]

    def _for_us(self, msg: MAVLinkMessage) -> bool:
        ts, tc = msg.target_system, msg.target_component
        return ts in (0, self.system_id) and tc in (0, self.component_id)

    # --- receive -------------------------------------------------------------------------------------

    def handle(self, msg: MAVLinkMessage, sender: Address, now_us: int) -> list[Outgoing]:
        """Commands, pings, time sync, offboard setpoints; anything else is left to other services.

        ``now_us`` is wall-clock link time (de-duplication); the navigator gets the autopilot clock.
        """
        kind = msg.get_type()
        if kind in ("COMMAND_LONG", "COMMAND_INT"):
            if not self._for_us(msg):
                return []  # another vehicle's command: not ours to answer
            return self._command(msg, sender, now_us)
        if kind == "PING":
            if msg.target_system == 0 and msg.target_component == 0:
                return [
                    Outgoing(
                        self._mav.ping_encode(
                            msg.time_usec, msg.seq, msg.get_srcSystem(), msg.get_srcComponent()
                        ),
                        sender,
                    )
                ]
            return []
        if kind == "TIMESYNC":
            if msg.tc1 == 0:
                return [Outgoing(self._mav.timesync_encode(now_us * 1000, msg.ts1), sender)]
            return []
        if kind == "SET_ATTITUDE_TARGET":
            if msg.target_system not in (0, self.system_id):
                return []
            return self._attitude_target(msg, sender, self._clock_us())
        if kind in ("SET_POSITION_TARGET_LOCAL_NED", "SET_POSITION_TARGET_GLOBAL_INT"):
            if msg.target_system not in (0, self.system_id):
                return []
            return self._position_target(msg, sender, self._clock_us())
        return []

    def _command(self, msg: MAVLinkMessage, sender: Address, now_us: int) -> list[Outgoing]:
        kind = msg.get_type()
        if kind == "COMMAND_LONG":
            values = (*_params(msg), msg.param5, msg.param6, msg.param7)
        else:
            values = (*_params(msg), float(msg.x), float(msg.y), msg.z, float(msg.frame))
        key = _bits(values) + struct.pack(
            "<HBB?", msg.command, msg.get_srcSystem(), msg.get_srcComponent(), kind == "COMMAND_INT"
        )
        now_s = now_us / 1e6
        for k in [k for k, (t, _) in self._recent.items() if now_s - t > _DEDUPE_S or now_s < t]:
            del self._recent[k]
        cached = self._recent.get(key)
        origin = (msg.get_srcSystem(), msg.get_srcComponent())
        if cached is not None and self._last_key.get(origin) == key:
            # a retransmit repeats the sender's latest command: the same answer, no second run
            pending = self._pending.get(origin)
            if pending is not None and pending.msg.command == msg.command:
                return [self._ack(msg, m2.MAV_RESULT_IN_PROGRESS, sender, self._nav.takeoff_progress())]
            return [o for o in cached[1] if o.msg.get_type() == "COMMAND_ACK"]
        self.commands_handled += 1
        out = self._dispatch(msg, sender, self._clock_us())
        self._recent[key] = (now_s, out)
        self._last_key[origin] = key
        return out

    def _dispatch(self, msg: MAVLinkMessage, sender: Address, now_us: int) -> list[Outgoing]:
        cmd = msg.command
        p1, p2, p3, _ = _params(msg)
        nav = self._nav
        state = self._state()
        is_int = msg.get_type() == "COMMAND_INT"
        if cmd == m2.MAV_CMD_COMPONENT_ARM_DISARM:
            if p1 not in (0.0, 1.0):
                return self._refuse(msg, sender, f"Arm/disarm: param1 must be 0 or 1, got {p1}")
            force = p2 == _FORCE_MAGIC
            if p1 == 1.0:
                return self._outcome(msg, nav.commander.arm(now_us, state, force=force), sender)
            return self._outcome(msg, nav.commander.disarm(now_us, force=force), sender)
        if cmd == m2.MAV_CMD_DO_SET_MODE:
            if not (math.isfinite(p2) and math.isfinite(p1)):
                return self._refuse(msg, sender, "Set mode: base mode and main mode must be numbers")
            if not int(p1) & m2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
                return self._refuse(msg, sender, "Set mode: only PX4 custom modes are supported")
            main, sub = int(p2), int(p3) if math.isfinite(p3) else 0
            mode = mode_from_px4(main, sub)
            if mode is None:
                return self._refuse(msg, sender, f"Mode {px4_mode_name(main, sub)} not supported")
            out = self._outcome(msg, nav.set_mode(mode, now_us, state), sender)
            out.append(Outgoing(heartbeat(self._codec, self._snapshot())))  # the new mode at once
            return out
        if cmd == m2.MAV_CMD_NAV_TAKEOFF:
            alt = msg.param7 if not is_int else msg.z
            rel = None
            if math.isfinite(alt):
                home_amsl = self._home_amsl()
                if home_amsl is None:
                    return self._refuse(
                        msg, sender, "Takeoff: no home altitude yet", m2.MAV_RESULT_TEMPORARILY_REJECTED
                    )
                rel = alt - home_amsl
            outcome = nav.takeoff(now_us, state, rel)
            if not outcome.ok:
                return self._outcome(msg, outcome, sender)
            # a long action: IN_PROGRESS now and about every second, the final result when the climb ends
            self._pending[(msg.get_srcSystem(), msg.get_srcComponent())] = _Pending(msg, sender, 0)
            return [self._ack(msg, m2.MAV_RESULT_IN_PROGRESS, sender, 0)]
        if cmd == m2.MAV_CMD_NAV_LAND:
            return self._outcome(msg, nav.land(now_us, state), sender)
        if cmd == m2.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            return self._outcome(msg, nav.rtl(now_us, state), sender)
        if cmd == m2.MAV_CMD_DO_REPOSITION:
            return self._reposition(msg, sender, now_us, state)
        if cmd == m2.MAV_CMD_DO_CHANGE_SPEED:
            speed = p2
            if not math.isfinite(speed):
                return self._refuse(msg, sender, "Change speed: speed must be a finite number")
            return self._outcome(msg, nav.change_speed(speed), sender)
        if cmd == m2.MAV_CMD_DO_SET_HOME:
            return self._set_home(msg, sender, state)
        if cmd == m2.MAV_CMD_MISSION_START:
            return self._outcome(msg, nav.set_mode(FlightMode.AUTO_MISSION, now_us, state), sender)
        if cmd == m2.MAV_CMD_DO_FLIGHTTERMINATION:
            if p1 >= 0.5:
                if not nav.armed:
                    return self._refuse(msg, sender, "Flight termination denied: not armed")
                return self._outcome(msg, nav.commander.disarm(now_us, force=True), sender)
            return [self._ack(msg, m2.MAV_RESULT_ACCEPTED, sender)]
        if cmd == m2.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN:
            if nav.armed:
                return self._refuse(msg, sender, "Reboot/shutdown denied while armed")
            if p1 == 1.0:
                out = [
                    self._ack(msg, m2.MAV_RESULT_ACCEPTED, sender),
                    self.statustext("Rebooting", to=sender),
                ]
                if self._on_reboot is not None:
                    self._on_reboot()
                return out
            if p1 in (0.0,) or math.isnan(p1):
                return [self._ack(msg, m2.MAV_RESULT_ACCEPTED, sender)]
            return self._refuse(msg, sender, "Shutdown is not supported in SITL", m2.MAV_RESULT_UNSUPPORTED)
        if cmd == m2.MAV_CMD_SET_MESSAGE_INTERVAL:
            return self._set_interval(msg, sender, now_us, p1, p2)
        if cmd == m2.MAV_CMD_REQUEST_MESSAGE:
            return self._request_message(msg, sender, p1)
        if cmd == m2.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            return [
                self._ack(msg, m2.MAV_RESULT_ACCEPTED, sender),
                Outgoing(self.autopilot_version(), sender),
            ]
        if cmd == m2.MAV_CMD_GET_HOME_POSITION:
            home = build(self._codec, m2.MAVLINK_MSG_ID_HOME_POSITION, self._snapshot())
            if home is None:
                return self._refuse(msg, sender, "No home position yet", m2.MAV_RESULT_TEMPORARILY_REJECTED)
            return [self._ack(msg, m2.MAV_RESULT_ACCEPTED, sender), Outgoing(home, sender)]
        if cmd == m2.MAV_CMD_REQUEST_PROTOCOL_VERSION:
            # param1 = 1: "request the supported protocol versions" (the only value MAVLink defines)
            if p1 != 1.0:
                return self._refuse(msg, sender, f"Protocol version: param1 must be 1, got {p1}")
            return [
                self._ack(msg, m2.MAV_RESULT_ACCEPTED, sender),
                Outgoing(protocol_version_message(), sender),
            ]
        return [self._ack(msg, m2.MAV_RESULT_UNSUPPORTED, sender)]

    def _home_amsl(self) -> float | None:
        snap = self._snapshot()
        if snap.home is None or snap.frame is None:
            return None
        return snap.frame.enu_to_geodetic(*snap.home.pos_enu_m)[2]

    def _global_to_enu(
        self, lat_deg: float, lon_deg: float, alt_m: float, frame: int
    ) -> tuple[float, float, float] | str:
        snap = self._snapshot()
        if snap.frame is None:
            return "no global position yet"
        if not (-90.0 <= lat_deg <= 90.0 and -180.0 <= lon_deg <= 180.0) or not math.isfinite(alt_m):
            return f"position out of range ({lat_deg}, {lon_deg}, {alt_m})"
        if frame in _GLOBAL_FRAMES_REL:
            home_amsl = self._home_amsl()
            if home_amsl is None:
                return "no home yet for a relative altitude"
            alt_m = home_amsl + alt_m
        elif frame not in _GLOBAL_FRAMES_AMSL:
            return f"frame {frame} not supported"
        return snap.frame.geodetic_to_enu(lat_deg, lon_deg, alt_m)

    def _reposition(
        self, msg: MAVLinkMessage, sender: Address, now_us: int, state: VehicleState | None
    ) -> list[Outgoing]:
        if msg.get_type() == "COMMAND_INT":
            lat, lon, alt, frame = msg.x / 1e7, msg.y / 1e7, msg.z, msg.frame
        else:
            lat, lon, alt, frame = msg.param5, msg.param6, msg.param7, m2.MAV_FRAME_GLOBAL
        snap = self._snapshot()
        if state is None:
            return self._refuse(
                msg, sender, "Reposition: no position estimate", m2.MAV_RESULT_TEMPORARILY_REJECTED
            )
        if math.isnan(lat) or math.isnan(lon):
            if snap.frame is None:
                return self._refuse(msg, sender, "Reposition: no global position")
            here = snap.frame.enu_to_geodetic(*state.pos_enu_m)
            lat = here[0] if math.isnan(lat) else lat
            lon = here[1] if math.isnan(lon) else lon
        if math.isnan(alt):
            target_z = state.pos_enu_m[2]
            enu = self._global_to_enu(lat, lon, 0.0, m2.MAV_FRAME_GLOBAL)
            if isinstance(enu, str):
                return self._refuse(msg, sender, f"Reposition: {enu}")
            enu = (enu[0], enu[1], target_z)
        else:
            found = self._global_to_enu(lat, lon, alt, frame)
            if isinstance(found, str):
                return self._refuse(msg, sender, f"Reposition: {found}")
            enu = found
        yaw = msg.param4
        yaw_enu = yaw_ned_to_enu(yaw) if math.isfinite(yaw) else None
        if math.isfinite(msg.param1) and msg.param1 > 0:
            self._nav.change_speed(msg.param1)
        return self._outcome(msg, self._nav.reposition(now_us, state, enu, yaw_enu), sender)

    def _set_home(self, msg: MAVLinkMessage, sender: Address, state: VehicleState | None) -> list[Outgoing]:
        if msg.param1 == 1.0:
            if state is None:
                return self._refuse(
                    msg, sender, "Set home: no position estimate", m2.MAV_RESULT_TEMPORARILY_REJECTED
                )
            return self._outcome(msg, self._nav.commander.set_home(state.pos_enu_m), sender)
        if msg.get_type() == "COMMAND_INT":
            lat, lon, alt, frame = msg.x / 1e7, msg.y / 1e7, msg.z, msg.frame
        else:
            lat, lon, alt, frame = msg.param5, msg.param6, msg.param7, m2.MAV_FRAME_GLOBAL
        found = self._global_to_enu(
            lat, lon, alt, frame if frame in _GLOBAL_FRAMES_AMSL else m2.MAV_FRAME_GLOBAL
        )
        if isinstance(found, str):
            return self._refuse(msg, sender, f"Set home: {found}")
        return self._outcome(msg, self._nav.commander.set_home(found), sender)

    def _set_interval(
        self, msg: MAVLinkMessage, sender: Address, now_us: int, msg_id: float, interval: float
    ) -> list[Outgoing]:
        if not (math.isfinite(msg_id) and math.isfinite(interval)):
            return self._refuse(msg, sender, "Set message interval: id and interval must be numbers")
        mid = int(msg_id)
        if mid not in DEFAULT_STREAMS_HZ and mid != m2.MAVLINK_MSG_ID_HEARTBEAT:
            return self._refuse(
                msg, sender, f"Message {mid} is not streamed by this vehicle", m2.MAV_RESULT_UNSUPPORTED
            )
        if mid == m2.MAVLINK_MSG_ID_HEARTBEAT:
            return [self._ack(msg, m2.MAV_RESULT_ACCEPTED, sender)]
        if interval == 0.0:
            us = self._defaults.get(mid, round(1e6 / DEFAULT_STREAMS_HZ.get(mid, 1.0)))
        elif interval < 0.0:
            us = 0
        elif interval < 1000.0:
            return self._refuse(msg, sender, "Set message interval: at most 1 kHz")
        else:
            us = round(interval)
        if us == 0:
            self._streams.pop(mid, None)
        else:
            self._streams[mid] = _Stream(us, now_us)
        return [self._ack(msg, m2.MAV_RESULT_ACCEPTED, sender)]

    def _request_message(self, msg: MAVLinkMessage, sender: Address, msg_id: float) -> list[Outgoing]:
        if not math.isfinite(msg_id):
            return self._refuse(msg, sender, "Request message: id must be a number")
        mid = int(msg_id)
        if mid == m2.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            reply: MAVLinkMessage | None = self.autopilot_version()
        elif mid == MAVLINK_MSG_ID_PROTOCOL_VERSION:
            reply = protocol_version_message()
        elif mid == m2.MAVLINK_MSG_ID_HEARTBEAT:
            reply = heartbeat(self._codec, self._snapshot())
        elif mid == m2.MAVLINK_MSG_ID_MISSION_CURRENT and self._mission_current is not None:
            reply = self._mission_current()
        elif mid in DEFAULT_STREAMS_HZ:
            reply = build(self._codec, mid, self._snapshot())
            if reply is None:
                return self._refuse(
                    msg, sender, f"Message {mid} not available yet", m2.MAV_RESULT_TEMPORARILY_REJECTED
                )
        else:
            return self._refuse(msg, sender, f"Message {mid} is not supported", m2.MAV_RESULT_UNSUPPORTED)
        return [self._ack(msg, m2.MAV_RESULT_ACCEPTED, sender), Outgoing(reply, sender)]

    def _position_target(self, msg: MAVLinkMessage, sender: Address, now_us: int) -> list[Outgoing]:
        mask = int(msg.type_mask)
        checks: list[tuple[float, float]] = []  # (value, largest plausible magnitude) of unmasked fields
        if not mask & _IGNORE_POS and msg.get_type() == "SET_POSITION_TARGET_LOCAL_NED":
            checks += [(msg.x, _MAX_POS_M), (msg.y, _MAX_POS_M), (msg.z, _MAX_POS_M)]
        if not mask & _IGNORE_VEL:
            checks += [(msg.vx, _MAX_VEL_M_S), (msg.vy, _MAX_VEL_M_S), (msg.vz, _MAX_VEL_M_S)]
        if not mask & _IGNORE_ACC:
            checks += [(msg.afx, _MAX_ACC_M_S2), (msg.afy, _MAX_ACC_M_S2), (msg.afz, _MAX_ACC_M_S2)]
        if not mask & _IGNORE_YAW:
            checks.append((msg.yaw, 100.0))
        if not mask & _IGNORE_YAW_RATE:
            checks.append((msg.yaw_rate, 100.0))
        if any(not (math.isfinite(v) and abs(v) <= limit) for v, limit in checks):
            return [
                self.statustext(
                    "Offboard setpoint refused: NaN/Inf or absurd field", m2.MAV_SEVERITY_WARNING, sender
                )
            ]
        pos = vel = acc = None
        if not mask & _IGNORE_POS:
            if msg.get_type() == "SET_POSITION_TARGET_LOCAL_NED":
                if msg.coordinate_frame != m2.MAV_FRAME_LOCAL_NED:
                    return [
                        self.statustext(
                            f"Offboard frame {msg.coordinate_frame} not supported",
                            m2.MAV_SEVERITY_WARNING,
                            sender,
                        )
                    ]
                pos = ned_to_enu((msg.x, msg.y, msg.z))
            else:
                found = self._global_to_enu(
                    msg.lat_int / 1e7, msg.lon_int / 1e7, msg.alt, msg.coordinate_frame
                )
                if isinstance(found, str):
                    return [
                        self.statustext(
                            f"Offboard setpoint refused: {found}", m2.MAV_SEVERITY_WARNING, sender
                        )
                    ]
                pos = found
        elif msg.get_type() == "SET_POSITION_TARGET_LOCAL_NED" and msg.coordinate_frame not in (
            m2.MAV_FRAME_LOCAL_NED,
            m2.MAV_FRAME_BODY_NED,
        ):
            return [
                self.statustext(
                    f"Offboard frame {msg.coordinate_frame} not supported", m2.MAV_SEVERITY_WARNING, sender
                )
            ]
        if not mask & _IGNORE_VEL:
            v_ned = (msg.vx, msg.vy, msg.vz)
            if (
                msg.get_type() == "SET_POSITION_TARGET_LOCAL_NED"
                and msg.coordinate_frame == m2.MAV_FRAME_BODY_NED
            ):
                # MAVSDK's set_velocity_body: forward, right, down relative to the heading
                state = self._state()
                yaw_ned = math.pi / 2.0 - (_yaw(state) if state is not None else 0.0)
                c, s = math.cos(yaw_ned), math.sin(yaw_ned)
                v_ned = (c * msg.vx - s * msg.vy, s * msg.vx + c * msg.vy, msg.vz)
            vel = ned_to_enu(v_ned)
        if not mask & _IGNORE_ACC:
            acc = ned_to_enu((msg.afx, msg.afy, msg.afz))
        yaw = None if mask & _IGNORE_YAW else yaw_ned_to_enu(msg.yaw)
        yaw_rate = None if mask & _IGNORE_YAW_RATE else -msg.yaw_rate
        self._nav.offboard_setpoint(OffboardTarget(now_us, pos, vel, acc, yaw, yaw_rate))
        return []

    def _attitude_target(self, msg: MAVLinkMessage, sender: Address, now_us: int) -> list[Outgoing]:
        """SET_ATTITUDE_TARGET: attitude (body FRD → NED quaternion) and collective thrust in [0, 1]."""
        mask = int(msg.type_mask)
        if mask & _ATT_IGNORE_ATTITUDE:
            return [
                self.statustext(
                    "Offboard body-rate targets are not supported", m2.MAV_SEVERITY_WARNING, sender
                )
            ]
        q = tuple(float(c) for c in msg.q)
        thrust = float(msg.thrust)
        norm = math.sqrt(sum(c * c for c in q)) if all(math.isfinite(c) for c in q) else math.nan
        if not 0.9 < norm < 1.1:
            return [
                self.statustext(
                    "Offboard attitude refused: not a unit quaternion", m2.MAV_SEVERITY_WARNING, sender
                )
            ]
        if not mask & _ATT_IGNORE_THRUST and not (math.isfinite(thrust) and 0.0 <= thrust <= 1.0):
            return [
                self.statustext(
                    "Offboard attitude refused: thrust not in [0, 1]", m2.MAV_SEVERITY_WARNING, sender
                )
            ]
        q_ned = (q[0] / norm, q[1] / norm, q[2] / norm, q[3] / norm)
        target = OffboardTarget(
            now_us,
            q_enu_flu=q_ned_frd_to_enu_flu(q_ned),
            thrust_norm=None if mask & _ATT_IGNORE_THRUST else thrust,
        )
        self._nav.offboard_setpoint(target)
        return []

    # --- identity ----------------------------------------------------------------------------------

    def autopilot_version(self) -> MAVLinkMessage:
        """AUTOPILOT_VERSION with the capabilities MAVSDK and QGC look at."""
        return self._mav.autopilot_version_encode(
            CAPABILITIES, FLIGHT_SW_VERSION, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0x26AC, 0x0011,
            0x5059_5155_4144_0000 + self.system_id, [0] * 18,
        )  # fmt: skip

    # --- streams -----------------------------------------------------------------------------------

    def _progress(self, now_us: int) -> list[Outgoing]:
        """IN_PROGRESS / final COMMAND_ACKs of running long actions (NAV_TAKEOFF)."""
        out: list[Outgoing] = []
        nav = self._nav
        for origin, pending in list(self._pending.items()):
            if nav.mode is FlightMode.AUTO_TAKEOFF and nav.armed:
                if now_us >= pending.next_us:
                    pending.next_us = now_us + _PROGRESS_PERIOD_US
                    out.append(
                        self._ack(
                            pending.msg, m2.MAV_RESULT_IN_PROGRESS, pending.sender, nav.takeoff_progress()
                        )
                    )
                continue
            done = nav.armed and nav.mode in (FlightMode.AUTO_LOITER, FlightMode.POSCTL)
            result = m2.MAV_RESULT_ACCEPTED if done else m2.MAV_RESULT_FAILED
            out.append(self._ack(pending.msg, result, pending.sender, 100 if done else 0))
            del self._pending[origin]
        return out

    def poll(self, now_us: int) -> list[Outgoing]:
        """HEARTBEAT at 1 Hz, long-action progress, and every stream whose interval has passed."""
        out: list[Outgoing] = self._progress(now_us) if self._pending else []
        snap: TelemetrySnapshot | None = None
        if now_us >= self._next_heartbeat_us or now_us + 2_000_000 < self._next_heartbeat_us:
            snap = self._snapshot()
            out.append(Outgoing(heartbeat(self._codec, snap)))
            self._next_heartbeat_us = now_us + 1_000_000
        for mid, stream in self._streams.items():
            if now_us < stream.next_us and now_us + 2 * stream.interval_us > stream.next_us:
                continue
            stream.next_us = max(stream.next_us + stream.interval_us, now_us)
            if snap is None:
                snap = self._snapshot()
            if mid == m2.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT:
                out.extend(Outgoing(m) for m in loop_health_values(self._codec, snap))
                continue
            if mid == m2.MAVLINK_MSG_ID_MISSION_CURRENT and self._mission_current is not None:
                cur = self._mission_current()
                if cur is not None:
                    out.append(Outgoing(cur))
                continue
            msg = build(self._codec, mid, snap)
            if msg is not None:
                out.append(Outgoing(msg))
        return out


def _yaw(state: VehicleState) -> float:
    w, x, y, z = state.q_enu_flu
    return math.atan2(2.0 * (x * y + w * z), 1.0 - 2.0 * (y * y + z * z))
