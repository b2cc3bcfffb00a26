"""Simulator messages: frames and units on the wire, and round trips through real encode/decode."""

from __future__ import annotations

import math

import pytest

from autopilot.airframe import Frame
from autopilot.mavlink.codec import MavlinkCodec
from autopilot.mavlink.hil import (
    ACCEL_BITS,
    ALL_SENSOR_BITS,
    BARO_BITS,
    GYRO_BITS,
    HIL_ACTUATOR_CONTROLS,
    HIL_GPS,
    HIL_SENSOR,
    HIL_STATE_QUATERNION,
    MAG_BITS,
    hil_actuator_controls_values,
    hil_actuator_outputs,
    hil_gps_sample,
    hil_gps_values,
    hil_sensor_samples,
    hil_sensor_values,
    hil_state_quaternion_truth,
    hil_state_quaternion_values,
)
from autopilot.messages import ActuatorOutputs, BaroSample, GpsSample, GroundTruth, ImuSample, MagSample
from autopilot.rotation import euler_to_quat


def wire(msg: object) -> object:
    """Encode with one codec and decode with another, as across the socket."""
    tx, rx = MavlinkCodec(1, 200), MavlinkCodec(1, 1)
    (out,) = rx.decode_datagram(tx.encode(msg))
    return out


def test_hil_sensor_level_at_rest_reads_minus_g_on_frd_z() -> None:
    imu = ImuSample(4000, (0.0, 0.0, 9.80665), (0.1, 0.2, 0.3))
    mag = MagSample(4000, (0.2, -0.05, -0.4))
    baro = BaroSample(4000, 955.98, 11.0)
    msg = wire(HIL_SENSOR.message(hil_sensor_values(imu, mag, baro)))
    # every group complete; no differential-pressure sensor on a quad, so bit 10 stays clear
    assert msg.fields_updated == ALL_SENSOR_BITS & ~(1 << 10)  # type: ignore[attr-defined]
    assert msg.zacc == pytest.approx(-9.80665)  # type: ignore[attr-defined]
    assert (msg.xgyro, msg.ygyro, msg.zgyro) == pytest.approx((0.1, -0.2, -0.3))  # type: ignore[attr-defined]
    assert msg.pressure_alt == pytest.approx(488.0, abs=0.5)  # type: ignore[attr-defined]
    imu2, mag2, baro2, bad = hil_sensor_samples(HIL_SENSOR.values_of(msg))
    assert bad == 0
    assert imu2 is not None and mag2 is not None and baro2 is not None
    assert imu2.accel_flu_m_s2 == pytest.approx(imu.accel_flu_m_s2)
    assert imu2.gyro_flu_rad_s == pytest.approx(imu.gyro_flu_rad_s)
    assert mag2.field_flu_gauss == pytest.approx(mag.field_flu_gauss)
    assert baro2.pressure_hpa == pytest.approx(baro.pressure_hpa, rel=1e-6)
    assert imu2.timestamp_us == 4000


def test_incomplete_groups_are_ignored() -> None:
    codec = MavlinkCodec(1, 200)
    msg = codec.mav.hil_sensor_encode(
        1, 0, 0, -9.8, 0, 0, 0, 0.2, 0, 0.4, 1000.0, 0, 0, 15.0, 0b111 | 0b111000 | (1 << 9)
    )
    imu, mag, baro, bad = hil_sensor_samples(HIL_SENSOR.values_of(wire(msg)))
    assert imu is not None
    assert bad == 0  # missing is not bad
    assert mag is None  # no mag bits
    assert baro is None  # abs_pressure without pressure_alt and temperature: incomplete group


