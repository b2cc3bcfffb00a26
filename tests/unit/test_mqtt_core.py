"""The bridge's pure parts: URLs, stream payloads, rate limits, the outbox, commands and the core.

The core is driven with real MAVLink frames built by pymavlink's codec (as a vehicle sends them) and
times given as arguments; what it would publish is read from its outbox.
"""

from __future__ import annotations

import json
import math

import pytest
from pymavlink.dialects.v20 import common as m2

from autopilot.mavlink.codec import MavlinkCodec
from autopilot.mavlink.px4_modes import custom_mode
from autopilot.mqtt.commands import (
    ACK_TIMEOUT_S,
    RETRIES,
    CommandError,
    CommandTracker,
    Outcome,
    Pending,
    parse_command,
    staleness,
)
from autopilot.mqtt.core import OFFLINE_AFTER_S, BridgeCore, CoreConfig
from autopilot.mqtt.outbox import Message, Outbox
from autopilot.mqtt.schema import RateLimiter
from autopilot.mqtt.urls import UrlError, parse_broker_url, parse_mavlink_url
from autopilot.nav.types import FlightMode

VEHICLE = ("127.0.0.1", 18570)


def test_mavlink_urls() -> None:
    assert parse_mavlink_url("udpin://0.0.0.0:14550") == parse_mavlink_url("udp://:14550")
    out = parse_mavlink_url("udpout://127.0.0.1:14580")
    assert (out.mode, out.host, out.port) == ("udpout", "127.0.0.1", 14580)
    for bad, why in (
        ("tcp://1.2.3.4:5760", "not udpin or udpout"),
        ("udpin://0.0.0.0", "port is required"),
        ("udpout://:14580", "needs a host"),
        ("udpin://0.0.0.0:70000", "out of range"),
        ("14550", "expected udpin"),
    ):
        with pytest.raises(UrlError, match=why):
            parse_mavlink_url(bad)


def test_broker_urls_and_password_from_the_environment() -> None:
    b = parse_broker_url("mqtts://op:s%40cret@broker.example:8884")
    assert (b.tls, b.host, b.port, b.username, b.password) == (True, "broker.example", 8884, "op", "s@cret")
    assert "s@cret" not in b.redacted() and "cret" not in b.redacted()
    assert parse_broker_url("mqtt://localhost").port == 1883
    assert parse_broker_url("mqtts://localhost").port == 8883
    env = parse_broker_url("mqtt://op@h:1", env={"PW": "x1"}, password_env="PW")
    assert env.password == "x1"
    with pytest.raises(UrlError) as e:
        parse_broker_url("http://op:hunter2@h:1")
    assert "hunter2" not in str(e.value)
    with pytest.raises(UrlError, match="path"):
        parse_broker_url("mqtt://h:1/topic")


def test_rate_limiter_publishes_at_most_at_its_rate_and_never_loses_the_last_update() -> None:
    lim = RateLimiter(5.0)
    assert lim.offer(0.0)
    assert not lim.offer(0.05) and not lim.due(0.1)
    assert lim.due(0.2) and not lim.due(0.3)  # the pending update went out once, at the interval
    assert RateLimiter(0.0).offer(0.0) and RateLimiter(0.0).offer(0.0)


def test_outbox_drops_oldest_per_topic_counts_it_and_never_drops_acks() -> None:
    box = Outbox(3)
    for i in range(5):
        box.put(Message("p/1/telemetry/position", str(i).encode(), 1, stream="position"))
    box.put(Message("p/1/telemetry/attitude", b"a", 1, stream="attitude"))
    for i in range(500):
        box.put_ack(Message("p/1/command_ack", str(i).encode(), 1, stream="ack"))
    box.put_state(Message("p/1/status", b"old", 1, True))
    box.put_state(Message("p/1/status", b"new", 1, True))
    assert box.counters.dropped == {"position": 2}
    assert box.counters.superseded == 1
    out = []
    while (m := box.take()) is not None:
        out.append((m.topic, m.payload))
        box.done(m)
    acks = [p for t, p in out if t.endswith("command_ack")]
    assert acks == [str(i).encode() for i in range(500)]
    assert out[500] == ("p/1/status", b"new")
    assert [p for t, p in out if t.endswith("position")] == [b"2", b"3", b"4"]
    assert len(box) == 0


