"""Telemetry: the vehicle's state as MAVLink messages (pure builders over a typed snapshot).

Everything here converts from the project's frames (ENU/FLU, seed rotor numbering) to MAVLink's
(NED/FRD, wire motor order) through :mod:`autopilot.mavlink.frames`, and from local ENU to WGS-84
through :class:`autopilot.geodesy.LocalFrame` around the estimator's origin.

Stream defaults follow PX4's SITL GCS link (``mavlink start -m ... -r``): attitude and positions fast,
status messages at 1 Hz. :data:`DEFAULT_STREAMS_HZ` is the table; SET_MESSAGE_INTERVAL changes it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink2

from autopilot.airframe import Frame
from autopilot.core import FlightCore
from autopilot.geodesy import LocalFrame
from autopilot.health import LoopHealthReport
from autopilot.mavlink.codec import MavlinkCodec, MAVLinkMessage
from autopilot.mavlink.frames import (
    enu_to_ned,
    flu_to_frd,
    heading_deg,
    q_enu_flu_to_ned_frd,
    quat_to_ned_euler,
    seed_to_wire,
)
from autopilot.mavlink.px4_modes import custom_mode
from autopilot.messages import GpsSample, TrajectorySetpoint, VehicleState
from autopilot.nav.types import FlightMode, Home, LandedState

m2 = mavlink2

# message id → default rate [Hz] on a link (PX4 SITL GCS link rates, lowered where PX4 streams 50 Hz)
DEFAULT_STREAMS_HZ: dict[int, float] = {
    m2.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
    m2.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1.0,
    m2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 10.0,
    m2.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 10.0,
    m2.MAVLINK_MSG_ID_ATTITUDE: 20.0,
    m2.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: 20.0,
    m2.MAVLINK_MSG_ID_GPS_RAW_INT: 5.0,
    m2.MAVLINK_MSG_ID_VFR_HUD: 4.0,
    m2.MAVLINK_MSG_ID_ALTITUDE: 1.0,
    m2.MAVLINK_MSG_ID_BATTERY_STATUS: 1.0,
    m2.MAVLINK_MSG_ID_HOME_POSITION: 0.5,
    m2.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: 10.0,
    m2.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS: 2.0,
    m2.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: 10.0,
    m2.MAVLINK_MSG_ID_ATTITUDE_TARGET: 10.0,
    m2.MAVLINK_MSG_ID_ESTIMATOR_STATUS: 1.0,
    m2.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT: 1.0,
}

SENSOR_BITS = (
    m2.MAV_SYS_STATUS_SENSOR_3D_GYRO
    | m2.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | m2.MAV_SYS_STATUS_SENSOR_3D_MAG
    | m2.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    | m2.MAV_SYS_STATUS_SENSOR_GPS
)


@dataclass(frozen=True, slots=True)
class TelemetrySnapshot:
    """Everything telemetry reports, taken once per poll by the process wiring.

    Attributes:
        time_boot_us: time since the autopilot started, on its clock [µs].
        state: estimate (None until aligned).
        frame: geodetic frame of the local origin (None until the origin is known).
        home: home in the local frame (None until armed once or set).
        armed: motors armed.
        mode: flight mode.
        landed: landed state.
        gps: last GNSS sample (None before the first).
        rotor_norm: per-rotor ω/ω_max in seed numbering.
        airframe: + or X (for the wire motor order).
        setpoint: last trajectory setpoint given to the cascade.
        attitude_q_enu_flu_d: last desired attitude (None when not flying).
        thrust_norm: collective thrust command over maximum thrust, in [0, 1].
        sensors_healthy: bit set of healthy ``MAV_SYS_STATUS_SENSOR`` bits.
        prearm_ok: arming would be accepted now.
        battery_voltage_v: battery voltage [V].
        battery_remaining: remaining charge in [0, 1].
        loop: health of the attitude loop.
        pos_std_m: horizontal position standard deviation of the estimate [m].
        mission_seq: current mission item.
        mission_total: number of mission items.
        mission_state: MISSION_STATE value.
    """

    time_boot_us: int
    state: VehicleState | None
    frame: LocalFrame | None
    home: Home | None
    armed: bool
    mode: FlightMode
    landed: LandedState
    gps: GpsSample | None
    rotor_norm: tuple[float, float, float, float]
    airframe: Frame
    setpoint: TrajectorySetpoint | None
    attitude_q_enu_flu_d: tuple[float, float, float, float] | None
    thrust_norm: float
    sensors_healthy: int
    prearm_ok: bool
    battery_voltage_v: float
    battery_remaining: float
    loop: LoopHealthReport
    pos_std_m: float = 0.0
    mission_seq: int = 0
    mission_total: int = 0
    mission_state: int = 1


def snapshot_of(
    core: FlightCore, *, now_us: int, sim_healthy: bool, loop: LoopHealthReport
) -> TelemetrySnapshot:
    """The snapshot of ``core`` at ``now_us`` [µs, the loop's clock]; ``sim_healthy``: the simulator
    link is up (the sensors are then reported healthy); ``loop``: the control loop's health."""
    nav = core.navigator
    state = core.state()
    att_sp = core.att_sp
    return TelemetrySnapshot(
        time_boot_us=core.time_boot_us(now_us),
        state=state,
        frame=core.local_frame(),
        home=nav.home,
        armed=nav.armed,
        mode=nav.mode,
        landed=nav.landed,
        gps=core.gps,
        rotor_norm=core.rotor_norm,
        airframe=core.vehicle.frame,
        setpoint=core.last_sp if nav.armed else None,
        attitude_q_enu_flu_d=att_sp.q_enu_flu_d if att_sp is not None and nav.armed else None,
        thrust_norm=core.thrust_norm,
        sensors_healthy=SENSOR_BITS if (state is not None and sim_healthy) else 0,
        prearm_ok=state is not None and sim_healthy and not nav.armed,
        battery_voltage_v=core.battery.voltage_v,
        battery_remaining=core.battery.remaining,
        loop=loop,
    )


def _ms(s: TelemetrySnapshot) -> int:
    return (s.time_boot_us // 1000) & 0xFFFFFFFF


def heartbeat(codec: MavlinkCodec, s: TelemetrySnapshot) -> MAVLinkMessage:
    """HEARTBEAT: quadrotor, PX4, custom mode enabled, armed flag, PX4-like auto/guided/stabilize flags."""
    base = m2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | m2.MAV_MODE_FLAG_STABILIZE_ENABLED
    if s.armed:
        base |= m2.MAV_MODE_FLAG_SAFETY_ARMED
    if s.mode in (FlightMode.POSCTL, FlightMode.OFFBOARD):
        base |= m2.MAV_MODE_FLAG_GUIDED_ENABLED
    else:
        base |= m2.MAV_MODE_FLAG_AUTO_ENABLED | m2.MAV_MODE_FLAG_GUIDED_ENABLED
    status = m2.MAV_STATE_ACTIVE if s.armed else m2.MAV_STATE_STANDBY
    return codec.mav.heartbeat_encode(
        m2.MAV_TYPE_QUADROTOR, m2.MAV_AUTOPILOT_PX4, base, custom_mode(s.mode), status
    )


def geodetic(
    s: TelemetrySnapshot, pos_enu_m: tuple[float, float, float]
) -> tuple[float, float, float] | None:
    """(lat, lon, alt AMSL) of a local point, if the origin is known."""
    return None if s.frame is None else s.frame.enu_to_geodetic(*pos_enu_m)


def build(codec: MavlinkCodec, msg_id: int, s: TelemetrySnapshot) -> MAVLinkMessage | None:
    """The message ``msg_id`` for this snapshot, or None when there is nothing to say yet."""
    mav = codec.mav
    t_ms = _ms(s)
    st = s.state
    if msg_id == m2.MAVLINK_MSG_ID_SYS_STATUS:
        present = SENSOR_BITS | m2.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
        health = s.sensors_healthy | m2.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
        if s.prearm_ok:
            present |= m2.MAV_SYS_STATUS_PREARM_CHECK
            health |= m2.MAV_SYS_STATUS_PREARM_CHECK
        load = min(1000, round(10.0 * s.loop.late_p99_us / max(1.0, s.loop.period_us) * 100.0))
        return mav.sys_status_encode(
            present, present, health, load, round(s.battery_voltage_v * 1000.0), -1,
            round(100.0 * s.battery_remaining), 0, 0, 0, 0, 0, 0,
        )  # fmt: skip
    if msg_id == m2.MAVLINK_MSG_ID_EXTENDED_SYS_STATE:
        return mav.extended_sys_state_encode(m2.MAV_VTOL_STATE_UNDEFINED, int(s.landed))
    if msg_id == m2.MAVLINK_MSG_ID_HOME_POSITION:
        if s.home is None:
            return None
        where = geodetic(s, s.home.pos_enu_m)
        if where is None:
            return None
        x, y, z = enu_to_ned(s.home.pos_enu_m)
        q_home = q_enu_flu_to_ned_frd(
            (math.cos(0.5 * s.home.yaw_rad), 0.0, 0.0, math.sin(0.5 * s.home.yaw_rad))
        )
        return mav.home_position_encode(
            round(where[0] * 1e7), round(where[1] * 1e7), round(where[2] * 1000.0), x, y, z, list(q_home),
            0.0, 0.0, 0.0, s.time_boot_us,
        )  # fmt: skip
    if msg_id == m2.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW:
        wire = seed_to_wire(s.airframe, s.rotor_norm) if s.armed else (0.0, 0.0, 0.0, 0.0)
        pwm = [round(1000 + 1000 * min(1.0, max(0.0, v))) if s.armed else 1000 for v in wire]
        return mav.servo_output_raw_encode(s.time_boot_us & 0xFFFFFFFF, 0, *pwm, 0, 0, 0, 0)
    if msg_id == m2.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS:
        wire = seed_to_wire(s.airframe, s.rotor_norm) if s.armed else (0.0, 0.0, 0.0, 0.0)
        return mav.actuator_output_status_encode(s.time_boot_us, 4, [*wire] + [0.0] * 28)
    if msg_id == m2.MAVLINK_MSG_ID_BATTERY_STATUS:
        mv = round(s.battery_voltage_v * 1000.0)
        cells = [mv] + [65535] * 9
        return mav.battery_status_encode(
            0, m2.MAV_BATTERY_FUNCTION_ALL, m2.MAV_BATTERY_TYPE_LIPO, 32767, cells, -1, -1, -1,
            round(100.0 * s.battery_remaining),
        )  # fmt: skip
    if msg_id == m2.MAVLINK_MSG_ID_MISSION_CURRENT:
        return mav.mission_current_encode(s.mission_seq, s.mission_total, s.mission_state, 0)
    if msg_id == m2.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT:
        return None  # several values: see loop_health_values
    if msg_id == m2.MAVLINK_MSG_ID_GPS_RAW_INT:
        gps = s.gps
        if gps is None:
            return None
        vn, ve, _ = enu_to_ned(gps.vel_enu_m_s)
        speed = math.hypot(vn, ve)
        cog = round(math.degrees(math.atan2(ve, vn)) % 360.0 * 100.0) % 36000 if speed > 0.05 else 65535
        return mav.gps_raw_int_encode(
            gps.timestamp_us, gps.fix_type, round(gps.lat_deg * 1e7), round(gps.lon_deg * 1e7),
            round(gps.alt_amsl_m * 1000.0), min(65535, round(gps.eph_m * 100)),
            min(65535, round(gps.epv_m * 100)), min(65535, round(speed * 100)), cog, gps.satellites,
        )  # fmt: skip
    if st is None:
        return None
    roll, pitch, yaw = quat_to_ned_euler(st.q_enu_flu)
    p, q, r = flu_to_frd(st.rate_flu_rad_s)
    if msg_id == m2.MAVLINK_MSG_ID_ATTITUDE:
        return mav.attitude_encode(t_ms, roll, pitch, yaw, p, q, r)
    if msg_id == m2.MAVLINK_MSG_ID_ATTITUDE_QUATERNION:
        return mav.attitude_quaternion_encode(t_ms, *q_enu_flu_to_ned_frd(st.q_enu_flu), p, q, r, [0.0] * 4)
    x, y, z = enu_to_ned(st.pos_enu_m)
    vx, vy, vz = enu_to_ned(st.vel_enu_m_s)
    if msg_id == m2.MAVLINK_MSG_ID_LOCAL_POSITION_NED:
        return mav.local_position_ned_encode(t_ms, x, y, z, vx, vy, vz)
    home_z = s.home.pos_enu_m[2] if s.home is not None else 0.0
    if msg_id == m2.MAVLINK_MSG_ID_VFR_HUD:
        speed = math.hypot(vx, vy)
        return mav.vfr_hud_encode(
            speed, speed, round(heading_deg(quat_to_euler_yaw(st))), round(100.0 * s.thrust_norm),
            geodetic_alt(s, st), -vz,
        )  # fmt: skip
    if msg_id == m2.MAVLINK_MSG_ID_ALTITUDE:
        amsl = geodetic_alt(s, st)
        return mav.altitude_encode(
            s.time_boot_us, amsl, amsl, -z, st.pos_enu_m[2] - home_z, st.pos_enu_m[2] - home_z, 0.0
        )
    if msg_id == m2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT:
        where = geodetic(s, st.pos_enu_m)
        if where is None:
            return None
        return mav.global_position_int_encode(
            t_ms, round(where[0] * 1e7), round(where[1] * 1e7), round(where[2] * 1000.0),
            round((st.pos_enu_m[2] - home_z) * 1000.0), round(vx * 100), round(vy * 100), round(vz * 100),
            round(heading_deg(quat_to_euler_yaw(st)) * 100.0) % 36000,
        )  # fmt: skip
    if msg_id == m2.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED:
        sp = s.setpoint
        if sp is None:
            return None
        mask = 0
        px, py, pz = enu_to_ned(sp.pos_enu_m) if sp.pos_enu_m is not None else (0.0, 0.0, 0.0)
        if sp.pos_enu_m is None:
            mask |= 0b111
        svx, svy, svz = enu_to_ned(sp.vel_enu_m_s) if sp.vel_enu_m_s is not None else (0.0, 0.0, 0.0)
        if sp.vel_enu_m_s is None:
            mask |= 0b111000
        ax, ay, az = enu_to_ned(sp.acc_enu_m_s2) if sp.acc_enu_m_s2 is not None else (0.0, 0.0, 0.0)
        if sp.acc_enu_m_s2 is None:
            mask |= 0b111000000
        yaw_ned = math.pi / 2.0 - sp.yaw_rad
        return mav.position_target_local_ned_encode(
            t_ms, m2.MAV_FRAME_LOCAL_NED, mask, px, py, pz, svx, svy, svz, ax, ay, az,
            math.remainder(yaw_ned, 2 * math.pi), -sp.yaw_rate_rad_s,
        )  # fmt: skip
    if msg_id == m2.MAVLINK_MSG_ID_ATTITUDE_TARGET:
        qd = s.attitude_q_enu_flu_d
        if qd is None:
            return None
        return mav.attitude_target_encode(
            t_ms, 0b111, list(q_enu_flu_to_ned_frd(qd)), 0.0, 0.0, 0.0, s.thrust_norm
        )
    if msg_id == m2.MAVLINK_MSG_ID_ESTIMATOR_STATUS:
        flags = (
            m2.ESTIMATOR_ATTITUDE | m2.ESTIMATOR_VELOCITY_HORIZ | m2.ESTIMATOR_VELOCITY_VERT
            | m2.ESTIMATOR_POS_HORIZ_REL | m2.ESTIMATOR_POS_HORIZ_ABS | m2.ESTIMATOR_POS_VERT_ABS
        )  # fmt: skip
        return mav.estimator_status_encode(
            s.time_boot_us, flags, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, s.pos_std_m, s.pos_std_m
        )
    return None


def geodetic_alt(s: TelemetrySnapshot, st: VehicleState) -> float:
    """AMSL altitude of the estimate (0 while the origin is unknown)."""
    where = geodetic(s, st.pos_enu_m)
    return where[2] if where is not None else 0.0


def quat_to_euler_yaw(st: VehicleState) -> float:
    """ENU yaw of the estimate [rad]."""
    w, x, y, z = st.q_enu_flu
    return math.atan2(2.0 * (x * y + w * z), 1.0 - 2.0 * (y * y + z * z))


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
