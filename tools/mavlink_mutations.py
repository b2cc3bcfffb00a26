"""Structured mutations of MAVLink 2 frames (``safety-and-security.md`` §2.5, the fuzz dictionary),
shared by the codec's unit test and ``tools/fuzz_mavlink.py``.

Each mutation names the :data:`autopilot.mavlink.codec.REJECT_KINDS` entry the vehicle must count it
under. Where a mutation changes the header, the CRC is recomputed so that the mutation itself, not a
checksum, is what the vehicle must catch.
"""

from __future__ import annotations

import random

from pymavlink.dialects.v20 import common as m2

from autopilot.mavlink.codec import MavlinkCodec

MUTATIONS: dict[str, str] = {
    "bad_crc": "crc",
    "truncated": "length",
    "len_too_big": "length",
    "len_too_small": "crc",  # the shorter frame's checksum is wrong (its bytes are the payload's)
    "len_zero": "crc",
    "unknown_id": "unknown_id",
    "unknown_id_max": "unknown_id",
    "incompat_flags": "incompat_flags",
    "signed_without_trailer": "length",
    "zero_sysid": "zero_source",
    "zero_compid": "zero_source",
}
"""Mutation → the kind it is counted under."""


def _f(rng: random.Random) -> float:
    return rng.uniform(-1e4, 1e4)


def handled_frames(rng: random.Random, sysid: int = 255, compid: int = 190) -> list[bytes]:
    """One valid frame of each message the vehicle handles, with seeded field values."""
    c = MavlinkCodec(sysid, compid)
    mav = c.mav
    i = rng.randint
    msgs = [
        mav.heartbeat_encode(m2.MAV_TYPE_GCS, m2.MAV_AUTOPILOT_INVALID, i(0, 255), i(0, 2**32 - 1), i(0, 8)),
        mav.command_long_encode(1, 1, i(0, 65535), i(0, 255), *(_f(rng) for _ in range(7))),
        mav.command_int_encode(
            1,
            1,
            i(0, 20),
            i(0, 65535),
            0,
            0,
            *(_f(rng) for _ in range(4)),
            i(-(2**31), 2**31 - 1),
            i(-(2**31), 2**31 - 1),
            _f(rng),
        ),
        mav.set_position_target_local_ned_encode(
            i(0, 2**32 - 1), 1, 1, 1, i(0, 65535), *(_f(rng) for _ in range(11))
        ),
        mav.set_position_target_global_int_encode(
            i(0, 2**32 - 1),
            1,
            1,
            6,
            i(0, 65535),
            i(-(2**31), 2**31 - 1),
            i(-(2**31), 2**31 - 1),
            *(_f(rng) for _ in range(9)),
        ),
        mav.set_attitude_target_encode(
            i(0, 2**32 - 1), 1, 1, i(0, 255), [_f(rng) for _ in range(4)], _f(rng), _f(rng), _f(rng), _f(rng)
        ),
        mav.param_set_encode(1, 1, b"MPC_XY_CRUISE", _f(rng), m2.MAV_PARAM_TYPE_REAL32),
        mav.param_request_read_encode(1, 1, b"MPC_XY_CRUISE", -1),
        mav.param_request_list_encode(1, 1),
        mav.mission_count_encode(1, 1, i(0, 65535), i(0, 2)),
        mav.mission_item_int_encode(
            1,
            1,
            i(0, 65535),
            6,
            16,
            0,
            1,
            *(_f(rng) for _ in range(4)),
            i(-(2**31), 2**31 - 1),
            i(-(2**31), 2**31 - 1),
            _f(rng),
            0,
        ),
        mav.mission_request_int_encode(1, 1, i(0, 65535), 0),
        mav.mission_request_list_encode(1, 1, 0),
        mav.mission_ack_encode(1, 1, 0, 0),
        mav.mission_clear_all_encode(1, 1, 0),
        mav.mission_set_current_encode(1, 1, i(0, 65535)),
        mav.ping_encode(i(0, 2**63), i(0, 2**32 - 1), 0, 0),
        mav.timesync_encode(0, i(0, 2**62)),
        mav.setup_signing_encode(1, 1, [i(0, 255) for _ in range(32)], i(0, 2**48)),
    ]
    return [c.encode(m) for m in msgs]


def _crc(frame: bytearray, msgid: int) -> None:
    """Recompute the frame's checksum for its current header (the known message's CRC_EXTRA)."""
    body = bytes(frame[1 : 10 + frame[1]])
    extra = m2.mavlink_map[msgid].crc_extra if msgid in m2.mavlink_map else 0
    crc = m2.x25crc(body + bytes((extra,))).crc
    end = 10 + frame[1]
    frame[end : end + 2] = crc.to_bytes(2, "little")


def mutate(frame: bytes, mutation: str, rng: random.Random) -> bytes:
    """``frame`` (one valid unsigned MAVLink 2 frame) mutated by ``mutation`` (:data:`MUTATIONS`)."""
    f = bytearray(frame)
    msgid = f[7] | f[8] << 8 | f[9] << 16
    n = f[1]
    if mutation == "bad_crc":
        f[10 + n + rng.randint(0, 1)] ^= rng.randint(1, 255)
    elif mutation == "truncated":
        del f[len(f) - rng.randint(1, min(len(f) - 1, 11)) :]
    elif mutation == "len_too_big":
        f[1] = rng.randint(n + 1, 255)
    elif mutation == "len_too_small":
        if n < 2:
            f[1] = 0
        else:
            f[1] = rng.randint(1, n - 1)
    elif mutation == "len_zero":
        f[1] = 0
    elif mutation in ("unknown_id", "unknown_id_max"):
        unknown = 0xFFFFFF if mutation == "unknown_id_max" else rng.randrange(40000, 40100)
        f[7:10] = unknown.to_bytes(3, "little")
        _crc(f, unknown)
    elif mutation == "incompat_flags":
        f[2] = rng.choice([0x02, 0x04, 0x80, 0xFE])
        _crc(f, msgid)
    elif mutation == "signed_without_trailer":
        f[2] = 0x01
        _crc(f, msgid)
    elif mutation in ("zero_sysid", "zero_compid"):
        f[5 if mutation == "zero_sysid" else 6] = 0
        _crc(f, msgid)
    else:
        raise ValueError(f"unknown mutation {mutation!r}")
    return bytes(f)
