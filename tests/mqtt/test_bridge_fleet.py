"""Three SITL vehicles (``sitl run --count 3``) watched and flown through ``mavlink-mqtt`` and Mosquitto.

The bridge listens where the fleet's ground links send (an ephemeral port standing in for 14550); the
test is an operator on the broker: it sees every vehicle's telemetry, flies each one by commands
(arm, takeoff, goto, land) and gets every ack back with its id, uses the raw tunnel, sees a guest's ACL
hold, and sees the last will when the bridge is killed. The second test stops the broker for 30 s
under a hovering fleet and checks what the issue promises about the outage.
"""

from __future__ import annotations

import asyncio
import itertools
import math
import signal
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as m2

from autopilot.mavlink.codec import MavlinkCodec
from sitl.supervisor import Child
from tests.mqtt.broker import Mosquitto
from tests.mqtt.operator import Operator, operator
from tests.mqtt.test_bridge import free_udp_port, start_bridge
from tests.sitl.procs import PYTHON, REPO

pytestmark = [pytest.mark.sitl, pytest.mark.slow]

INSTANCE = 10  # ports apart from PX4's defaults (and from other fleet tests); system ids 11, 12, 13
SYSIDS = (INSTANCE + 1, INSTANCE + 2, INSTANCE + 3)
A, B, C = SYSIDS
STREAMS_SEEN = ("position", "velocity", "attitude", "battery", "state", "mission", "health")
M_PER_DEG_LAT = 111_320.0


@contextmanager
def fleet(tmp_path: Path, gcs_port: int) -> Iterator[Child]:
    """``sitl run --count 3`` in real time (plant paced by the wall clock, autopilots on their own wall
    clocks, as in PX4 SITL without lockstep), every ground link sending to ``gcs_port``; Ctrl-C at the end."""
    cmd = [
        PYTHON,
        "-m",
        "sitl.cli",
        "run",
        "--count",
        "3",
        "--speed-factor",
        "1",
        "--instance",
        str(INSTANCE),
        "--log-dir",
        str(tmp_path / "fleet"),
        f"--autopilot-arg=--gcs-remote=127.0.0.1:{gcs_port}",
        "--autopilot-arg=--clock=wall",  # real time on both sides: the loop lateness is real
    ]
    # its own process group, so that a failing test's kill() takes the six vehicle processes with it
    run = Child("sitl run --count 3", cmd, cwd=REPO, new_session=True)
    try:
        yield run
        run.signal(signal.SIGINT)
        assert run.exit_code(60.0) == 0, run.text()[-3000:]
    finally:
        run.kill()


def _bridge(broker: Mosquitto, port: int, *args: str) -> Child:
    bridge = start_bridge(
        f"mqtt://bridge@127.0.0.1:{broker.port}", broker.password("bridge"), *args, udp_port=port
    )
    bridge.wait_line("broker session up", 30.0)
    return bridge


def _horizontal_m(a: dict[str, float], lat: float, lon: float) -> float:
    dn = (a["lat_deg"] - lat) * M_PER_DEG_LAT
    de = (a["lon_deg"] - lon) * M_PER_DEG_LAT * math.cos(math.radians(lat))
    return math.hypot(dn, de)


async def _take_off(op: Operator, sysid: int, alt_m: float) -> None:
    ack = await op.until_accepted(sysid, "arm", 60.0)
    assert ack["result"] == "ACCEPTED", ack
    ack = await op.command(sysid, "takeoff", 60.0, alt_m=alt_m)
    assert ack["result"] == "ACCEPTED", ack
    assert ack["latency_ms"] > 1000.0, ack  # the final answer of a climb comes when the climb ends
    pos = await op.wait_for(
        lambda: (p := op.latest(f"{sysid}/telemetry/position")) and p["rel_alt_m"] > alt_m - 0.5 and p,
        30.0,
        f"vehicle {sysid} at {alt_m} m",
    )
    assert pos["rel_alt_m"] < alt_m + 1.0


