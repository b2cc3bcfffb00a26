"""Telemetry: what the vehicle reports, as one typed snapshot, and the default stream rates.

:func:`snapshot_of` takes the :class:`TelemetrySnapshot` of the flight core once per poll; the
encoders of :mod:`autopilot.mavlink.encoders` turn it into MAVLink messages, one function each.

Stream defaults follow PX4's SITL GCS link (``mavlink start -m ... -r``): attitude and positions fast,
status messages at 1 Hz. :data:`DEFAULT_STREAMS_HZ` is the table; SET_MESSAGE_INTERVAL changes it.
"""

from __future__ import annotations

from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink2

from autopilot.airframe import Frame
from autopilot.core import FlightCore
from autopilot.geodesy import LocalFrame
from autopilot.health import LoopHealthReport
from autopilot.messages import GpsSample, TrajectorySetpoint, VehicleState
from autopilot.nav.failsafe import Action
from autopilot.nav.manual_input import ManualInput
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
    m2.MAVLINK_MSG_ID_RC_CHANNELS: 5.0,  # PX4 GCS link: 5 Hz (sent once stick input has come)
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
        failsafe: a failsafe action (Hold or worse) is in force.
        sensors_lost: the simulator's data stopped (the wall-clock watchdog).
        terminated: flight termination is in force.
        fence_enabled: a geofence is configured (zones or a distance limit).
        fence_breached: the position is outside the geofence.
        rc: the latest stick reading (None: none since boot).
        rc_fresh: that reading is within ``COM_RC_LOSS_T``.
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
    failsafe: bool = False
    sensors_lost: bool = False
    terminated: bool = False
    fence_enabled: bool = False
    fence_breached: bool = False
    rc: ManualInput | None = None
    rc_fresh: bool = False


def snapshot_of(
    core: FlightCore, *, now_us: int, sim_healthy: bool, loop: LoopHealthReport
) -> TelemetrySnapshot:
    """The snapshot of ``core`` at ``now_us`` [µs, the loop's clock]; ``sim_healthy``: the simulator
    link is up (the sensors are then reported healthy); ``loop``: the control loop's health."""
    nav = core.navigator
    state = core.state()
    att_sp = core.att_sp
    c = nav.commander
    healthy = core.health(now_us)
    sensors = SENSOR_BITS if (state is not None and sim_healthy and healthy.sensors_ok) else 0
    if not healthy.estimate_ok:
        sensors &= ~mavlink2.MAV_SYS_STATUS_SENSOR_GPS
    valid = core.sensor_validity.valid(core.sensor_time_us)  # each sensor's own readings (E4)
    if not valid.imu:
        sensors &= ~(mavlink2.MAV_SYS_STATUS_SENSOR_3D_GYRO | mavlink2.MAV_SYS_STATUS_SENSOR_3D_ACCEL)
    if not valid.mag:
        sensors &= ~mavlink2.MAV_SYS_STATUS_SENSOR_3D_MAG
    if not valid.baro:
        sensors &= ~mavlink2.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    params = core.params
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
        sensors_healthy=sensors,
        prearm_ok=sim_healthy and not nav.armed and c.prearm_check(now_us, state) is None,
        battery_voltage_v=core.battery.voltage_v,
        battery_remaining=core.battery.remaining,
        loop=loop,
        failsafe=c.decision.action > Action.WARN,
        sensors_lost=not healthy.sensors_ok,
        terminated=c.terminated,
        fence_enabled=bool(c.geofence.zones)
        or params.get("GF_MAX_HOR_DIST") > 0.0
        or params.get("GF_MAX_VER_DIST") > 0.0,
        fence_breached=c.fence_breach is not None,
        rc=nav.manual.latest,
        rc_fresh=nav.sticks(now_us) is not None,
    )
