"""The bridge's logic without I/O: MAVLink datagrams and MQTT messages in, frames and publishes out.

:class:`BridgeCore` knows the fleet (one :class:`VehicleView` per system id that sends an autopilot
HEARTBEAT), limits each stream's rate, numbers every topic's payloads (``seq``), turns commands into
COMMAND_LONG/INT and their acks back into JSON, and puts everything it publishes into one bounded
:class:`Outbox`. The asyncio shell (:mod:`autopilot.mqtt.service`) only moves bytes and calls
:meth:`BridgeCore.tick`; times are arguments, so tests drive it without sockets or a broker.
"""

from __future__ import annotations

import json
import logging
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from pymavlink.dialects.v20 import common as m2

from autopilot import __version__
from autopilot.mavlink.codec import MavlinkCodec, MAVLinkMessage
from autopilot.mqtt.commands import (
    NO_VEHICLE,
    PARSE_ERROR,
    STALE,
    CommandError,
    CommandTracker,
    Outcome,
    Pending,
    parse_command,
    request_id_of,
    staleness,
)
from autopilot.mqtt.outbox import Message, Outbox
from autopilot.mqtt.schema import (
    DEFAULT_RATES_HZ,
    HANDLED_MESSAGES,
    STREAMS,
    RateLimiter,
    VehicleView,
    telemetry_topic,
)

log = logging.getLogger("mavlink_mqtt")

Address = tuple[str, int]
Send = Callable[[bytes, Address], None]

OFFLINE_AFTER_S = 3.0
HEARTBEAT_PERIOD_S = 1.0
STATUS_PERIOD_S = 1.0
_MAX_VEHICLES = 255
_MAX_STATUSTEXTS = 64
_WANTED = frozenset(
    (*HANDLED_MESSAGES, m2.MAVLINK_MSG_ID_COMMAND_ACK)
)  # unpublished STATUSTEXTs kept per vehicle when its stream is rate-limited


@dataclass(frozen=True, slots=True)
class CoreConfig:
    """What the core needs to know (the CLI fills it).

    Attributes:
        prefix: topic prefix ``P``.
        rates_hz: publish-rate limit per stream [Hz] (0: every update).
        telemetry_qos: QoS of telemetry (commands and acks are always 1).
        capacity: telemetry messages buffered per topic while the broker is unreachable.
        tunnel: publish raw frames and accept frames to send (``P/<sysid>/mavlink/…``).
        system_id: the bridge's own MAVLink system id (a ground station's).
        component_id: its component id.
        command_max_age_s: a command whose ``ts_ms`` is further than this from the wall clock is stale [s].
    """

    prefix: str = "mavlink"
    rates_hz: dict[str, float] = field(default_factory=lambda: dict(DEFAULT_RATES_HZ))
    telemetry_qos: int = 1
    capacity: int = 200
    tunnel: bool = False
    system_id: int = 250
    component_id: int = m2.MAV_COMP_ID_MISSIONPLANNER
    command_max_age_s: float = 5.0


@dataclass(slots=True)
class _Vehicle:
    view: VehicleView
    address: Address
    component_id: int
    online: bool = True
    limiters: dict[str, RateLimiter] = field(default_factory=dict)


@dataclass(slots=True)
class CoreCounters:
    """Counters of the bridge (besides the outbox's), published in ``P/bridge/status``."""

    mavlink_messages: int = 0
    commands: dict[str, int] = field(default_factory=dict)
    tunnel_from_vehicle: int = 0
    tunnel_to_vehicle: int = 0
    tunnel_rejected: int = 0
    reconnects: int = 0
    connected: bool = False


