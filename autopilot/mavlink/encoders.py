"""The telemetry messages: one pure encoder per message over a :class:`TelemetrySnapshot`.

:data:`ENCODERS` maps each streamed message id to its encoder, which returns the message or None when
there is nothing to say yet (no estimate, no origin, no home). Frames change here from the project's
(ENU/FLU, seed rotor numbering) to MAVLink's (NED/FRD, wire motor order) through
:mod:`autopilot.mavlink.frames`, and local positions become WGS-84 through the snapshot's
:class:`~autopilot.geodesy.LocalFrame`. NAMED_VALUE_FLOAT is several messages
(:func:`loop_health_values`); MISSION_CURRENT comes from the mission service.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from pymavlink.dialects.v20 import common as m2

from autopilot.mavlink import manual
from autopilot.mavlink.codec import MavlinkCodec, MAVLinkMessage
from autopilot.mavlink.frames import (
    enu_to_ned,
    flu_to_frd,
    heading_deg,
    q_enu_flu_to_ned_frd,
    quat_to_ned_euler,
    seed_to_wire,
    yaw_enu_to_ned,
    yaw_rate_enu_to_ned,
)
from autopilot.mavlink.px4_modes import custom_mode
from autopilot.mavlink.telemetry import SENSOR_BITS, TelemetrySnapshot
from autopilot.nav.types import MANUAL_MODES, FlightMode
from autopilot.rotation import Vec3, quat_yaw

Encoder = Callable[[MavlinkCodec, TelemetrySnapshot], MAVLinkMessage | None]
_NO_FIX_COG = 65535  # GPS course over ground "unknown"


def _ms(s: TelemetrySnapshot) -> int:
    return (s.time_boot_us // 1000) & 0xFFFFFFFF


def _geodetic(s: TelemetrySnapshot, pos_enu_m: Vec3) -> Vec3 | None:
    """(lat, lon, alt AMSL) of a local point, if the origin is known."""
    return None if s.frame is None else s.frame.enu_to_geodetic(*pos_enu_m)


def _alt_amsl(s: TelemetrySnapshot, pos_enu_m: Vec3) -> float:
    where = _geodetic(s, pos_enu_m)
    return where[2] if where is not None else 0.0


def _home_z(s: TelemetrySnapshot) -> float:
    return s.home.pos_enu_m[2] if s.home is not None else 0.0


def _course_cdeg(vn: float, ve: float) -> int:
    """Course over ground [cdeg] of a NED velocity, or "unknown" when hardly moving."""
    if math.hypot(vn, ve) <= 0.05:
        return _NO_FIX_COG
    return round(math.degrees(math.atan2(ve, vn)) % 360.0 * 100.0) % 36000


def event_severity(text: str) -> int:
    """STATUSTEXT severity of a flight event: failsafes critical, warnings warnings, the rest info."""
    if text.startswith(("Failsafe:", "Simulator lost", "Flight terminated", "Disarmed: simulator")):
        return int(m2.MAV_SEVERITY_CRITICAL)
    if text.startswith("Warning:"):
        return int(m2.MAV_SEVERITY_WARNING)
    return int(m2.MAV_SEVERITY_INFO)


def heartbeat(codec: MavlinkCodec, s: TelemetrySnapshot) -> MAVLinkMessage:
    """HEARTBEAT: quadrotor, PX4, custom mode enabled, armed flag, PX4-like auto/guided/stabilize flags."""
    base = m2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | m2.MAV_MODE_FLAG_STABILIZE_ENABLED
    if s.armed:
        base |= m2.MAV_MODE_FLAG_SAFETY_ARMED
    if s.mode in MANUAL_MODES:  # PX4: manual input in the stick modes, guided in POSCTL
        base |= m2.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
        if s.mode is FlightMode.POSCTL:
            base |= m2.MAV_MODE_FLAG_GUIDED_ENABLED
    elif s.mode is FlightMode.OFFBOARD:
        base |= m2.MAV_MODE_FLAG_GUIDED_ENABLED
    else:
        base |= m2.MAV_MODE_FLAG_AUTO_ENABLED | m2.MAV_MODE_FLAG_GUIDED_ENABLED
    status = m2.MAV_STATE_ACTIVE if s.armed else m2.MAV_STATE_STANDBY
    if s.terminated:
        status = m2.MAV_STATE_FLIGHT_TERMINATION
    elif s.failsafe or s.sensors_lost:
        status = m2.MAV_STATE_CRITICAL  # PX4: a failsafe in force, or the sensors gone
    return codec.mav.heartbeat_encode(
        m2.MAV_TYPE_QUADROTOR, m2.MAV_AUTOPILOT_PX4, base, custom_mode(s.mode), status
    )


def sys_status(codec: MavlinkCodec, s: TelemetrySnapshot) -> MAVLinkMessage:
    """SYS_STATUS: sensors present and healthy, pre-arm check, loop load, battery."""
    present = SENSOR_BITS | m2.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
    health = s.sensors_healthy | m2.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
    present |= m2.MAV_SYS_STATUS_PREARM_CHECK  # PX4 always reports the check; healthy = would arm
    if s.prearm_ok:
        health |= m2.MAV_SYS_STATUS_PREARM_CHECK
    if s.fence_enabled:
        present |= m2.MAV_SYS_STATUS_GEOFENCE
    if not s.fence_breached:  # MAVProxy says "fence breach" when the health bit is clear, fence or not
        health |= m2.MAV_SYS_STATUS_GEOFENCE
    if s.rc is not None:  # stick input seen: an RC receiver (MAVSDK's rc_status reads this bit)
        present |= m2.MAV_SYS_STATUS_SENSOR_RC_RECEIVER
        if s.rc_fresh:
            health |= m2.MAV_SYS_STATUS_SENSOR_RC_RECEIVER
    load = min(1000, round(10.0 * s.loop.late_p99_us / max(1.0, s.loop.period_us) * 100.0))
    return codec.mav.sys_status_encode(
        present, present, health, load, round(s.battery_voltage_v * 1000.0), -1,
        round(100.0 * s.battery_remaining), 0, 0, 0, 0, 0, 0,
    )  # fmt: skip


def extended_sys_state(codec: MavlinkCodec, s: TelemetrySnapshot) -> MAVLinkMessage:
    """EXTENDED_SYS_STATE: the landed state."""
    return codec.mav.extended_sys_state_encode(m2.MAV_VTOL_STATE_UNDEFINED, int(s.landed))


def home_position(codec: MavlinkCodec, s: TelemetrySnapshot) -> MAVLinkMessage | None:
    """HOME_POSITION, once home and the origin are known."""
    if s.home is None:
        return None
    where = _geodetic(s, s.home.pos_enu_m)
    if where is None:
        return None
    x, y, z = enu_to_ned(s.home.pos_enu_m)
    half = 0.5 * s.home.yaw_rad
    q_home = q_enu_flu_to_ned_frd((math.cos(half), 0.0, 0.0, math.sin(half)))
    return codec.mav.home_position_encode(
        round(where[0] * 1e7), round(where[1] * 1e7), round(where[2] * 1000.0), x, y, z, list(q_home),
        0.0, 0.0, 0.0, s.time_boot_us,
    )  # fmt: skip


def _wire_outputs(s: TelemetrySnapshot) -> tuple[float, float, float, float]:
    return seed_to_wire(s.airframe, s.rotor_norm) if s.armed else (0.0, 0.0, 0.0, 0.0)


def servo_output_raw(codec: MavlinkCodec, s: TelemetrySnapshot) -> MAVLinkMessage:
    """SERVO_OUTPUT_RAW: the motors as 1000-2000 µs PWM in wire order."""
    pwm = [round(1000 + 1000 * min(1.0, max(0.0, v))) if s.armed else 1000 for v in _wire_outputs(s)]
    return codec.mav.servo_output_raw_encode(s.time_boot_us & 0xFFFFFFFF, 0, *pwm, 0, 0, 0, 0)


def actuator_output_status(codec: MavlinkCodec, s: TelemetrySnapshot) -> MAVLinkMessage:
    """ACTUATOR_OUTPUT_STATUS: the motors in [0, 1] in wire order."""
    return codec.mav.actuator_output_status_encode(s.time_boot_us, 4, [*_wire_outputs(s)] + [0.0] * 28)


def battery_status(codec: MavlinkCodec, s: TelemetrySnapshot) -> MAVLinkMessage:
    """BATTERY_STATUS of the nominal pack (:mod:`autopilot.battery`)."""
    cells = [round(s.battery_voltage_v * 1000.0)] + [65535] * 9
    return codec.mav.battery_status_encode(
        0, m2.MAV_BATTERY_FUNCTION_ALL, m2.MAV_BATTERY_TYPE_LIPO, 32767, cells, -1, -1, -1,
        round(100.0 * s.battery_remaining),
    )  # fmt: skip


def gps_raw_int(codec: MavlinkCodec, s: TelemetrySnapshot) -> MAVLinkMessage | None:
    """GPS_RAW_INT of the last fix."""
    gps = s.gps
    if gps is None:
        return None
    vn, ve, _ = enu_to_ned(gps.vel_enu_m_s)
    speed = math.hypot(vn, ve)
    return codec.mav.gps_raw_int_encode(
        gps.timestamp_us, gps.fix_type, round(gps.lat_deg * 1e7), round(gps.lon_deg * 1e7),
        round(gps.alt_amsl_m * 1000.0), min(65535, round(gps.eph_m * 100)),
        min(65535, round(gps.epv_m * 100)), min(65535, round(speed * 100)), _course_cdeg(vn, ve),
        gps.satellites,
    )  # fmt: skip


def attitude(codec: MavlinkCodec, s: TelemetrySnapshot) -> MAVLinkMessage | None:
    """ATTITUDE: NED roll, pitch, yaw and FRD rates."""
    st = s.state
    if st is None:
        return None
    roll, pitch, yaw = quat_to_ned_euler(st.q_enu_flu)
    return codec.mav.attitude_encode(_ms(s), roll, pitch, yaw, *flu_to_frd(st.rate_flu_rad_s))


def attitude_quaternion(codec: MavlinkCodec, s: TelemetrySnapshot) -> MAVLinkMessage | None:
    """ATTITUDE_QUATERNION: body FRD → NED and FRD rates."""
    st = s.state
    if st is None:
        return None
    p, q, r = flu_to_frd(st.rate_flu_rad_s)
    return codec.mav.attitude_quaternion_encode(
        _ms(s), *q_enu_flu_to_ned_frd(st.q_enu_flu), p, q, r, [0.0] * 4
    )


def local_position_ned(codec: MavlinkCodec, s: TelemetrySnapshot) -> MAVLinkMessage | None:
    """LOCAL_POSITION_NED about the estimator's origin."""
    st = s.state
    if st is None:
        return None
    return codec.mav.local_position_ned_encode(_ms(s), *enu_to_ned(st.pos_enu_m), *enu_to_ned(st.vel_enu_m_s))