async def _land(op: Operator, sysid: int) -> None:
    ack = await op.command(sysid, "land")
    assert ack["result"] == "ACCEPTED", ack
    await op.wait_for(
        lambda: (s := op.latest(f"{sysid}/telemetry/state")) and s["landed"] and not s["armed"],
        60.0,
        f"vehicle {sysid} landed and disarmed",
    )


async def _fly(op: Operator, sysid: int) -> float:
    """Arm, take off to 5 m, go 6 m north, land; returns the distance from the goto target [m]."""
    await _take_off(op, sysid, 5.0)
    here = op.latest(f"{sysid}/telemetry/position")
    assert here is not None
    lat, lon = here["lat_deg"] + 6.0 / M_PER_DEG_LAT, here["lon_deg"]
    ack = await op.command(
        sysid, "goto", lat_deg=lat, lon_deg=lon, alt_amsl_m=here["alt_amsl_m"], yaw_deg=0.0
    )
    assert ack["result"] == "ACCEPTED" and ack["command"] == "goto", ack
    at = await op.wait_for(
        lambda: (p := op.latest(f"{sysid}/telemetry/position")) and _horizontal_m(p, lat, lon) < 0.5 and p,
        40.0,
        f"vehicle {sysid} at its goto target",
    )
    await _land(op, sysid)
    return _horizontal_m(at, lat, lon)