def test_outbox_in_flight_and_requeued_messages_are_never_dropped_so_the_count_stays_exact() -> None:
    box = Outbox(2)
    box.put(Message("t", b"0", 1, stream="s"))
    box.put(Message("t", b"1", 1, stream="s"))
    head = box.take()  # handed to the client; the connection then hangs
    for i in range(2, 6):
        box.put(Message("t", str(i).encode(), 1, stream="s"))
    assert head is not None and box.counters.dropped == {"s": 3}  # 1, 2, 3; 4 and 5 kept
    box.requeue()  # the session broke: "0" may or may not have reached the broker
    for i in range(6, 9):
        box.put(Message("t", str(i).encode(), 1, stream="s"))
    rest = []
    while (m := box.take()) is not None:
        rest.append(m.payload)
        box.done(m)
    assert rest == [b"0", b"7", b"8"]  # "0" pinned, beside the two newest (the capacity)
    assert box.counters.dropped == {"s": 6}  # exactly 1..6: what no consumer will see
    assert box.counters.published == 3


def test_commands_parse_with_reasons() -> None:
    arm = parse_command("arm", b'{"id": "a1"}', None)
    assert (arm.request_id, arm.mav.command, arm.mav.params[0]) == (
        "a1",
        m2.MAV_CMD_COMPONENT_ARM_DISARM,
        1.0,
    )
    takeoff = parse_command("takeoff", b'{"id": "t", "alt_m": 5}', 488.0)
    assert takeoff.mav.command == m2.MAV_CMD_NAV_TAKEOFF and takeoff.mav.params[6] == 493.0
    goto = parse_command(
        "goto", b'{"id":"g","lat_deg":47.4,"lon_deg":8.5,"alt_amsl_m":500,"yaw_deg":90}', None
    )
    assert goto.mav.as_int and goto.mav.params[4] == 474000000 and goto.mav.params[5] == 85000000
    assert math.isclose(goto.mav.params[3], math.pi / 2)
    mode = parse_command("set_mode", b'{"id":"m","mode":"AUTO.RTL"}', None)
    assert mode.mav.params[1:3] == (4, 5)
    for name, payload, why in (
        ("arm", b"not json", "not UTF-8 JSON"),
        ("arm", b"[1]", "JSON object"),
        ("arm", b"{}", "'id'"),
        ("takeoff", b'{"id":"t"}', "'alt_m' is required"),
        ("takeoff", b'{"id":"t","alt_m":5}', "home altitude is not known"),
        ("takeoff", b'{"id":"t","alt_m":"high"}', "finite number"),
        ("goto", b'{"id":"g","lat_deg":91,"lon_deg":0,"alt_amsl_m":1}', "outside"),
        ("set_mode", b'{"id":"m","mode":"SPORT"}', "'mode' must be one of"),
        ("flip", b'{"id":"f"}', "unknown command"),
    ):
        with pytest.raises(CommandError, match=why):
            parse_command(name, payload, None)


def test_stale_commands() -> None:
    now_ms = 1_800_000_000_000
    assert staleness(b'{"id":"a"}', False, now_ms, 5.0) is None
    assert staleness(b'{"id":"a","ts_ms":%d}' % (now_ms - 1000), False, now_ms, 5.0) is None
    assert "stale" in (staleness(b'{"id":"a","ts_ms":%d}' % (now_ms - 30_000), False, now_ms, 5.0) or "")
    assert "retained" in (staleness(b'{"id":"a"}', True, now_ms, 5.0) or "")