def vfr_hud(codec: MavlinkCodec, s: TelemetrySnapshot) -> MAVLinkMessage | None:
    """VFR_HUD: ground speed, heading, throttle, altitude AMSL, climb rate."""
    st = s.state
    if st is None:
        return None
    vx, vy, vz = enu_to_ned(st.vel_enu_m_s)
    speed = math.hypot(vx, vy)
    return codec.mav.vfr_hud_encode(
        speed, speed, round(heading_deg(quat_yaw(st.q_enu_flu))), round(100.0 * s.thrust_norm),
        _alt_amsl(s, st.pos_enu_m), -vz,
    )  # fmt: skip


def altitude(codec: MavlinkCodec, s: TelemetrySnapshot) -> MAVLinkMessage | None:
    """ALTITUDE: AMSL, local (NED z negated) and above home."""
    st = s.state
    if st is None:
        return None
    amsl = _alt_amsl(s, st.pos_enu_m)
    above_home = st.pos_enu_m[2] - _home_z(s)
    return codec.mav.altitude_encode(s.time_boot_us, amsl, amsl, st.pos_enu_m[2], above_home, above_home, 0.0)


def global_position_int(codec: MavlinkCodec, s: TelemetrySnapshot) -> MAVLinkMessage | None:
    """GLOBAL_POSITION_INT, once the origin is known."""
    st = s.state
    if st is None:
        return None
    where = _geodetic(s, st.pos_enu_m)
    if where is None:
        return None
    vx, vy, vz = enu_to_ned(st.vel_enu_m_s)
    return codec.mav.global_position_int_encode(
        _ms(s), round(where[0] * 1e7), round(where[1] * 1e7), round(where[2] * 1000.0),
        round((st.pos_enu_m[2] - _home_z(s)) * 1000.0), round(vx * 100), round(vy * 100), round(vz * 100),
        round(heading_deg(quat_yaw(st.q_enu_flu)) * 100.0) % 36000,
    )  # fmt: skip