@pytest.mark.parametrize(
    ("fields", "bad_bits"),
    [
        ({"xacc": math.nan}, ACCEL_BITS | GYRO_BITS),
        ({"zgyro": -math.inf}, ACCEL_BITS | GYRO_BITS),
        ({"ymag": math.inf}, MAG_BITS),
        ({"abs_pressure": math.nan}, BARO_BITS),
        ({"temperature": math.inf}, BARO_BITS),
        ({"abs_pressure": -3.0}, BARO_BITS),
        ({"xacc": math.nan, "xmag": math.nan, "abs_pressure": 0.0}, ALL_SENSOR_BITS & ~(1 << 10)),
    ],
)
def test_a_non_finite_reading_invalidates_its_own_sensor_only(
    fields: dict[str, float], bad_bits: int
) -> None:
    # safety-and-security.md E4: the unusable group is dropped and reported, the others are kept
    codec = MavlinkCodec(1, 200)
    good = {"xacc": 0.0, "yacc": 0.0, "zacc": -9.8, "xgyro": 0.0, "ygyro": 0.0, "zgyro": 0.0,
            "xmag": 0.2, "ymag": 0.0, "zmag": 0.4, "abs_pressure": 1000.0, "temperature": 15.0}  # fmt: skip
    v = {**good, **fields}
    msg = codec.mav.hil_sensor_encode(
        1, v["xacc"], v["yacc"], v["zacc"], v["xgyro"], v["ygyro"], v["zgyro"], v["xmag"], v["ymag"],
        v["zmag"], v["abs_pressure"], 0, 100.0, v["temperature"], ALL_SENSOR_BITS,
    )  # fmt: skip
    imu, mag, baro, bad = hil_sensor_samples(HIL_SENSOR.values_of(wire(msg)))
    assert bad == bad_bits
    assert (imu is None) == bool(bad & ACCEL_BITS)
    assert (mag is None) == bool(bad & MAG_BITS)
    assert (baro is None) == bool(bad & BARO_BITS)
    for sample in (imu, mag, baro):
        if sample is not None:
            assert all(math.isfinite(x) for x in _floats(sample))


def _floats(sample: object) -> list[float]:
    out: list[float] = []
    for name in sample.__slots__:  # type: ignore[attr-defined]
        value = getattr(sample, name)
        out.extend(value if isinstance(value, tuple) else [value])
    return [float(x) for x in out]


def test_hil_gps_units_and_round_trip() -> None:
    gps = GpsSample(100_000, 47.3977421, 8.5455941, 488.25, (1.0, 2.0, -0.5), 0.3, 0.4, 3, 10)
    msg = wire(HIL_GPS.message(hil_gps_values(gps)))
    assert (msg.vn, msg.ve, msg.vd) == (200, 100, 50)  # type: ignore[attr-defined]  # cm/s NED
    assert msg.alt == 488250  # type: ignore[attr-defined]  # mm
    assert msg.cog == round(math.degrees(math.atan2(1.0, 2.0)) * 100)  # type: ignore[attr-defined]
    back = hil_gps_sample(HIL_GPS.values_of(msg))
    assert back.lat_deg == pytest.approx(gps.lat_deg, abs=1e-7)
    assert back.vel_enu_m_s == pytest.approx(gps.vel_enu_m_s)
    assert (back.eph_m, back.epv_m, back.fix_type, back.satellites) == (0.3, 0.4, 3, 10)


def test_hil_state_quaternion_round_trip() -> None:
    q = euler_to_quat(0.1, 0.2, 0.3)
    truth = GroundTruth(
        8000, 47.39, 8.54, 500.0, (0.0, 0.0, 12.0), (1.0, -2.0, 0.5), q, (0.1, 0.2, 0.3), (0, 0, 9.8)
    )
    msg = wire(HIL_STATE_QUATERNION.message(hil_state_quaternion_values(truth)))
    back = hil_state_quaternion_truth(HIL_STATE_QUATERNION.values_of(msg))
    assert abs(sum(a * b for a, b in zip(back.q_enu_flu, q, strict=True))) == pytest.approx(1.0, abs=1e-6)
    assert back.vel_enu_m_s == pytest.approx(truth.vel_enu_m_s)
    assert back.rate_flu_rad_s == pytest.approx(truth.rate_flu_rad_s, abs=1e-6)
    assert back.accel_flu_m_s2 == pytest.approx(truth.accel_flu_m_s2, abs=0.01)