def test_tracker_retries_like_mavsdk_then_times_out_and_in_progress_keeps_it_alive() -> None:
    t = CommandTracker()
    cmd = parse_command("land", b'{"id":"l"}', None)
    p = t.submit(1, cmd, 10.0)
    assert isinstance(p, Pending)
    dup = t.submit(1, cmd, 10.1)
    assert isinstance(dup, Outcome) and dup.result == "DUPLICATE"
    busy = t.submit(1, parse_command("land", b'{"id":"l2"}', None), 10.1)
    assert isinstance(busy, Outcome) and busy.result == "BUSY"
    sent = [p.confirmation]
    now = 10.0
    expired: list[Outcome] = []
    while not expired:
        now += 0.05
        resend, expired = t.poll(now)
        sent += [r.confirmation for r in resend]
    assert sent == list(range(RETRIES + 1))
    assert expired[0].result == "TIMEOUT" and expired[0].latency_ms == pytest.approx(
        (RETRIES + 1) * ACK_TIMEOUT_S * 1000, abs=60
    )
    p2 = t.submit(1, parse_command("takeoff", b'{"id":"t","alt_m":3}', 0.0), 20.0)
    assert isinstance(p2, Pending)
    for k in range(10):  # progress every 0.5 s for 5 s: no retransmission, no timeout
        assert t.on_ack(1, m2.MAV_CMD_NAV_TAKEOFF, m2.MAV_RESULT_IN_PROGRESS, 20.0 + 0.5 * k) is None
        assert t.poll(20.0 + 0.5 * k + 0.4) == ([], [])
    done = t.on_ack(1, m2.MAV_CMD_NAV_TAKEOFF, m2.MAV_RESULT_ACCEPTED, 25.0)
    assert done is not None and done.result == "ACCEPTED" and done.latency_ms == pytest.approx(5000.0)


class _Vehicle:
    def __init__(self, sysid: int = 1) -> None:
        self.codec = MavlinkCodec(sysid, 1)

    def heartbeat(self, armed: bool = False, mode: FlightMode = FlightMode.AUTO_LOITER) -> bytes:
        base = m2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (m2.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)
        return self.codec.encode(
            self.codec.mav.heartbeat_encode(
                m2.MAV_TYPE_QUADROTOR, m2.MAV_AUTOPILOT_PX4, base, custom_mode(mode), m2.MAV_STATE_STANDBY
            )
        )

    def position(self, t_ms: int, rel_alt_m: float = 0.0) -> bytes:
        return self.codec.encode(
            self.codec.mav.global_position_int_encode(
                t_ms,
                473977420,
                85455940,
                round((488.0 + rel_alt_m) * 1000),
                round(rel_alt_m * 1000),
                120,
                -30,
                -50,
                0,
            )
        )

    def ack(self, command: int, result: int) -> bytes:
        return self.codec.encode(self.codec.mav.command_ack_encode(command, result, 0, 0, 250, 190))


def _drain(core: BridgeCore) -> list[tuple[str, dict[str, object]]]:
    out = []
    while (m := core.outbox.take()) is not None:
        out.append((m.topic, json.loads(m.payload)))
        core.outbox.done(m)
    return out