class BridgeCore:
    """The fleet, its topics and its commands (see the module docstring)."""

    def __init__(self, config: CoreConfig, send: Send, default_target: Address | None = None) -> None:
        """``send(frame, address)`` puts bytes on the MAVLink link; ``default_target`` is udpout's peer."""
        self.config = config
        self.outbox = Outbox(config.capacity)
        self.counters = CoreCounters()
        self.codec = MavlinkCodec(config.system_id, config.component_id)
        self.tracker = CommandTracker()
        self._send = send
        self._default_target = default_target
        self._vehicles: dict[int, _Vehicle] = {}
        self._seq: dict[str, int] = {}
        self._next_heartbeat_s = 0.0
        self._next_status_s = 0.0
        p = config.prefix
        self.status_topic = f"{p}/bridge/status"
        self.subscriptions: tuple[tuple[str, int], ...] = (
            (f"{p}/+/command/+", 1),
            *(((f"{p}/+/mavlink/to_vehicle", 1),) if config.tunnel else ()),
        )

    # ---- MAVLink side -------------------------------------------------------------------------------

    def on_datagram(self, data: bytes, addr: Address, now_s: float) -> None:
        """One UDP datagram from ``addr`` at monotonic ``now_s`` [s].

        Only the message types some stream or command needs are decoded (a vehicle sends about three
        times as many others); the tunnel forwards every frame without decoding it.
        """
        frames = self.codec.frames(data)
        if frames is None:  # not a clean run of MAVLink 2 frames: the general parser counts what is wrong
            for msg in self.codec.decode_datagram(data):
                self.counters.mavlink_messages += 1
                self._on_message(msg, addr, now_s)
            return
        tunnel = self.config.tunnel
        for mid, frame in frames:
            self.counters.mavlink_messages += 1
            if mid in _WANTED:
                msg = self.codec.decode_frame(frame)
                if msg is None:
                    continue  # bad CRC or signature: counted, and not forwarded either
                self._on_message(msg, addr, now_s)
            if tunnel:
                self._tunnel_out(frame)

    def _tunnel_out(self, frame: bytes) -> None:
        sysid = frame[5]
        if sysid in self._vehicles:
            self.counters.tunnel_from_vehicle += 1
            topic = f"{self.config.prefix}/{sysid}/mavlink/from_vehicle"
            self.outbox.put(Message(topic, frame, 0, stream="mavlink"))

    def _on_message(self, msg: MAVLinkMessage, addr: Address, now_s: float) -> None:
        sysid = msg.get_srcSystem()
        vehicle = self._vehicles.get(sysid)
        mid = msg.get_msgId()
        if vehicle is None:
            if (
                mid != m2.MAVLINK_MSG_ID_HEARTBEAT
                or not self._is_vehicle(msg)
                or sysid == self.codec.system_id
            ):
                return
            if len(self._vehicles) >= _MAX_VEHICLES:
                return
            vehicle = self._vehicles[sysid] = _Vehicle(VehicleView(sysid), addr, msg.get_srcComponent())
            vehicle.limiters = {s: RateLimiter(self.config.rates_hz.get(s, 0.0)) for s in STREAMS}
            log.info("vehicle %d seen at %s:%d", sysid, *addr)
            self._vehicle_status(vehicle)
            self._manifest()
        if mid == m2.MAVLINK_MSG_ID_HEARTBEAT:
            if msg.get_srcComponent() != vehicle.component_id:
                return  # a camera's or gimbal's heartbeat says nothing about the flight controller
            vehicle.address = addr
            if not vehicle.online:
                vehicle.online = True
                self._vehicle_status(vehicle)
                self._manifest()
        elif mid == m2.MAVLINK_MSG_ID_COMMAND_ACK:
            if msg.target_system in (0, self.codec.system_id):
                log.debug("COMMAND_ACK from %d: command %d result %d", sysid, msg.command, msg.result)
                outcome = self.tracker.on_ack(sysid, msg.command, msg.result, now_s)
                if outcome is not None:
                    self._ack(outcome)
            return
        if mid == m2.MAVLINK_MSG_ID_STATUSTEXT and len(vehicle.view.statustexts) >= _MAX_STATUSTEXTS:
            vehicle.view.statustexts.pop(0)
            self.outbox.counters.dropped["statustext"] = self.outbox.counters.dropped.get("statustext", 0) + 1
        for stream in vehicle.view.update(msg, now_s):
            if vehicle.limiters[stream].offer(now_s):
                self._publish_stream(vehicle, stream)

    @staticmethod
    def _is_vehicle(msg: MAVLinkMessage) -> bool:
        return bool(msg.type != m2.MAV_TYPE_GCS and msg.autopilot != m2.MAV_AUTOPILOT_INVALID)

    def _next_seq(self, topic: str) -> int:
        seq = self._seq.get(topic, 0)
        self._seq[topic] = seq + 1
        return seq

    def _publish_stream(self, vehicle: _Vehicle, stream: str) -> None:
        topic = telemetry_topic(self.config.prefix, vehicle.view.sysid, stream)
        payload = vehicle.view.payload(stream, self._seq.get(topic, 0))
        if payload is None:
            return
        self._next_seq(topic)
        self.outbox.put(Message(topic, _json(payload), self.config.telemetry_qos, stream=stream))

    # ---- MQTT side ----------------------------------------------------------------------------------

    def on_mqtt(self, topic: str, payload: bytes, retained: bool, now_s: float, wall_ms: int) -> None:
        """One message from a subscription (a command or, with the tunnel, frames to send)."""
        parts = topic.split("/")
        prefix_len = len(self.config.prefix.split("/"))
        rest = parts[prefix_len:]
        if len(rest) != 3 or not rest[0].isdigit():
            return
        sysid = int(rest[0])
        if rest[1] == "command":
            self._command(sysid, rest[2], payload, retained, now_s, wall_ms)
        elif rest[1:] == ["mavlink", "to_vehicle"] and self.config.tunnel:
            self._tunnel_in(sysid, payload)

    def _tunnel_in(self, sysid: int, payload: bytes) -> None:
        vehicle = self._vehicles.get(sysid)
        if vehicle is None or self.codec.frames(payload) is None:
            self.counters.tunnel_rejected += 1
            return
        self.counters.tunnel_to_vehicle += 1
        self._send(payload, vehicle.address)  # unchanged: the remote ground station owns its sequence

    def _command(
        self, sysid: int, name: str, payload: bytes, retained: bool, now_s: float, wall_ms: int
    ) -> None:
        vehicle = self._vehicles.get(sysid)
        ground = None
        if vehicle is not None and "position" in vehicle.view.values:
            pos = vehicle.view.values["position"]
            ground = pos["alt_amsl_m"] - pos["rel_alt_m"]
        try:
            parsed = parse_command(name, payload, ground)
        except CommandError as e:
            self._ack(Outcome(sysid, request_id_of(payload), name, PARSE_ERROR, 0.0, str(e)))
            return
        why = staleness(payload, retained, wall_ms, self.config.command_max_age_s)
        if why is not None:
            self._ack(Outcome(sysid, parsed.request_id, name, STALE, 0.0, why))
            return
        if vehicle is None or not vehicle.online:
            self._ack(
                Outcome(sysid, parsed.request_id, name, NO_VEHICLE, 0.0, f"no heartbeat from system {sysid}")
            )
            return
        started = self.tracker.submit(sysid, parsed, now_s)
        if isinstance(started, Outcome):
            self._ack(started)
        else:
            self._send_command(started)

    def _send_command(self, p: Pending) -> None:
        vehicle = self._vehicles.get(p.sysid)
        if vehicle is None:
            return
        c = p.parsed.mav
        mav = self.codec.mav
        if c.as_int:
            msg = mav.command_int_encode(
                p.sysid,
                vehicle.component_id,
                c.frame,
                c.command,
                0,
                0,
                *c.params[:4],
                int(c.params[4]),
                int(c.params[5]),
                c.params[6],
            )
        else:
            msg = mav.command_long_encode(p.sysid, vehicle.component_id, c.command, p.confirmation, *c.params)
        log.debug("command %d to %d (confirmation %d)", c.command, p.sysid, p.confirmation)
        self._send(self.codec.encode(msg), vehicle.address)

    def _ack(self, outcome: Outcome) -> None:
        self.counters.commands[outcome.result] = self.counters.commands.get(outcome.result, 0) + 1
        topic = f"{self.config.prefix}/{outcome.sysid}/command_ack"
        self.outbox.put_ack(Message(topic, _json(outcome.payload()), 1, stream="ack"))

    # ---- time -----------------------------------------------------------------------------------------

    def tick(self, now_s: float, wall_ms: int) -> None:
        """Periodic work: pending rate-limited updates, retries and timeouts, offline vehicles, our
        HEARTBEAT and the bridge status."""
        for vehicle in self._vehicles.values():
            for stream, limiter in vehicle.limiters.items():
                if limiter.due(now_s):
                    self._publish_stream(vehicle, stream)
            last = vehicle.view.last_heartbeat_s
            if vehicle.online and last is not None and now_s - last > OFFLINE_AFTER_S:
                vehicle.online = False
                log.warning(
                    "vehicle %d offline: no heartbeat for %.0f s", vehicle.view.sysid, OFFLINE_AFTER_S
                )
                self._vehicle_status(vehicle)
                self._manifest()
        resend, expired = self.tracker.poll(now_s)
        for p in resend:
            self._send_command(p)
        for outcome in expired:
            self._ack(outcome)
        if now_s >= self._next_heartbeat_s:
            self._next_heartbeat_s = now_s + HEARTBEAT_PERIOD_S
            hb = self.codec.encode(
                self.codec.mav.heartbeat_encode(
                    m2.MAV_TYPE_GCS, m2.MAV_AUTOPILOT_INVALID, 0, 0, m2.MAV_STATE_ACTIVE
                )
            )
            targets = {v.address for v in self._vehicles.values()}
            if self._default_target is not None:
                targets.add(self._default_target)
            for addr in targets:
                self._send(hb, addr)
        if now_s >= self._next_status_s:
            self._next_status_s = now_s + STATUS_PERIOD_S
            self.bridge_status(wall_ms)

    # ---- retained state -------------------------------------------------------------------------------

    def status_payload(self, status: str, wall_ms: int) -> dict[str, Any]:
        """``P/bridge/status``: online/offline and every counter."""
        oc = self.outbox.counters
        c = self.counters
        return {
            "status": status,
            "version": __version__,
            "time_unix_ms": wall_ms,
            "seq": self._next_seq(self.status_topic),
            "connected": c.connected,
            "reconnects": c.reconnects,
            "buffered": len(self.outbox),
            "published": oc.published,
            "superseded": oc.superseded,
            "dropped": dict(sorted(oc.dropped.items())),
            "mavlink_messages": c.mavlink_messages,
            "mavlink_bad_frames": self.codec.stats.bad_frames,
            "commands": dict(sorted(c.commands.items())),
            "commands_in_flight": self.tracker.in_flight,
            "tunnel": {
                "from_vehicle": c.tunnel_from_vehicle,
                "to_vehicle": c.tunnel_to_vehicle,
                "rejected": c.tunnel_rejected,
            },
        }

    def bridge_status(self, wall_ms: int) -> None:
        """Queue a fresh ``P/bridge/status`` (retained)."""
        self.outbox.put_state(
            Message(self.status_topic, _json(self.status_payload("online", wall_ms)), 1, True)
        )

    def will_payload(self) -> bytes:
        """The last will: what the broker publishes on ``P/bridge/status`` if the bridge dies."""
        return _json({"status": "offline", "version": __version__})

    def _vehicle_status(self, vehicle: _Vehicle) -> None:
        topic = f"{self.config.prefix}/{vehicle.view.sysid}/status"
        payload = {
            "status": "online" if vehicle.online else "offline",
            "sysid": vehicle.view.sysid,
            "time_boot_ms": vehicle.view.time_boot_ms,
            "seq": self._next_seq(topic),
        }
        self.outbox.put_state(Message(topic, _json(payload), 1, True))

    def manifest(self) -> dict[str, Any]:
        """``P/manifest``: the vehicles seen, their topics, the streams and rates, the bridge's version."""
        p = self.config.prefix
        vehicles = []
        for sysid, v in sorted(self._vehicles.items()):
            topics = {s: telemetry_topic(p, sysid, s) for s in STREAMS}
            vehicles.append(
                {
                    "sysid": sysid,
                    "status": "online" if v.online else "offline",
                    "status_topic": f"{p}/{sysid}/status",
                    "telemetry": topics,
                    "command": f"{p}/{sysid}/command/<name>",
                    "command_ack": f"{p}/{sysid}/command_ack",
                    **(
                        {
                            "mavlink": {
                                "from_vehicle": f"{p}/{sysid}/mavlink/from_vehicle",
                                "to_vehicle": f"{p}/{sysid}/mavlink/to_vehicle",
                            }
                        }
                        if self.config.tunnel
                        else {}
                    ),
                }
            )
        return {
            "bridge_version": __version__,
            "prefix": p,
            "telemetry_qos": self.config.telemetry_qos,
            "rates_hz": {s: self.config.rates_hz.get(s, 0.0) for s in STREAMS},
            "buffer_per_topic": self.config.capacity,
            "vehicles": vehicles,
        }

    def _manifest(self) -> None:
        self.outbox.put_state(Message(f"{self.config.prefix}/manifest", _json(self.manifest()), 1, True))

    def on_connected(self, first: bool, wall_ms: int) -> None:
        """A broker session began: count it, and re-announce the retained state (a restarted broker
        without persistence has forgotten it)."""
        self.counters.connected = True
        if not first:
            self.counters.reconnects += 1
        self.bridge_status(wall_ms)  # supersedes one queued while disconnected
        self._manifest()
        for vehicle in self._vehicles.values():
            self._vehicle_status(vehicle)

    def on_disconnected(self) -> None:
        """The broker session ended."""
        self.counters.connected = False


def _json(obj: dict[str, Any]) -> bytes:
    return json.dumps(obj, separators=(",", ":"), allow_nan=False).encode()
