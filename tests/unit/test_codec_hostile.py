"""Structured mutations of every handled message, seeded and bounded (matrix A2, A3): each mutated
frame is refused, counted once by its kind, and never decoded into a message to dispatch.

A run of ``SEEDS`` seeds here; ``python tools/fuzz_mavlink.py`` runs the full 1000 seeds and random
datagrams against a real vehicle.
"""

from __future__ import annotations

import random
import struct

import pytest
from pymavlink.dialects.v20 import common as m2

from autopilot.mavlink.codec import REJECT_KINDS, MavlinkCodec
from tools.mavlink_mutations import MUTATIONS, handled_frames, mutate

SEEDS = 60


@pytest.mark.parametrize("mutation", sorted(MUTATIONS))
def test_every_mutation_of_every_handled_message_is_refused_and_counted_once(mutation: str) -> None:
    vehicle = MavlinkCodec(1, 1)
    expected = MUTATIONS[mutation]
    total = 0
    for seed in range(SEEDS):
        rng = random.Random(seed)
        for frame in [*handled_frames(rng), _foreign_heartbeat(rng)]:
            before = dict(vehicle.stats.by_kind)
            bad = mutate(frame, mutation, rng)
            # the ground link's path: the foreign-HEARTBEAT fast path first, then the decoder
            assert not vehicle.foreign_heartbeat(bad), (mutation, seed, bad.hex())
            assert vehicle.decode_datagram(bad) == [], (mutation, seed, bad.hex())
            after = vehicle.stats.by_kind
            grown = {k: after[k] - before.get(k, 0) for k in after if after[k] != before.get(k, 0)}
            assert grown == {expected: 1}, (mutation, seed, grown, bad.hex())
            total += 1
    assert vehicle.stats.messages_in == 0
    assert vehicle.stats.bad_frames == total
    assert set(vehicle.stats.by_kind) <= set(REJECT_KINDS)


def _foreign_heartbeat(rng: random.Random, mav_type: int = m2.MAV_TYPE_QUADROTOR) -> bytes:
    other = MavlinkCodec(rng.randint(2, 250), 1)
    return other.encode(other.mav.heartbeat_encode(mav_type, m2.MAV_AUTOPILOT_PX4, rng.randint(0, 255),
                                                   rng.randint(0, 2**32 - 1), rng.randint(0, 8)))  # fmt: skip


def test_another_systems_heartbeat_takes_the_fast_path_and_a_ground_stations_does_not() -> None:
    # safety A7: a flood of other vehicles' HEARTBEATs costs a CRC check each, never a dispatch; a
    # ground station's HEARTBEAT (the data link's) and everything else go through the decoder
    vehicle = MavlinkCodec(1, 1)
    rng = random.Random(3)
    for _ in range(200):
        assert vehicle.foreign_heartbeat(_foreign_heartbeat(rng, rng.choice([1, 2, 13, 18, 30])))
    assert (vehicle.stats.datagrams_in, vehicle.stats.messages_in, vehicle.stats.bad_frames) == (200, 200, 0)
    gcs = _foreign_heartbeat(rng, m2.MAV_TYPE_GCS)
    assert not vehicle.foreign_heartbeat(gcs)
    assert [m.get_type() for m in vehicle.decode_datagram(gcs)] == ["HEARTBEAT"]
    assert not any(vehicle.foreign_heartbeat(f) for f in handled_frames(rng))
    two = _foreign_heartbeat(rng) + _foreign_heartbeat(rng)
    assert not vehicle.foreign_heartbeat(two)  # two frames in one datagram: the decoder's job
    signed = MavlinkCodec(9, 1)
    signed.mav.signing.secret_key, signed.mav.signing.sign_outgoing = bytes(32), True
    signed.mav.signing.timestamp = 1
    hb = signed.encode(signed.mav.heartbeat_encode(m2.MAV_TYPE_QUADROTOR, 12, 0, 0, 4))
    assert not vehicle.foreign_heartbeat(hb)  # signed: the decoder checks the signature


def test_one_malformed_datagram_then_ten_valid_ones_all_decode() -> None:
    """A3: the parser is reset per datagram: a false length swallows nothing of the next datagrams."""
    gcs, vehicle = MavlinkCodec(255, 190), MavlinkCodec(1, 1)
    hb = gcs.encode(gcs.mav.heartbeat_encode(m2.MAV_TYPE_GCS, 0, 0, 0, 0))
    liar = bytearray(hb)
    liar[1] = 200  # a length far beyond the datagram
    assert vehicle.decode_datagram(bytes(liar)) == []
    valid = [gcs.encode(gcs.mav.heartbeat_encode(m2.MAV_TYPE_GCS, 0, 0, 0, 0)) for _ in range(10)]
    assert sum(len(vehicle.decode_datagram(d)) for d in valid) == 10


def test_random_datagrams_never_decode_into_unknown_or_bad_messages() -> None:
    """A1 in miniature: seeded random bytes; whatever decodes is a real, known message from a valid
    sender (a random frame can pass the CRC by chance: it is then a well-formed message)."""
    rng = random.Random(7)
    vehicle = MavlinkCodec(1, 1)
    for _ in range(20_000):
        data = bytes(rng.getrandbits(8) for _ in range(rng.randint(1, 300)))
        if rng.random() < 0.5:
            data = b"\xfd" + data  # a MAVLink 2 start, so the header paths are reached too
        for msg in vehicle.decode_datagram(data):
            assert not isinstance(msg, (m2.MAVLink_unknown, m2.MAVLink_bad_data))
            assert msg.get_srcSystem() != 0 and msg.get_srcComponent() != 0
    assert vehicle.stats.bad_frames > 19_000


def test_the_mutations_cover_the_fuzz_dictionary() -> None:
    assert set(MUTATIONS) == {
        "bad_crc", "truncated", "len_too_big", "len_too_small", "len_zero", "unknown_id",
        "unknown_id_max", "incompat_flags", "signed_without_trailer", "zero_sysid", "zero_compid",
    }  # fmt: skip
    assert struct.calcsize("<BBBBBBBHB") == 10  # the MAVLink 2 header the mutations edit