async def test_three_vehicles_telemetry_commands_tunnel_acl_and_last_will(
    mosquitto: Mosquitto, tmp_path: Path
) -> None:
    port = free_udp_port()
    with fleet(tmp_path, port):
        bridge = _bridge(mosquitto, port, "--tunnel")
        try:
            async with operator(mosquitto, ["mavlink/#"]) as op:
                manifest = await op.wait_for(
                    lambda: (m := op.latest("manifest")) and len(m["vehicles"]) == 3 and m,
                    120.0,
                    "3 vehicles",
                )
                assert [v["sysid"] for v in manifest["vehicles"]] == list(SYSIDS)
                assert op.retained["mavlink/manifest"] is True or len(op.history["mavlink/manifest"]) >= 1
                for sysid in SYSIDS:
                    await op.wait_for(
                        lambda s=sysid: all(op.latest(f"{s}/telemetry/{t}") for t in STREAMS_SEEN),
                        30.0,
                        f"every stream of vehicle {sysid}",
                    )
                    status = op.latest(f"{sysid}/status")
                    assert status is not None and status["status"] == "online", status
                pos = op.latest(f"{A}/telemetry/position")
                assert pos is not None and set(pos) == {
                    "time_boot_ms",
                    "seq",
                    "lat_deg",
                    "lon_deg",
                    "alt_amsl_m",
                    "rel_alt_m",
                }
                health = op.latest(f"{B}/telemetry/health")
                assert (
                    health is not None
                    and health["loop_late_p99_us"] is not None
                    and health["sensors_unhealthy"] == []
                )
                seqs = op.seqs(f"{C}/telemetry/attitude")
                assert seqs == list(range(seqs[0], seqs[0] + len(seqs)))  # no gap, no repeat while connected

                # a guest may read statuses but not telemetry (the ACL); the marker proves it was listening
                async with operator(
                    mosquitto, ["mavlink/+/status", f"mavlink/{A}/telemetry/#"], user="guest"
                ) as guest:
                    await guest.wait_for(
                        lambda: all(guest.latest(f"{s}/status") for s in SYSIDS), 10.0, "statuses"
                    )
                    n = len(op.history[f"mavlink/{A}/telemetry/position"])
                    await op.wait_for(
                        lambda: len(op.history[f"mavlink/{A}/telemetry/position"]) > n + 10, 10.0, "pos"
                    )
                    assert not [t for t in guest.history if "/telemetry/" in t]

                # bad, stale and unknown commands get an ack that says why
                ack = await op.command(A, "takeoff", alt_m="high")
                assert ack["result"] == "PARSE_ERROR" and "alt_m" in ack["error"], ack
                await op.client.publish(f"mavlink/{A}/command/arm", b'{"id": "old", "ts_ms": 1000}', qos=1)
                stale = await op.wait_for(lambda: op.acks.get("old"), 10.0, "the stale command's ack")
                assert stale["result"] == "STALE", stale
                assert (await op.command(99, "arm"))["result"] == "NO_VEHICLE"

                # the raw tunnel: frames unchanged (their sequence numbers count up), and a request through it
                raw = op.history[f"mavlink/{B}/mavlink/from_vehicle"]
                assert len(raw) > 50
                codec = MavlinkCodec(200, 190)
                await op.client.publish(
                    f"mavlink/{B}/mavlink/to_vehicle",
                    codec.encode(
                        codec.mav.command_long_encode(
                            B,
                            1,
                            m2.MAV_CMD_REQUEST_MESSAGE,
                            0,
                            m2.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
                            0,
                            0,
                            0,
                            0,
                            0,
                            0,
                        )
                    ),
                    qos=1,
                )

                def tunnel_ack() -> bool:
                    frames = [f["raw"] for f in op.history[f"mavlink/{B}/mavlink/from_vehicle"] if "raw" in f]
                    msgs = [m for f in frames for m in MavlinkCodec(201, 1).decode_datagram(f)]
                    return any(m.get_type() == "COMMAND_ACK" and m.target_system == 200 for m in msgs)

                await op.wait_for(tunnel_ack, 10.0, "the vehicle's answer to a frame sent through the tunnel")
                frames = [f["raw"] for f in op.history[f"mavlink/{B}/mavlink/from_vehicle"] if "raw" in f][
                    -40:
                ]
                seq = [f[4] for f in frames]
                assert sum((b - a) % 256 == 1 for a, b in itertools.pairwise(seq)) >= 30, seq

                # commands fly all three at once
                misses = await asyncio.gather(*(_fly(op, s) for s in SYSIDS))
                assert max(misses) < 0.5, misses
                done = [
                    a
                    for a in op.acks.values()
                    if a["command"] in ("arm", "takeoff", "goto", "land") and a["result"] == "ACCEPTED"
                ]
                assert len(done) >= 12, done

                # the last will: a killed bridge says offline through the broker
                bridge.signal(signal.SIGKILL)
                await op.wait_for(lambda: op.latest("bridge/status")["status"] == "offline", 15.0, "the will")  # type: ignore[index]
        finally:
            bridge.kill()


OUTAGE_S = 30.0
BUFFER = 40  # per topic: position at 5 Hz overflows it in 8 s of the outage, health at 1 Hz does not