def test_core_publishes_status_manifest_and_rate_limited_telemetry_with_seq() -> None:
    sent: list[tuple[bytes, tuple[str, int]]] = []
    core = BridgeCore(CoreConfig(prefix="p"), lambda b, a: sent.append((b, a)))
    v = _Vehicle(3)
    core.on_datagram(v.heartbeat(armed=True, mode=FlightMode.AUTO_MISSION), VEHICLE, 0.0)
    for k in range(50):  # 50 Hz for 1 s
        core.on_datagram(v.position(1000 + 20 * k, 2.5), VEHICLE, k * 0.02)
        core.tick(k * 0.02, 0)
    out = _drain(core)
    topics = [t for t, _ in out]
    assert "p/3/status" in topics and "p/manifest" in topics and "p/bridge/status" in topics
    status = next(p for t, p in out if t == "p/3/status")
    assert status["status"] == "online"
    manifest = next(p for t, p in out if t == "p/manifest")
    assert manifest["vehicles"][0]["telemetry"]["position"] == "p/3/telemetry/position"  # type: ignore[index]
    pos = [p for t, p in out if t == "p/3/telemetry/position"]
    assert 5 <= len(pos) <= 6  # 5 Hz default over 1 s
    assert [p["seq"] for p in pos] == list(range(len(pos)))
    assert pos[0] == {
        "time_boot_ms": 1000,
        "seq": 0,
        "lat_deg": 47.397742,
        "lon_deg": 8.545594,
        "alt_amsl_m": 490.5,
        "rel_alt_m": 2.5,
    }
    vel = next(p for t, p in out if t == "p/3/telemetry/velocity")
    assert (vel["north_m_s"], vel["east_m_s"], vel["down_m_s"]) == (1.2, -0.3, -0.5)
    state = next(p for t, p in out if t == "p/3/telemetry/state")
    assert state["armed"] is True and state["mode"] == "AUTO.MISSION"
    # the bridge says it is a ground station, to the vehicle's address
    hb = [MavlinkCodec(1, 1).decode_datagram(b)[0] for b, a in sent if a == VEHICLE]
    assert hb and hb[0].get_type() == "HEARTBEAT" and hb[0].type == m2.MAV_TYPE_GCS
    # heartbeats stop: offline after 3 s
    core.tick(0.02 * 49 + OFFLINE_AFTER_S + 0.1, 0)
    assert next(p for t, p in _drain(core) if t == "p/3/status")["status"] == "offline"


def test_core_commands_go_out_and_acks_come_back_with_the_request_id() -> None:
    sent: list[bytes] = []
    core = BridgeCore(CoreConfig(prefix="p"), lambda b, a: sent.append(b))
    v = _Vehicle(1)
    core.on_datagram(v.heartbeat(), VEHICLE, 0.0)
    core.on_datagram(v.position(500), VEHICLE, 0.0)
    _drain(core)
    core.on_mqtt("p/1/command/takeoff", b'{"id":"tk","alt_m":5}', False, 1.0, 0)
    cmd = [m for b in sent for m in MavlinkCodec(1, 1).decode_datagram(b) if m.get_type() == "COMMAND_LONG"]
    assert cmd and cmd[0].command == m2.MAV_CMD_NAV_TAKEOFF and cmd[0].param7 == 493.0
    assert cmd[0].target_system == 1
    core.on_datagram(v.ack(m2.MAV_CMD_NAV_TAKEOFF, m2.MAV_RESULT_IN_PROGRESS), VEHICLE, 1.1)
    core.on_datagram(v.ack(m2.MAV_CMD_NAV_TAKEOFF, m2.MAV_RESULT_ACCEPTED), VEHICLE, 4.0)
    core.on_mqtt("p/1/command/arm", b"{bad", False, 4.0, 0)
    core.on_mqtt("p/7/command/arm", b'{"id":"x"}', False, 4.0, 0)
    core.on_mqtt("p/1/command/land", b'{"id":"old","ts_ms":1000}', False, 4.0, 60_000)
    acks = [p for t, p in _drain(core) if t.endswith("command_ack")]
    assert acks[0] == {"id": "tk", "command": "takeoff", "result": "ACCEPTED", "latency_ms": 3000.0}
    assert acks[1]["result"] == "PARSE_ERROR" and "JSON" in str(acks[1]["error"])
    assert acks[2]["result"] == "NO_VEHICLE"
    assert acks[3]["result"] == "STALE" and acks[3]["id"] == "old"


def test_outbox_requeue_keeps_acks_in_order_and_lets_a_newer_state_supersede() -> None:
    box = Outbox(10)
    box.put_ack(Message("a", b"1", 1, stream="ack"))
    box.put_ack(Message("a", b"2", 1, stream="ack"))
    box.put_state(Message("s", b"old", 1, True))
    taken = [box.take(), box.take(), box.take()]
    assert [m.payload for m in taken if m] == [b"1", b"2", b"old"]
    box.put_state(Message("s", b"new", 1, True))  # the state changed while "old" was unconfirmed
    box.requeue()
    again = []
    while (m := box.take()) is not None:
        again.append(m.payload)
        box.done(m)
    assert again == [b"1", b"2", b"new"]
    assert len(box) == 0 and box.counters.superseded == 1
