"""The simulator link's fast frame path against pymavlink's generated codec (the oracle).

``MavlinkCodec.pack`` must produce exactly the bytes of ``msg.pack`` and ``MavlinkCodec.unpack`` the
values pymavlink decodes, for every HIL message, with random field values (seeded).
"""

from __future__ import annotations

import math
import random
import struct

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from autopilot.airframe import Frame
from autopilot.mavlink import codec as codec_module
from autopilot.mavlink.codec import FastSpec, MavlinkCodec, split_frames
from autopilot.mavlink.hil import (
    HIL_ACTUATOR_CONTROLS,
    HIL_GPS,
    HIL_SENSOR,
    HIL_STATE_QUATERNION,
    hil_actuator_controls_values,
    hil_actuator_outputs,
    hil_gps_values,
    hil_sensor_samples,
    hil_sensor_values,
    hil_state_quaternion_values,
    pack_hil_actuator_controls,
    pack_hil_gps,
    pack_hil_sensor,
    pack_hil_state_quaternion,
)
from autopilot.messages import ActuatorOutputs, BaroSample, GpsSample, GroundTruth, ImuSample, MagSample

SPECS = (HIL_SENSOR, HIL_GPS, HIL_STATE_QUATERNION, HIL_ACTUATOR_CONTROLS)


def random_values(spec: FastSpec, rng: random.Random, *, zero_tail: bool = False) -> tuple[object, ...]:
    """Random wire values of a layout, in range for each struct code (float32-exact floats)."""
    codes = struct.Struct(spec.payload.format)
    out: list[object] = []
    fmt = spec.payload.format.lstrip("<")
    i = 0
    while i < len(fmt):
        count = ""
        while fmt[i].isdigit():
            count += fmt[i]
            i += 1
        c = fmt[i]
        i += 1
        for _ in range(int(count or 1)):
            if c in "fd":
                out.append(struct.unpack("<f", struct.pack("<f", rng.uniform(-1e4, 1e4)))[0])
            else:
                bits = struct.calcsize(c) * 8
                lo, hi = (-(2 ** (bits - 1)), 2 ** (bits - 1) - 1) if c.islower() else (0, 2**bits - 1)
                out.append(rng.randint(lo, hi))
    assert codes.size == spec.payload.size
    if zero_tail:  # MAVLink 2 trims trailing zero bytes: the decoder must put them back
        out[-3:] = [0.0 if isinstance(v, float) else 0 for v in out[-3:]]
    return tuple(out)


@pytest.mark.parametrize("spec", SPECS, ids=lambda s: s.name)
@pytest.mark.parametrize("zero_tail", [False, True])
def test_pack_is_byte_identical_to_pymavlink_and_unpacks_to_the_same_values(
    spec: FastSpec, zero_tail: bool
) -> None:
    rng = random.Random(1234)
    fast, oracle, rx = MavlinkCodec(7, 1), MavlinkCodec(7, 1), MavlinkCodec(1, 1)
    for _ in range(50):
        values = random_values(spec, rng, zero_tail=zero_tail)
        frame = fast.pack(spec, values)
        assert frame == oracle.encode(spec.message(values))
        (msg,) = rx.decode_datagram(frame)  # pymavlink's own decoder accepts it
        assert msg.get_type() == spec.name
        assert spec.values_of(msg) == values
        assert rx.unpack(spec, frame) == values
    assert rx.stats.bad_frames == 0


def test_unpack_rejects_bad_crc_wrong_id_and_wrong_length() -> None:
    tx, rx = MavlinkCodec(1, 1), MavlinkCodec(2, 1)
    frame = tx.pack(HIL_SENSOR, random_values(HIL_SENSOR, random.Random(1)))
    broken = bytearray(frame)
    broken[20] ^= 0x01
    assert rx.unpack(HIL_SENSOR, bytes(broken)) is None
    assert rx.unpack(HIL_GPS, frame) is None  # another message's layout
    assert rx.unpack(HIL_SENSOR, frame[:-1]) is None
    assert rx.stats.bad_frames == 3
    assert rx.unpack(HIL_SENSOR, frame) is not None


