"""PX4 simulator messages ↔ the project's typed samples (``gcs-and-simulator-interfaces.md`` §2).

Used on both sides of the simulator link: the SITL bridge packs sensors and ground truth and unpacks
actuator commands, the autopilot does the reverse. Frames and units change here and only here:

* HIL_SENSOR: body FRD, m/s², rad/s, gauss, hPa, °C; ``fields_updated`` carries whole sensor groups
  (PX4 ignores a group with a missing bit); ``id`` 0 is the lockstep master; ``time_usec`` is
  simulated time.
* HIL_GPS: degE7, mm AMSL, cm/s NED, eph/epv in cm (PX4 reads them as cm), cog in cdeg.
* HIL_STATE_QUATERNION: q body FRD → NED, rates FRD, degE7, mm, cm/s NED, accelerations in mG.
* HIL_ACTUATOR_CONTROLS: motors in [0, 1] = ω/ω_max in the wire order of ``frames-and-wiring.md`` §2,
  ``mode`` bit 128 armed, ``flags`` bit 1 lockstep.
"""

from __future__ import annotations

import math
from typing import Any

from pymavlink.dialects.v20 import common as mavlink2

from autopilot.airframe import STANDARD_GRAVITY_M_S2, Frame
from autopilot.environment import isa_altitude_m
from autopilot.mavlink.codec import FastSpec, MavlinkCodec
from autopilot.mavlink.frames import (
    enu_to_ned,
    flu_to_frd,
    frd_to_flu,
    ned_to_enu,
    q_enu_flu_to_ned_frd,
    q_ned_frd_to_enu_flu,
    seed_to_wire,
    wire_to_seed,
)
from autopilot.messages import ActuatorOutputs, BaroSample, GpsSample, GroundTruth, ImuSample, MagSample

ACCEL_BITS = 0b111
GYRO_BITS = 0b111 << 3
MAG_BITS = 0b111 << 6
BARO_BITS = (
    (1 << 9) | (1 << 11) | (1 << 12)
)  # abs_pressure, pressure_alt, temperature (PX4 SensorSource::BARO)
ALL_SENSOR_BITS = 0x1FFF
_ALL_GROUPS = ACCEL_BITS | GYRO_BITS | MAG_BITS | BARO_BITS
RESET_BIT = 1 << 31
_MG_PER_M_S2 = 1000.0 / STANDARD_GRAVITY_M_S2
_ARMED = mavlink2.MAV_MODE_FLAG_SAFETY_ARMED
_CUSTOM_MODE_ENABLED = mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
_LOCKSTEP = mavlink2.HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP


class HilDecodeError(ValueError):
    """A simulator message whose content is unusable (non-finite values, impossible fields)."""


# Wire layouts from pymavlink's generated classes. Each message has one function building its flat
# wire-order values and one reading them; the pymavlink-object API (encode_* / decode_*) and the fast
# frame API (pack_* / unpack_*) both go through those, so they cannot disagree.
HIL_SENSOR = FastSpec.of(mavlink2.MAVLink_hil_sensor_message)
HIL_GPS = FastSpec.of(mavlink2.MAVLink_hil_gps_message)
HIL_STATE_QUATERNION = FastSpec.of(mavlink2.MAVLink_hil_state_quaternion_message)
HIL_ACTUATOR_CONTROLS = FastSpec.of(mavlink2.MAVLink_hil_actuator_controls_message)
Values = tuple[Any, ...]


def _finite(*values: float) -> bool:
    # x − x is 0.0 for finite x and NaN for NaN/±Inf; one sum checks them all
    total = sum(values)
    return total - total == 0.0


# --- sensors ---------------------------------------------------------------------------------------


def hil_sensor_values(imu: ImuSample, mag: MagSample | None, baro: BaroSample | None) -> Values:
    """HIL_SENSOR (id 0) wire values with the groups present; ``time_usec`` is the IMU sample time."""
    ax, ay, az = flu_to_frd(imu.accel_flu_m_s2)
    gx, gy, gz = flu_to_frd(imu.gyro_flu_rad_s)
    bits = ACCEL_BITS | GYRO_BITS
    mx = my = mz = 0.0
    if mag is not None:
        mx, my, mz = flu_to_frd(mag.field_flu_gauss)
        bits |= MAG_BITS
    pressure = pressure_alt = temperature = 0.0
    if baro is not None:
        pressure, temperature = baro.pressure_hpa, baro.temperature_c
        pressure_alt = isa_altitude_m(pressure) if pressure > 0.0 else 0.0
        bits |= BARO_BITS
    # wire order: time_usec, acc, gyro, mag, abs/diff pressure, pressure_alt, temperature, fields, id
    return (
        imu.timestamp_us,
        ax,
        ay,
        az,
        gx,
        gy,
        gz,
        mx,
        my,
        mz,
        pressure,
        0.0,
        pressure_alt,
        temperature,
        bits,
        0,
    )