def rc_channels(codec: MavlinkCodec, s: TelemetrySnapshot) -> MAVLinkMessage | None:
    """RC_CHANNELS: the sticks' channels (:func:`autopilot.mavlink.manual.rc_channels`)."""
    return manual.rc_channels(codec, _ms(s), s.rc, fresh=s.rc_fresh)


def position_target_local_ned(codec: MavlinkCodec, s: TelemetrySnapshot) -> MAVLinkMessage | None:
    """POSITION_TARGET_LOCAL_NED: the trajectory setpoint the position loop follows."""
    if s.state is None or s.setpoint is None:
        return None
    sp = s.setpoint
    mask = 0
    parts: list[float] = []
    for k, v in enumerate((sp.pos_enu_m, sp.vel_enu_m_s, sp.acc_enu_m_s2)):
        if v is None:
            mask |= 0b111 << (3 * k)
            parts += (0.0, 0.0, 0.0)
        else:
            parts += enu_to_ned(v)
    return codec.mav.position_target_local_ned_encode(
        _ms(s),
        m2.MAV_FRAME_LOCAL_NED,
        mask,
        *parts,
        yaw_enu_to_ned(sp.yaw_rad),
        yaw_rate_enu_to_ned(sp.yaw_rate_rad_s),
    )


def attitude_target(codec: MavlinkCodec, s: TelemetrySnapshot) -> MAVLinkMessage | None:
    """ATTITUDE_TARGET: the desired attitude and collective thrust (body rates ignored)."""
    qd = s.attitude_q_enu_flu_d
    if s.state is None or qd is None:
        return None
    return codec.mav.attitude_target_encode(
        _ms(s), 0b111, list(q_enu_flu_to_ned_frd(qd)), 0.0, 0.0, 0.0, s.thrust_norm
    )