async def test_broker_outage_of_30_s_is_survived_with_exact_drop_counts(
    mosquitto: Mosquitto, tmp_path: Path
) -> None:
    port = free_udp_port()
    topics = [
        "mavlink/+/telemetry/position",
        "mavlink/+/telemetry/health",
        "mavlink/+/telemetry/state",
        "mavlink/bridge/status",
        "mavlink/+/command_ack",
    ]
    with fleet(tmp_path, port):
        bridge = _bridge(mosquitto, port, "--buffer", str(BUFFER))
        try:
            # a persistent session (clean_session False): the broker keeps queueing for it across its restart
            async with operator(mosquitto, topics, identifier="outage-op", clean_session=False) as op:
                await op.wait_for(
                    lambda: all(op.latest(f"{s}/telemetry/state") for s in SYSIDS), 120.0, "3 vehicles"
                )
                await asyncio.gather(*(_take_off(op, s, 4.0) for s in SYSIDS))
                await op.wait_for(
                    lambda: all(
                        op.latest(f"{s}/telemetry/state")["mode"] == "AUTO.LOITER"  # type: ignore[index]
                        for s in SYSIDS
                    ),
                    10.0,
                    "all three holding",
                )
                before = {s: op.latest(f"{s}/telemetry/health") for s in SYSIDS}
                t0_ms = {s: op.latest(f"{s}/telemetry/state")["time_boot_ms"] for s in SYSIDS}  # type: ignore[index]
            # after the session has closed: a message taken in between the snapshot and the disconnect
            # would otherwise be missing from both sessions' timelines (a hole no drop caused)
            history = {t: list(h) for t, h in op.history.items()}
            mosquitto.stop()
            # the stimulus: 30 s without a broker, the bridge buffering (its process must live through it)
            loop = asyncio.get_running_loop()
            deadline = loop.time() + OUTAGE_S
            while loop.time() < deadline:
                assert bridge.returncode is None, bridge.text()[-2000:]
                await asyncio.sleep(0.5)
            mosquitto.start()
            async with operator(mosquitto, topics, identifier="outage-op", clean_session=False) as op2:
                for t, h in history.items():
                    op2.history[t] = h + op2.history.get(t, [])  # one timeline across both sessions
                last = {s: op2.seqs(f"{s}/telemetry/position")[-1] for s in SYSIDS}
                await op2.wait_for(
                    lambda: all(op2.seqs(f"{s}/telemetry/position")[-1] > last[s] + 20 for s in SYSIDS),
                    60.0,
                    "live positions after the reconnection",
                )
                status = await op2.wait_for(
                    lambda: (
                        (b := op2.latest("bridge/status"))
                        and b["reconnects"] == 1
                        and b["buffered"] < 10
                        and b
                    ),
                    30.0,
                    "a bridge status after the flush",
                )
                gaps = 0
                for s in SYSIDS:
                    seqs = sorted(set(op2.seqs(f"{s}/telemetry/position")))
                    missing = [n for n in range(seqs[0], seqs[-1] + 1) if n not in set(seqs)]
                    # one contiguous hole, where the buffer overflowed; everything after it arrived
                    assert missing == list(range(missing[0], missing[0] + len(missing))), (s, missing)
                    assert len(missing) > OUTAGE_S * 5 - BUFFER - 20, (s, len(missing))
                    gaps += len(missing)
                    health = sorted(set(op2.seqs(f"{s}/telemetry/health")))
                    assert health == list(range(health[0], health[-1] + 1)), (s, "health has a gap")
                    states = [
                        p
                        for p in op2.history[f"mavlink/{s}/telemetry/state"]
                        if p["time_boot_ms"] >= t0_ms[s]
                    ]
                    assert len(states) > 40 and {p["mode"] for p in states} == {"AUTO.LOITER"}, states[-3:]
                    assert all(p["armed"] and p["in_air"] for p in states)  # hovering throughout: no failsafe
                    after = op2.latest(f"{s}/telemetry/health")
                    assert after is not None and before[s] is not None
                    # E6: the outage does not show in the controller's loop (cumulative p99, +1 ms at most)
                    assert after["loop_late_p99_us"] - before[s]["loop_late_p99_us"] <= 1000.0, (
                        before[s],
                        after,
                    )
                p99 = {
                    s: (
                        before[s]["loop_late_p99_us"],
                        op2.latest(f"{s}/telemetry/health")["loop_late_p99_us"],
                    )  # type: ignore[index]
                    for s in SYSIDS
                }
                print(
                    f"outage {OUTAGE_S:.0f} s: position holes {gaps}, counters {status['dropped']}, "
                    f"reconnects {status['reconnects']}, loop p99 before/after [µs] {p99}"
                )
                assert status["dropped"].get("position") == gaps, (status, gaps)
                assert status["dropped"].get("health", 0) == 0
                await asyncio.gather(*(_land(op2, s) for s in SYSIDS))
        finally:
            bridge.kill()