def hil_sensor_values_flu(t_us: int, v: list[float]) -> Values:
    """HIL_SENSOR (id 0) wire values with every group from plain FLU values, the plant's 250 Hz path:
    ``v`` = accelerometer [m/s²] ×3, gyroscope [rad/s] ×3, magnetometer [gauss] ×3, pressure [hPa],
    temperature [°C]. The same values as :func:`hil_sensor_values` of the equal samples (tested)."""
    pressure = v[9]
    return (
        t_us,
        v[0],
        -v[1],
        -v[2],
        v[3],
        -v[4],
        -v[5],
        v[6],
        -v[7],
        -v[8],
        pressure,
        0.0,
        isa_altitude_m(pressure) if pressure > 0.0 else 0.0,
        v[10],
        _ALL_GROUPS,
        0,
    )


def hil_sensor_samples(
    v: Values,
) -> tuple[ImuSample | None, MagSample | None, BaroSample | None, int]:
    """The complete, usable sensor groups of HIL_SENSOR wire values, and the ``fields_updated`` bits
    of the groups that were present but unusable.

    A group missing from ``fields_updated`` is ignored, as PX4 does; a present group holding NaN or
    ±Inf (or a pressure that is not positive) is dropped and reported, so that one bad reading
    invalidates only its own sensor and never reaches the estimator (``safety-and-security.md`` E4).
    """
    t = int(v[0])
    bits = int(v[14])
    imu = mag = baro = None
    bad = 0
    if bits & (ACCEL_BITS | GYRO_BITS) == ACCEL_BITS | GYRO_BITS:
        if _finite(v[1], v[2], v[3], v[4], v[5], v[6]):
            # FRD → FLU: y and z change sign (frames.frd_to_flu, written out: this runs at 250 Hz)
            imu = ImuSample(t, (v[1], -v[2], -v[3]), (v[4], -v[5], -v[6]))
        else:
            bad |= ACCEL_BITS | GYRO_BITS
    if bits & MAG_BITS == MAG_BITS:
        if _finite(v[7], v[8], v[9]):
            mag = MagSample(t, (v[7], -v[8], -v[9]))
        else:
            bad |= MAG_BITS
    if bits & BARO_BITS == BARO_BITS:
        pressure, temperature = float(v[10]), float(v[13])
        if _finite(pressure, temperature) and pressure > 0.0:
            baro = BaroSample(t, pressure, temperature)
        else:
            bad |= BARO_BITS
    return imu, mag, baro, bad


def pack_hil_sensor(
    codec: MavlinkCodec, imu: ImuSample, mag: MagSample | None, baro: BaroSample | None
) -> bytes:
    """HIL_SENSOR as a MAVLink 2 frame (the 250 Hz path)."""
    return codec.pack(HIL_SENSOR, hil_sensor_values(imu, mag, baro))


def hil_gps_values(gps: GpsSample) -> Values:
    """HIL_GPS wire values in degE7 / mm / cm/s NED."""
    vn, ve, vd = enu_to_ned(gps.vel_enu_m_s)
    ground_speed = math.hypot(vn, ve)
    cog = round(math.degrees(math.atan2(ve, vn)) % 360.0 * 100.0) % 36000 if ground_speed > 0.05 else 65535
    # wire order: time_usec, lat, lon, alt, eph, epv, vel, vn, ve, vd, cog, fix_type, satellites, id, yaw
    return (
        gps.timestamp_us,
        round(gps.lat_deg * 1e7),
        round(gps.lon_deg * 1e7),
        round(gps.alt_amsl_m * 1000.0),
        min(65535, round(gps.eph_m * 100.0)),
        min(65535, round(gps.epv_m * 100.0)),
        min(65535, round(ground_speed * 100.0)),
        round(vn * 100.0),
        round(ve * 100.0),
        round(vd * 100.0),
        cog,
        gps.fix_type,
        gps.satellites,
        0,
        0,
    )


def hil_gps_sample(v: Values) -> GpsSample:
    """GpsSample from HIL_GPS wire values.

    Raises:
        HilDecodeError: latitude/longitude out of range.
    """
    lat, lon = v[1] / 1e7, v[2] / 1e7
    if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
        raise HilDecodeError(f"HIL_GPS position out of range: {lat}, {lon}")
    return GpsSample(
        timestamp_us=int(v[0]),
        lat_deg=lat,
        lon_deg=lon,
        alt_amsl_m=v[3] / 1000.0,
        vel_enu_m_s=ned_to_enu((v[7] / 100.0, v[8] / 100.0, v[9] / 100.0)),
        eph_m=v[4] / 100.0,
        epv_m=v[5] / 100.0,
        fix_type=int(v[11]),
        satellites=int(v[12]),
    )


def pack_hil_gps(codec: MavlinkCodec, gps: GpsSample) -> bytes:
    """HIL_GPS as a MAVLink 2 frame."""
    return codec.pack(HIL_GPS, hil_gps_values(gps))


# --- ground truth ----------------------------------------------------------------------------------