def test_split_frames_on_a_run_of_frames_and_refuses_anything_else() -> None:
    tx = MavlinkCodec(1, 1)
    rng = random.Random(5)
    frames = [tx.pack(spec, random_values(spec, rng)) for spec in SPECS]
    data = b"".join(frames)
    split = split_frames(data)
    assert split is not None
    assert [msgid for msgid, _ in split] == [s.msgid for s in SPECS]
    assert [f for _, f in split] == frames
    assert split_frames(data[:-1]) is None  # truncated tail
    assert split_frames(b"\x00" + data) is None  # garbage first
    assert split_frames(data + b"\xfe\x09") is None  # a MAVLink 1 start
    assert split_frames(b"") == []


def test_signing_codec_refuses_the_unsigned_fast_path() -> None:
    codec = MavlinkCodec(1, 1)
    codec.mav.signing.secret_key = bytes(32)
    codec.mav.signing.sign_outgoing = True
    with pytest.raises(ValueError, match="sign"):
        codec.pack(HIL_SENSOR, random_values(HIL_SENSOR, random.Random(2)))


def test_hil_helpers_pack_what_the_object_api_encodes() -> None:
    imu = ImuSample(123_456, (0.1, -0.2, 9.7), (0.01, 0.02, -0.03))
    mag = MagSample(123_456, (0.2, 0.01, -0.4))
    baro = BaroSample(123_456, 1001.5, 21.0)
    gps = GpsSample(123_000, 47.397742, 8.545594, 488.0, (1.0, 2.0, -0.5), 0.5, 0.8, 3, 12)
    n = math.sqrt(0.9**2 + 0.1**2 + 0.2**2 + 0.3**2)
    q = (0.9 / n, 0.1 / n, 0.2 / n, 0.3 / n)
    truth = GroundTruth(
        123_456,
        47.397742,
        8.545594,
        500.0,
        (1.0, 2.0, 3.0),
        (0.5, -0.2, 0.1),
        q,
        (0.1, 0.2, 0.3),
        (0.0, 0.0, 9.8),
    )
    out = ActuatorOutputs(123_456, (0.5, 0.6, 0.7, 0.8), armed=True, lockstep=True)
    a, b = MavlinkCodec(1, 1), MavlinkCodec(1, 1)
    assert pack_hil_sensor(a, imu, mag, baro) == b.encode(
        HIL_SENSOR.message(hil_sensor_values(imu, mag, baro))
    )
    assert pack_hil_gps(a, gps) == b.encode(HIL_GPS.message(hil_gps_values(gps)))
    assert pack_hil_state_quaternion(a, truth) == b.encode(
        HIL_STATE_QUATERNION.message(hil_state_quaternion_values(truth))
    )
    for frame in (Frame.X, Frame.PLUS):
        assert pack_hil_actuator_controls(a, frame, out) == b.encode(
            HIL_ACTUATOR_CONTROLS.message(hil_actuator_controls_values(frame, out))
        )
    rx = MavlinkCodec(2, 1)
    frame_bytes = pack_hil_sensor(a, imu, mag, baro)
    (msg,) = rx.decode_datagram(frame_bytes)
    values = rx.unpack(HIL_SENSOR, frame_bytes)
    assert values is not None
    assert hil_sensor_samples(values) == hil_sensor_samples(HIL_SENSOR.values_of(msg))
    act = pack_hil_actuator_controls(a, Frame.X, out)
    (amsg,) = rx.decode_datagram(act)
    avalues = rx.unpack(HIL_ACTUATOR_CONTROLS, act)
    assert avalues is not None
    assert hil_actuator_outputs(Frame.X, avalues) == hil_actuator_outputs(
        Frame.X, HIL_ACTUATOR_CONTROLS.values_of(amsg)
    )
    assert HIL_SENSOR.msgid == mavlink2.MAVLINK_MSG_ID_HIL_SENSOR


def test_checksum_is_pymavlinks_x25_on_seeded_random_data() -> None:
    rng = random.Random(7)
    for n in (0, 1, 2, 9, 60, 255, 280):
        for _ in range(20):
            data = bytes(rng.randrange(256) for _ in range(n))
            assert codec_module._x25(data) == mavlink2.x25crc(data).crc
