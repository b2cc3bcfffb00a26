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

from pymavlink.dialects.v20 import common as mavlink2

from autopilot.airframe import STANDARD_GRAVITY_M_S2, Frame
from autopilot.environment import isa_altitude_m
from autopilot.mavlink.codec import MavlinkCodec, MAVLinkMessage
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
RESET_BIT = 1 << 31
_MG_PER_M_S2 = 1000.0 / STANDARD_GRAVITY_M_S2
_ARMED = mavlink2.MAV_MODE_FLAG_SAFETY_ARMED
_CUSTOM_MODE_ENABLED = mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
_LOCKSTEP = mavlink2.HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP


class HilDecodeError(ValueError):
    """A simulator message whose content is unusable (non-finite values, impossible fields)."""


def _finite(*values: float) -> bool:
    # x − x is 0.0 for finite x and NaN for NaN/±Inf; one sum checks them all
    total = sum(values)
    return total - total == 0.0


# --- sensors ---------------------------------------------------------------------------------------


def encode_hil_sensor(
    codec: MavlinkCodec, imu: ImuSample, mag: MagSample | None, baro: BaroSample | None
) -> MAVLinkMessage:
    """HIL_SENSOR (id 0) with the groups present; ``time_usec`` is the IMU sample time."""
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
    return codec.mav.hil_sensor_encode(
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


def decode_hil_sensor(msg: MAVLinkMessage) -> tuple[ImuSample | None, MagSample | None, BaroSample | None]:
    """The complete sensor groups of a HIL_SENSOR; incomplete groups are ignored, as PX4 does.

    Raises:
        HilDecodeError: a present group holds NaN/Inf, or the pressure is not positive.
    """
    t = int(msg.time_usec)
    bits = int(msg.fields_updated)
    imu = mag = baro = None
    if bits & (ACCEL_BITS | GYRO_BITS) == ACCEL_BITS | GYRO_BITS:
        acc = (float(msg.xacc), float(msg.yacc), float(msg.zacc))
        gyr = (float(msg.xgyro), float(msg.ygyro), float(msg.zgyro))
        if not _finite(*acc, *gyr):
            raise HilDecodeError("HIL_SENSOR accel/gyro not finite")
        imu = ImuSample(t, frd_to_flu(acc), frd_to_flu(gyr))
    if bits & MAG_BITS == MAG_BITS:
        field = (float(msg.xmag), float(msg.ymag), float(msg.zmag))
        if not _finite(*field):
            raise HilDecodeError("HIL_SENSOR magnetometer not finite")
        mag = MagSample(t, frd_to_flu(field))
    if bits & BARO_BITS == BARO_BITS:
        pressure, temperature = float(msg.abs_pressure), float(msg.temperature)
        if not (_finite(pressure, temperature) and pressure > 0.0):
            raise HilDecodeError(f"HIL_SENSOR baro unusable: {pressure} hPa")
        baro = BaroSample(t, pressure, temperature)
    return imu, mag, baro


def encode_hil_gps(codec: MavlinkCodec, gps: GpsSample) -> MAVLinkMessage:
    """HIL_GPS in degE7 / mm / cm/s NED."""
    vn, ve, vd = enu_to_ned(gps.vel_enu_m_s)
    ground_speed = math.hypot(vn, ve)
    cog = round(math.degrees(math.atan2(ve, vn)) % 360.0 * 100.0) % 36000 if ground_speed > 0.05 else 65535
    return codec.mav.hil_gps_encode(
        gps.timestamp_us,
        gps.fix_type,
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
        gps.satellites,
        0,
        0,
    )


def decode_hil_gps(msg: MAVLinkMessage) -> GpsSample:
    """GpsSample from HIL_GPS.

    Raises:
        HilDecodeError: latitude/longitude out of range.
    """
    lat, lon = msg.lat / 1e7, msg.lon / 1e7
    if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
        raise HilDecodeError(f"HIL_GPS position out of range: {lat}, {lon}")
    return GpsSample(
        timestamp_us=int(msg.time_usec),
        lat_deg=lat,
        lon_deg=lon,
        alt_amsl_m=msg.alt / 1000.0,
        vel_enu_m_s=ned_to_enu((msg.vn / 100.0, msg.ve / 100.0, msg.vd / 100.0)),
        eph_m=msg.eph / 100.0,
        epv_m=msg.epv / 100.0,
        fix_type=int(msg.fix_type),
        satellites=int(msg.satellites_visible),
    )


# --- ground truth ----------------------------------------------------------------------------------


def encode_hil_state_quaternion(codec: MavlinkCodec, truth: GroundTruth) -> MAVLinkMessage:
    """HIL_STATE_QUATERNION from the plant's true state."""
    q = q_enu_flu_to_ned_frd(truth.q_enu_flu)
    p, q_rate, r = flu_to_frd(truth.rate_flu_rad_s)
    vn, ve, vd = enu_to_ned(truth.vel_enu_m_s)
    ax, ay, az = flu_to_frd(truth.accel_flu_m_s2)
    speed_cm_s = min(65535, round(math.sqrt(vn * vn + ve * ve + vd * vd) * 100.0))

    def mg(v: float) -> int:
        return max(-32768, min(32767, round(v * _MG_PER_M_S2)))

    return codec.mav.hil_state_quaternion_encode(
        truth.timestamp_us,
        q,
        p,
        q_rate,
        r,
        round(truth.lat_deg * 1e7),
        round(truth.lon_deg * 1e7),
        round(truth.alt_amsl_m * 1000.0),
        max(-32768, min(32767, round(vn * 100.0))),
        max(-32768, min(32767, round(ve * 100.0))),
        max(-32768, min(32767, round(vd * 100.0))),
        speed_cm_s,
        speed_cm_s,
        mg(ax),
        mg(ay),
        mg(az),
    )


def decode_hil_state_quaternion(msg: MAVLinkMessage) -> GroundTruth:
    """GroundTruth from HIL_STATE_QUATERNION (``pos_enu_m`` is left at zero: the wire has none)."""
    qw, qx, qy, qz = (float(c) for c in msg.attitude_quaternion)
    if not _finite(qw, qx, qy, qz) or qw * qw + qx * qx + qy * qy + qz * qz < 0.5:
        raise HilDecodeError("HIL_STATE_QUATERNION attitude unusable")
    return GroundTruth(
        timestamp_us=int(msg.time_usec),
        lat_deg=msg.lat / 1e7,
        lon_deg=msg.lon / 1e7,
        alt_amsl_m=msg.alt / 1000.0,
        pos_enu_m=(0.0, 0.0, 0.0),
        vel_enu_m_s=ned_to_enu((msg.vx / 100.0, msg.vy / 100.0, msg.vz / 100.0)),
        q_enu_flu=q_ned_frd_to_enu_flu((qw, qx, qy, qz)),
        rate_flu_rad_s=frd_to_flu((float(msg.rollspeed), float(msg.pitchspeed), float(msg.yawspeed))),
        accel_flu_m_s2=frd_to_flu(
            (msg.xacc / _MG_PER_M_S2, msg.yacc / _MG_PER_M_S2, msg.zacc / _MG_PER_M_S2)
        ),
    )


# --- actuators -------------------------------------------------------------------------------------


def encode_hil_actuator_controls(codec: MavlinkCodec, frame: Frame, out: ActuatorOutputs) -> MAVLinkMessage:
    """HIL_ACTUATOR_CONTROLS: rotors in wire order, all zero when disarmed (PX4 PWMSim behaviour)."""
    motors = seed_to_wire(frame, out.rotor_norm) if out.armed else (0.0, 0.0, 0.0, 0.0)
    controls = [min(1.0, max(0.0, m)) for m in motors] + [0.0] * 12
    mode = _CUSTOM_MODE_ENABLED | (_ARMED if out.armed else 0)
    return codec.mav.hil_actuator_controls_encode(
        out.timestamp_us, controls, mode, _LOCKSTEP if out.lockstep else 0
    )


def decode_hil_actuator_controls(frame: Frame, msg: MAVLinkMessage) -> ActuatorOutputs:
    """ActuatorOutputs (seed numbering) from HIL_ACTUATOR_CONTROLS; NaN or out-of-range motors → 0."""
    raw = [float(c) for c in msg.controls[:4]]
    motors = [c if math.isfinite(c) and 0.0 <= c <= 1.0 else (1.0 if c > 1.0 else 0.0) for c in raw]
    armed = bool(int(msg.mode) & _ARMED)
    rotor = wire_to_seed(frame, (motors[0], motors[1], motors[2], motors[3]))
    return ActuatorOutputs(
        timestamp_us=int(msg.time_usec),
        rotor_norm=rotor if armed else (0.0, 0.0, 0.0, 0.0),
        armed=armed,
        lockstep=bool(int(msg.flags) & _LOCKSTEP),
    )