def hil_state_quaternion_values(truth: GroundTruth) -> Values:
    """HIL_STATE_QUATERNION wire values from the plant's true state."""
    q = q_enu_flu_to_ned_frd(truth.q_enu_flu)
    p, q_rate, r = flu_to_frd(truth.rate_flu_rad_s)
    vn, ve, vd = enu_to_ned(truth.vel_enu_m_s)
    ax, ay, az = flu_to_frd(truth.accel_flu_m_s2)
    speed_cm_s = min(65535, round(math.sqrt(vn * vn + ve * ve + vd * vd) * 100.0))

    def mg(v: float) -> int:
        return max(-32768, min(32767, round(v * _MG_PER_M_S2)))

    def cm(v: float) -> int:
        return max(-32768, min(32767, round(v * 100.0)))

    # wire order: time_usec, q[4], rates, lat, lon, alt, vx, vy, vz, ind/true airspeed, acc
    return (
        truth.timestamp_us,
        *q,
        p,
        q_rate,
        r,
        round(truth.lat_deg * 1e7),
        round(truth.lon_deg * 1e7),
        round(truth.alt_amsl_m * 1000.0),
        cm(vn),
        cm(ve),
        cm(vd),
        speed_cm_s,
        speed_cm_s,
        mg(ax),
        mg(ay),
        mg(az),
    )


def hil_state_quaternion_truth(v: Values) -> GroundTruth:
    """GroundTruth from HIL_STATE_QUATERNION wire values (``pos_enu_m`` is left at zero: the wire has none).

    Raises:
        HilDecodeError: the attitude quaternion is not finite or far from unit length.
    """
    qw, qx, qy, qz = float(v[1]), float(v[2]), float(v[3]), float(v[4])
    if not _finite(qw, qx, qy, qz) or qw * qw + qx * qx + qy * qy + qz * qz < 0.5:
        raise HilDecodeError("HIL_STATE_QUATERNION attitude unusable")
    return GroundTruth(
        timestamp_us=int(v[0]),
        lat_deg=v[8] / 1e7,
        lon_deg=v[9] / 1e7,
        alt_amsl_m=v[10] / 1000.0,
        pos_enu_m=(0.0, 0.0, 0.0),
        vel_enu_m_s=ned_to_enu((v[11] / 100.0, v[12] / 100.0, v[13] / 100.0)),
        q_enu_flu=q_ned_frd_to_enu_flu((qw, qx, qy, qz)),
        rate_flu_rad_s=frd_to_flu((float(v[5]), float(v[6]), float(v[7]))),
        accel_flu_m_s2=frd_to_flu((v[16] / _MG_PER_M_S2, v[17] / _MG_PER_M_S2, v[18] / _MG_PER_M_S2)),
    )


def pack_hil_state_quaternion(codec: MavlinkCodec, truth: GroundTruth) -> bytes:
    """HIL_STATE_QUATERNION as a MAVLink 2 frame (the 250 Hz path)."""
    return codec.pack(HIL_STATE_QUATERNION, hil_state_quaternion_values(truth))


# --- actuators -------------------------------------------------------------------------------------

_ZERO12 = (0.0,) * 12


def _unit_clamp(x: float) -> float:
    """A motor output within [0, 1]; NaN fails both comparisons and becomes 0, +Inf becomes 1."""
    return x if 0.0 <= x <= 1.0 else (1.0 if x > 1.0 else 0.0)


def hil_actuator_controls_values(frame: Frame, out: ActuatorOutputs) -> Values:
    """HIL_ACTUATOR_CONTROLS wire values: rotors in wire order, all zero when disarmed (PX4 PWMSim)."""
    a, b, c, d = seed_to_wire(frame, out.rotor_norm) if out.armed else (0.0, 0.0, 0.0, 0.0)
    m0, m1, m2, m3 = _unit_clamp(a), _unit_clamp(b), _unit_clamp(c), _unit_clamp(d)
    mode = _CUSTOM_MODE_ENABLED | (_ARMED if out.armed else 0)
    # wire order: time_usec, flags, controls[16], mode
    return (out.timestamp_us, _LOCKSTEP if out.lockstep else 0, m0, m1, m2, m3, *_ZERO12, mode)


def hil_actuator_outputs(frame: Frame, v: Values) -> ActuatorOutputs:
    """ActuatorOutputs (seed numbering) from HIL_ACTUATOR_CONTROLS wire values; NaN or out-of-range
    motors → 0 (below) or 1 (above)."""
    armed = bool(int(v[18]) & _ARMED)
    if armed:
        clamped = (_unit_clamp(v[2]), _unit_clamp(v[3]), _unit_clamp(v[4]), _unit_clamp(v[5]))
        rotor = wire_to_seed(frame, clamped)
    else:
        rotor = (0.0, 0.0, 0.0, 0.0)
    return ActuatorOutputs(int(v[0]), rotor, armed, bool(int(v[1]) & _LOCKSTEP))


def pack_hil_actuator_controls(codec: MavlinkCodec, frame: Frame, out: ActuatorOutputs) -> bytes:
    """HIL_ACTUATOR_CONTROLS as a MAVLink 2 frame (the 250 Hz path)."""
    return codec.pack(HIL_ACTUATOR_CONTROLS, hil_actuator_controls_values(frame, out))
