"""The sans-I/O codec: round trips, and malformed or truncated datagrams dropped and counted."""

from __future__ import annotations

import random

from pymavlink.dialects.v20 import common as mavlink2

from autopilot.mavlink.codec import MavlinkCodec


def heartbeat(codec: MavlinkCodec) -> bytes:
    msg = codec.mav.heartbeat_encode(
        mavlink2.MAV_TYPE_QUADROTOR, mavlink2.MAV_AUTOPILOT_PX4, 0, 0, mavlink2.MAV_STATE_STANDBY
    )
    return codec.encode(msg)


def test_round_trip_and_sequence_numbers() -> None:
    tx, rx = MavlinkCodec(1, 1), MavlinkCodec(255, 190)
    frames = [heartbeat(tx) for _ in range(3)]
    msgs = [m for f in frames for m in rx.decode_datagram(f)]
    assert [m.get_type() for m in msgs] == ["HEARTBEAT"] * 3
    assert [m.get_seq() for m in msgs] == [0, 1, 2]
    assert msgs[0].get_srcSystem() == 1
    assert frames[0][0] == 0xFD  # MAVLink 2
    assert rx.stats.messages_in == 3
    assert rx.stats.bad_datagrams == 0


def test_several_messages_in_one_datagram() -> None:
    tx, rx = MavlinkCodec(1, 1), MavlinkCodec(2, 1)
    assert len(rx.decode_datagram(heartbeat(tx) + heartbeat(tx))) == 2


def test_truncated_datagram_does_not_swallow_the_next() -> None:
    tx, rx = MavlinkCodec(1, 1), MavlinkCodec(2, 1)
    frame = heartbeat(tx)
    assert rx.decode_datagram(frame[:-5]) == []
    assert rx.stats.bad_datagrams == 1
    assert [m.get_type() for m in rx.decode_datagram(heartbeat(tx))] == ["HEARTBEAT"]


def test_corrupted_crc_and_garbage_are_counted() -> None:
    tx, rx = MavlinkCodec(1, 1), MavlinkCodec(2, 1)
    frame = bytearray(heartbeat(tx))
    frame[-1] ^= 0xFF
    assert rx.decode_datagram(bytes(frame)) == []
    assert rx.decode_datagram(b"\x00\x01garbage") == []
    assert rx.stats.bad_datagrams == 2
    assert rx.stats.bad_frames >= 2


def test_seeded_fuzz_never_raises_and_valid_frames_survive() -> None:
    rng = random.Random(1234)
    tx, rx = MavlinkCodec(1, 1), MavlinkCodec(2, 1)
    good = heartbeat(tx)
    for _ in range(2000):
        kind = rng.randrange(4)
        if kind == 0:
            data = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 300)))
        elif kind == 1:
            data = good[: rng.randrange(len(good))]
        elif kind == 2:
            mutated = bytearray(good)
            mutated[rng.randrange(len(mutated))] = rng.randrange(256)
            data = bytes(mutated)
        else:
            data = bytes([0xFD]) + bytes(rng.randrange(256) for _ in range(rng.randrange(300)))
        rx.decode_datagram(data)
        assert [m.get_type() for m in rx.decode_datagram(good)] == ["HEARTBEAT"]
