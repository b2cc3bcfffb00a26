"""The PX4-personality vehicle on one MAVLink link: commands, offboard setpoints, streams (sans-I/O).

One :class:`VehicleService` per link (PX4 has per-link stream rates); all of them act on the one
:class:`~autopilot.nav.navigator.Navigator` and its commander. What it does with a message:

* COMMAND_LONG / COMMAND_INT for this vehicle → the handler of :data:`COMMANDS`, one per command,
  grouped by capability as MAVSDK groups its plugins (:mod:`~autopilot.mavlink.commands.action`,
  :mod:`~autopilot.mavlink.commands.mission`, :mod:`~autopilot.mavlink.commands.info`,
  :mod:`~autopilot.mavlink.commands.telemetry`); an unknown command gets UNSUPPORTED. Answers go to
  the sender within the same call; a retransmitted command (same sender, command and parameters
  within ``_DEDUPE_S`` of wall time) gets the same ACK again without being run twice.
* SET_POSITION_TARGET_* / SET_ATTITUDE_TARGET → :mod:`autopilot.mavlink.offboard`.
* MANUAL_CONTROL / RC_CHANNELS_OVERRIDE → :mod:`autopilot.mavlink.manual` → the navigator's sticks
  (a refused one is counted and gets a STATUSTEXT, at most one a second).
* PING and TIMESYNC are answered.

:meth:`VehicleService.poll` sends the 1 Hz HEARTBEAT, the progress of long actions (NAV_TAKEOFF) and
every stream that is due (:mod:`autopilot.mavlink.streams`, :mod:`autopilot.mavlink.encoders`).
Frames: MAVLink NED/AMSL in, ENU local out, via :mod:`autopilot.mavlink.frames` and the estimator
origin's :class:`~autopilot.geodesy.LocalFrame`.
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as m2

from autopilot.geodesy import LocalFrame
from autopilot.mavlink import manual, offboard
from autopilot.mavlink.codec import MavlinkCodec, MAVLinkMessage
from autopilot.mavlink.commands import COMMANDS, CommandRequest
from autopilot.mavlink.encoders import ENCODERS, heartbeat, loop_health_values
from autopilot.mavlink.protocol_version import register
from autopilot.mavlink.service import Address, Outgoing
from autopilot.mavlink.signing import Signing
from autopilot.mavlink.streams import StreamSchedule
from autopilot.mavlink.telemetry import DEFAULT_STREAMS_HZ, TelemetrySnapshot
from autopilot.messages import VehicleState
from autopilot.nav.navigator import Navigator
from autopilot.nav.types import FlightMode, Home

register()  # PROTOCOL_VERSION (id 300), absent from pymavlink 2.4.50's dialects, for encode and decode
_DEDUPE_S = 1.5
_DEDUPE_MAX = 4096  # answers remembered at most (memory stays bounded under a flood of commands)
# Requests answered again when repeated with confirmation 0 (a new request, not a retransmission).
# MAVSDK (3.10.2 … 4.1, src/mavsdk/core/system_impl.cpp set_connected) asks for AUTOPILOT_VERSION on
# connecting; its Info plugin, made when info.get_version() is first called (mavsdk_server's
# LazyPlugin), asks again at once (plugins/info/info_impl.cpp enable → add_call_every, which runs
# "straightaway") and waits only 0.5 s for the answer (wait_for_identification); the first answer
# went by before the plugin existed. A repeat within _DEDUPE_S got only an ACK, so get_version()
# said INFORMATION_NOT_RECEIVED_YET (MAVSDK's next try comes 1 s after the ACK). PX4 answers every
# REQUEST_MESSAGE (src/modules/mavlink/mavlink_receiver.cpp handle_request_message_command), and
# sending a message twice is harmless; a retransmission that says so (confirmation > 0) still is not.
_REPEATABLE_REQUESTS = frozenset({m2.MAV_CMD_REQUEST_MESSAGE, m2.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES})
_PROGRESS_PERIOD_US = 500_000  # IN_PROGRESS twice a second: "at least every 1 s" (safety B6) on a busy link
_HEARTBEAT_PERIOD_US = 1_000_000


@dataclass(slots=True)
class _LongAction:
    """A command that answers IN_PROGRESS now and its result later (NAV_TAKEOFF)."""

    request: CommandRequest
    next_us: int = 0


_TOOK_EFFECT = (m2.MAV_RESULT_ACCEPTED, m2.MAV_RESULT_IN_PROGRESS)


def _took_effect(out: list[Outgoing]) -> bool:
    """The answers hold an ACCEPTED or IN_PROGRESS COMMAND_ACK (the command acted)."""
    return any(o.msg.get_type() == "COMMAND_ACK" and o.msg.result in _TOOK_EFFECT for o in out)


def _ignore(_flag: bool) -> None:
    """What a failure hook does until the process attaches the real one."""


def _bits(values: tuple[float, ...]) -> bytes:
    return struct.pack(f"<{len(values)}f", *values)


class VehicleService:
    """Commands, offboard setpoints and telemetry streams on one link.

    Args:
        codec: the link's codec.
        system_id: this vehicle's MAVLink system id.
        navigator: the flight modes (and, through them, the commander).
        snapshot: the telemetry snapshot of now.
        state: the vehicle's state of now (None before alignment).
        clock_us: the autopilot's clock [µs] (what the flight logic is given).
        component_id: this component's id.
        streams_hz: initial stream rates (None: :data:`DEFAULT_STREAMS_HZ`).
        on_reboot: PREFLIGHT_REBOOT's action (None: acknowledged only).
        mission_current: the MISSION_CURRENT to stream (from the mission service).
    """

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
        self.codec = codec
        self._mav = codec.mav
        self.system_id = system_id
        self.component_id = component_id
        self.nav = navigator
        self.snapshot = snapshot
        self._state = state
        self._clock_us = clock_us
        self.on_reboot = on_reboot
        self.mission_current = mission_current
        self.streams = StreamSchedule(DEFAULT_STREAMS_HZ, streams_hz)
        self._next_heartbeat_us = 0
        self._recent: dict[bytes, tuple[float, list[Outgoing]]] = {}
        self._last_key: dict[tuple[int, int], bytes] = {}
        self._long: dict[tuple[int, int], _LongAction] = {}
        self.commands_handled = 0
        # MAV_CMD_INJECT_FAILURE's reach (:mod:`~autopilot.mavlink.commands.failure`), set by the process
        self.inject_failure: Callable[[int, int, int], None] | None = None  # to the simulator
        self.battery_failed: Callable[[bool], None] = _ignore
        self.mute: Callable[[bool], None] = _ignore
        self.signing = Signing()  # the ground links' (the ground interface gives its own)
        self.link_secure = False  # this link may set the first signing key
        self._override = manual.OverrideChannels()  # this link's RC_CHANNELS_OVERRIDE channels
        self._stick_warned_us = -(10**12)  # last STATUSTEXT about a refused stick message [µs, wall]

    def statustext(
        self, text: str, severity: int = m2.MAV_SEVERITY_INFO, to: Address | None = None
    ) -> Outgoing:
        """STATUSTEXT (cut to the 50-byte field)."""
        return Outgoing(self._mav.statustext_encode(severity, text.encode()[:50]), to)

    # --- receive ---------------------------------------------------------------------------------

    def handle(self, msg: MAVLinkMessage, sender: Address, now_us: int) -> list[Outgoing]:
        """Commands, pings, time sync, offboard setpoints; anything else is left to other services.

        ``now_us`` is wall-clock link time (de-duplication); the navigator gets the autopilot clock.
        """
        kind = msg.get_type()
        if kind == "HEARTBEAT":
            # only a ground station keeps the data link alive (PX4); with signing on, only a signed one
            # (an unsigned HEARTBEAT is let in for discovery, and a spoofed one must not mask a loss)
            if msg.type == m2.MAV_TYPE_GCS and (not self.signing.active or getattr(msg, "_signed", False)):
                self.nav.commander.on_gcs_heartbeat(self._clock_us())
            return []
        if kind == "SETUP_SIGNING":
            if (msg.target_system, msg.target_component) not in ((self.system_id, self.component_id), (0, 0)):
                return []
            return [self.statustext(self._setup_signing(msg), m2.MAV_SEVERITY_NOTICE, sender)]
        if kind in ("COMMAND_LONG", "COMMAND_INT"):
            if msg.target_system not in (0, self.system_id) or msg.target_component not in (
                0,
                self.component_id,
            ):
                return []  # another vehicle's command: not ours to answer
            return self._command(msg, sender, now_us)
        if kind == "PING":
            if msg.target_system == 0 and msg.target_component == 0:
                reply = self._mav.ping_encode(
                    msg.time_usec, msg.seq, msg.get_srcSystem(), msg.get_srcComponent()
                )
                return [Outgoing(reply, sender)]
            return []
        if kind == "TIMESYNC":
            if msg.tc1 == 0:
                return [Outgoing(self._mav.timesync_encode(now_us * 1000, msg.ts1), sender)]
            return []
        if kind in ("MANUAL_CONTROL", "RC_CHANNELS_OVERRIDE"):
            return self._sticks(msg, sender, now_us)
        if kind in ("SET_ATTITUDE_TARGET", "SET_POSITION_TARGET_LOCAL_NED", "SET_POSITION_TARGET_GLOBAL_INT"):
            if msg.target_system not in (0, self.system_id):
                return []
            return self._setpoint(msg, sender)
        return []

    def _setup_signing(self, msg: MAVLinkMessage) -> str:
        """SETUP_SIGNING (it has no ACK; the answer is a STATUSTEXT): refused while armed; the first key
        only over a link marked secure; a change (or an all-zero key: off) only signed with the current
        key, which the codec has checked already (an unsigned one never gets here)."""
        if self.nav.armed:
            return "Signing setup refused while armed"
        if self.signing.active and not getattr(msg, "_signed", False):
            return "Signing setup refused: not signed with the current key"
        if not self.signing.active and not self.link_secure:
            return "Signing setup refused: link not marked secure"
        key = bytes(msg.secret_key)
        self.signing.set_key(key, int(msg.initial_timestamp))
        return "Signing enabled" if self.signing.active else "Signing disabled"

    def _sticks(self, msg: MAVLinkMessage, sender: Address, now_us: int) -> list[Outgoing]:
        """A stick message: the reading to the navigator, or counted and (once a second) answered."""
        nav = self.nav
        at_us = nav.commander.link_now_us(self._clock_us())
        params = nav.params
        if msg.get_type() == "MANUAL_CONTROL":
            reading = manual.from_manual_control(msg, self.system_id, params, at_us)
        else:
            reading = self._override.update(msg, self.system_id, params, at_us)
        if reading is None:
            return []
        if isinstance(reading, manual.Refused):
            nav.manual.on_rejected()
            if now_us - self._stick_warned_us < 1_000_000:
                return []
            self._stick_warned_us = now_us
            return [self.statustext(reading.reason, m2.MAV_SEVERITY_WARNING, sender)]
        nav.manual.on_input(reading)
        return []

    def _setpoint(self, msg: MAVLinkMessage, sender: Address) -> list[Outgoing]:
        now_us = self._clock_us()
        if msg.get_type() == "SET_ATTITUDE_TARGET":
            target = offboard.attitude_target(msg, now_us)
        else:
            target = offboard.position_target(msg, now_us, self._state(), self._where)
        if isinstance(target, str):
            return [self.statustext(target, m2.MAV_SEVERITY_WARNING, sender)]
        self.nav.offboard_setpoint(target)
        return []

    def _where(self) -> tuple[LocalFrame | None, Home | None]:
        snap = self.snapshot()
        return snap.frame, snap.home

    def _command(self, msg: MAVLinkMessage, sender: Address, now_us: int) -> list[Outgoing]:
        values: tuple[float, ...]
        if msg.get_type() == "COMMAND_LONG":
            values = (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7)
        else:
            values = (msg.param1, msg.param2, msg.param3, msg.param4, float(msg.x), float(msg.y), msg.z)
            values += (float(msg.frame),)
        origin = (msg.get_srcSystem(), msg.get_srcComponent())
        key = _bits(values) + struct.pack("<HBB?", msg.command, *origin, msg.get_type() == "COMMAND_INT")
        now_s = now_us / 1e6
        self._forget_old(now_s)
        cached = self._recent.get(key)
        first_try = getattr(msg, "confirmation", 0) == 0
        repeatable = msg.command in _REPEATABLE_REQUESTS and first_try
        # a refusal changed nothing: the same command sent anew (confirmation 0, not a retransmission)
        # is tried again, as the cause may be gone (SYS_FAILURE_EN set, the vehicle landed …)
        if cached is not None and first_try and not _took_effect(cached[1]):
            cached = None
        if cached is not None and self._last_key.get(origin) == key and not repeatable:
            # a retransmit repeats the sender's latest command: the same answer, no second run
            running = self._long.get(origin)
            if running is not None and running.request.msg.command == msg.command:
                retry = CommandRequest(msg, sender, self._clock_us(), now_us, None, self._mav)
                return [retry.ack(m2.MAV_RESULT_IN_PROGRESS, self.nav.takeoff_progress())]
            return [o for o in cached[1] if o.msg.get_type() == "COMMAND_ACK"]
        self.commands_handled += 1
        req = CommandRequest(msg, sender, self._clock_us(), now_us, self._state(), self._mav)
        handler = COMMANDS.get(msg.command)
        out = handler(self, req) if handler is not None else [req.ack(m2.MAV_RESULT_UNSUPPORTED)]
        self._recent.pop(key, None)  # re-inserted at the end: the dict stays in time order
        self._recent[key] = (now_s, out)
        self._last_key[origin] = key
        return out

    def _forget_old(self, now_s: float) -> None:
        """Drop the remembered answers older than ``_DEDUPE_S`` (all of them if the clock went back),
        and the oldest beyond ``_DEDUPE_MAX``: the dict is in time order, so this looks at the expired
        entries only (a flood of commands must not make each one scan all the others)."""
        recent = self._recent
        if recent and now_s < recent[next(reversed(recent))][0]:
            recent.clear()
        while recent:
            oldest = next(iter(recent))
            if now_s - recent[oldest][0] <= _DEDUPE_S and len(recent) < _DEDUPE_MAX:
                break
            del recent[oldest]

    def start_long_action(self, req: CommandRequest) -> None:
        """``req`` answered IN_PROGRESS: :meth:`poll` sends its progress and then its result."""
        self._long[(req.msg.get_srcSystem(), req.msg.get_srcComponent())] = _LongAction(req)

    # --- timers ----------------------------------------------------------------------------------

    def _progress(self, now_us: int) -> list[Outgoing]:
        """IN_PROGRESS / final COMMAND_ACKs of running long actions (NAV_TAKEOFF)."""
        out: list[Outgoing] = []
        nav = self.nav
        for origin, action in list(self._long.items()):
            req = action.request
            if nav.mode is FlightMode.AUTO_TAKEOFF and nav.armed:
                if now_us >= action.next_us:
                    action.next_us = now_us + _PROGRESS_PERIOD_US
                    out.append(req.ack(m2.MAV_RESULT_IN_PROGRESS, nav.takeoff_progress()))
                continue
            done = nav.armed and nav.mode in (FlightMode.AUTO_LOITER, FlightMode.POSCTL)
            out.append(req.ack(m2.MAV_RESULT_ACCEPTED if done else m2.MAV_RESULT_FAILED, 100 if done else 0))
            del self._long[origin]
        return out

    def poll(self, now_us: int) -> list[Outgoing]:
        """HEARTBEAT at 1 Hz, long-action progress, and every stream whose interval has passed."""
        out: list[Outgoing] = self._progress(now_us) if self._long else []
        snap: TelemetrySnapshot | None = None
        if now_us >= self._next_heartbeat_us or now_us + 2 * _HEARTBEAT_PERIOD_US < self._next_heartbeat_us:
            snap = self.snapshot()
            out.append(Outgoing(heartbeat(self.codec, snap)))
            self._next_heartbeat_us = now_us + _HEARTBEAT_PERIOD_US
        for mid in self.streams.due(now_us):
            if snap is None:
                snap = self.snapshot()
            if mid == m2.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT:
                out.extend(Outgoing(m) for m in loop_health_values(self.codec, snap))
            elif mid == m2.MAVLINK_MSG_ID_MISSION_CURRENT:
                current = self.mission_current() if self.mission_current is not None else None
                if current is not None:
                    out.append(Outgoing(current))
            elif mid in ENCODERS:
                msg = ENCODERS[mid](self.codec, snap)
                if msg is not None:
                    out.append(Outgoing(msg))
        return out