@pytest.mark.parametrize("frame", [Frame.X, Frame.PLUS])
def test_actuators_in_wire_order(frame: Frame) -> None:
    out = ActuatorOutputs(4000, (0.1, 0.2, 0.3, 0.4), armed=True, lockstep=True)
    msg = wire(HIL_ACTUATOR_CONTROLS.message(hil_actuator_controls_values(frame, out)))
    order = {Frame.X: (2, 4, 1, 3), Frame.PLUS: (4, 2, 1, 3)}[frame]
    assert list(msg.controls[:4]) == pytest.approx([out.rotor_norm[i - 1] for i in order])  # type: ignore[attr-defined]
    assert msg.mode & 128 and msg.flags & 1  # type: ignore[attr-defined]
    back = hil_actuator_outputs(frame, HIL_ACTUATOR_CONTROLS.values_of(msg))
    assert back.rotor_norm == pytest.approx(out.rotor_norm)
    assert back.armed and back.lockstep


def test_disarmed_sends_zeros_and_bad_values_become_safe() -> None:
    codec = MavlinkCodec(1, 1)
    disarmed = ActuatorOutputs(0, (0.5,) * 4, armed=False, lockstep=True)
    msg = wire(HIL_ACTUATOR_CONTROLS.message(hil_actuator_controls_values(Frame.X, disarmed)))
    assert list(msg.controls[:4]) == [0.0] * 4  # type: ignore[attr-defined]
    bad = codec.mav.hil_actuator_controls_encode(0, [math.nan, 2.0, -1.0, 0.5] + [0.0] * 12, 129, 1)
    out = hil_actuator_outputs(Frame.X, HIL_ACTUATOR_CONTROLS.values_of(wire(bad)))
    assert sorted(out.rotor_norm) == [0.0, 0.0, 0.5, 1.0]


@pytest.mark.parametrize("frame", [Frame.X, Frame.PLUS])
def test_outgoing_rotor_values_are_clamped_to_0_1_and_nan_is_0(frame: Frame) -> None:
    norms = (math.nan, 2.0, -1.0, 0.5)  # seed rotors 1..4
    out = ActuatorOutputs(0, norms, armed=True, lockstep=True)
    msg = wire(HIL_ACTUATOR_CONTROLS.message(hil_actuator_controls_values(frame, out)))
    back = hil_actuator_outputs(frame, HIL_ACTUATOR_CONTROLS.values_of(msg))
    assert back.rotor_norm == (0.0, 1.0, 0.0, 0.5)  # seed order again, each value made safe


def test_plant_fast_sensor_values_equal_the_typed_ones() -> None:
    """The plant's array path (``hil_sensor_values_flu``) packs the same HIL_SENSOR as the typed one."""
    import random  # noqa: PLC0415

    from autopilot.mavlink.hil import HIL_SENSOR, hil_sensor_values, hil_sensor_values_flu  # noqa: PLC0415

    rng = random.Random(12)
    for k in range(200):
        v = [rng.uniform(-20.0, 20.0) for _ in range(9)]
        v += [rng.uniform(800.0, 1050.0), rng.uniform(-20.0, 40.0)]
        t = 4000 * (k + 1)
        imu, mag = ImuSample(t, (v[0], v[1], v[2]), (v[3], v[4], v[5])), MagSample(t, (v[6], v[7], v[8]))
        baro = BaroSample(t, v[9], v[10])
        assert hil_sensor_values_flu(t, v) == hil_sensor_values(imu, mag, baro)
        one, other = MavlinkCodec(1, 200), MavlinkCodec(1, 200)  # the same sequence number
        assert one.pack(HIL_SENSOR, hil_sensor_values_flu(t, v)) == other.pack(
            HIL_SENSOR, hil_sensor_values(imu, mag, baro)
        )