_ESTIMATOR_FLAGS = (
    m2.ESTIMATOR_ATTITUDE | m2.ESTIMATOR_VELOCITY_HORIZ | m2.ESTIMATOR_VELOCITY_VERT
    | m2.ESTIMATOR_POS_HORIZ_REL | m2.ESTIMATOR_POS_HORIZ_ABS | m2.ESTIMATOR_POS_VERT_ABS
)  # fmt: skip


def estimator_status(codec: MavlinkCodec, s: TelemetrySnapshot) -> MAVLinkMessage | None:
    """ESTIMATOR_STATUS: what the estimate is good for, and its horizontal accuracy."""
    if s.state is None:
        return None
    return codec.mav.estimator_status_encode(
        s.time_boot_us, _ESTIMATOR_FLAGS, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, s.pos_std_m, s.pos_std_m
    )


def loop_health_values(codec: MavlinkCodec, s: TelemetrySnapshot) -> list[MAVLinkMessage]:
    """The controller's loop-health figures as NAMED_VALUE_FLOAT (documented in the README).

    ``LOOP_P50``, ``LOOP_P99``, ``LOOP_MAX`` tick lateness [µs]; ``LOOP_OVR`` overruns; ``LOOP_STALL`` stalls.
    """
    t_ms = _ms(s)
    lp = s.loop
    return [
        codec.mav.named_value_float_encode(t_ms, name.encode(), value)
        for name, value in (
            ("LOOP_P50", lp.late_p50_us),
            ("LOOP_P99", lp.late_p99_us),
            ("LOOP_MAX", lp.late_max_us),
            ("LOOP_OVR", float(lp.overruns)),
            ("LOOP_STALL", float(lp.stalls)),
        )
    ]


ENCODERS: dict[int, Encoder] = {
    m2.MAVLINK_MSG_ID_SYS_STATUS: sys_status,
    m2.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: extended_sys_state,
    m2.MAVLINK_MSG_ID_HOME_POSITION: home_position,
    m2.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: servo_output_raw,
    m2.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS: actuator_output_status,
    m2.MAVLINK_MSG_ID_BATTERY_STATUS: battery_status,
    m2.MAVLINK_MSG_ID_GPS_RAW_INT: gps_raw_int,
    m2.MAVLINK_MSG_ID_ATTITUDE: attitude,
    m2.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: attitude_quaternion,
    m2.MAVLINK_MSG_ID_LOCAL_POSITION_NED: local_position_ned,
    m2.MAVLINK_MSG_ID_VFR_HUD: vfr_hud,
    m2.MAVLINK_MSG_ID_ALTITUDE: altitude,
    m2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: global_position_int,
    m2.MAVLINK_MSG_ID_RC_CHANNELS: rc_channels,
    m2.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: position_target_local_ned,
    m2.MAVLINK_MSG_ID_ATTITUDE_TARGET: attitude_target,
    m2.MAVLINK_MSG_ID_ESTIMATOR_STATUS: estimator_status,
}
"""Message id → its encoder, for every single-message stream."""
