"""The telemetry encoders of ``autopilot.mavlink.encoders`` on snapshots we build: None when there is
nothing to say, and the wire values (NED/FRD, wire motor order, PX4 modes) for a known state. Every
message goes through the wire (encode, then decode by a GCS codec), so the values are float32 and
integer fields as a ground station reads them. Frame vectors are the shared ones
(``shared/docs/frames-and-wiring.md`` §1-2); geodetic positions are checked against pymap3d."""

from __future__ import annotations

import dataclasses
import math

import pymap3d
import pytest
from pymavlink.dialects.v20 import common as m2

from autopilot.airframe import Frame
from autopilot.geodesy import LocalFrame
from autopilot.health import LoopHealthReport
from autopilot.mavlink.codec import MavlinkCodec, MAVLinkMessage
from autopilot.mavlink.encoders import ENCODERS, heartbeat, loop_health_values
from autopilot.mavlink.frames import WIRE_TO_SEED
from autopilot.mavlink.telemetry import DEFAULT_STREAMS_HZ, SENSOR_BITS, TelemetrySnapshot
from autopilot.messages import GpsSample, TrajectorySetpoint, VehicleState
from autopilot.nav.types import FlightMode, Home, LandedState
from autopilot.rotation import euler_to_quat
from tests.unit.vehicle_bench import VehicleBench

ORIGIN = (47.397742, 8.545594, 488.0)
VEHICLE = MavlinkCodec(1, 1)
GCS = MavlinkCodec(255, 190)
LOOP = LoopHealthReport(ticks=5000, late_p50_us=15.0, late_p99_us=80.0, late_max_us=950.0, overruns=2,
                        stalls=1, period_us=4000)  # fmt: skip
SEED_ROTORS = (0.1, 0.2, 0.3, 0.4)
# 10 m north, 5 m east, 3 m up; 2 m/s north, 1 m/s east, sinking 0.5 m/s; nose north, rolled right 0.2 rad
STATE = VehicleState(
    timestamp_us=7_000_000,
    pos_enu_m=(5.0, 10.0, 3.0),
    vel_enu_m_s=(1.0, 2.0, -0.5),
    q_enu_flu=euler_to_quat(0.2, 0.0, math.pi / 2),
    rate_flu_rad_s=(0.1, 0.2, 0.3),
)
HOME = Home((1.0, 2.0, 1.0), math.pi / 2)


def empty(**changes: object) -> TelemetrySnapshot:
    """What a vehicle without estimate, origin, home or fix reports."""
    snap = TelemetrySnapshot(
        time_boot_us=12_345_678, state=None, frame=None, home=None, armed=False, mode=FlightMode.AUTO_LOITER,
        landed=LandedState.ON_GROUND, gps=None, rotor_norm=SEED_ROTORS, airframe=Frame.X, setpoint=None,
        attitude_q_enu_flu_d=None, thrust_norm=0.0, sensors_healthy=0, prearm_ok=False,
        battery_voltage_v=16.2, battery_remaining=0.83, loop=LOOP,
    )  # fmt: skip
    return dataclasses.replace(snap, **changes)


def flying(**changes: object) -> TelemetrySnapshot:
    """The known state, armed in the air, with origin and home."""
    base = {"state": STATE, "frame": LocalFrame(*ORIGIN), "home": HOME, "armed": True,
            "landed": LandedState.IN_AIR, "thrust_norm": 0.47}  # fmt: skip
    return empty(**{**base, **changes})


def wire(msg: MAVLinkMessage | None) -> MAVLinkMessage:
    assert msg is not None
    (back,) = GCS.decode_datagram(VEHICLE.encode(msg))
    return back


def encode(mid: int, snap: TelemetrySnapshot) -> MAVLinkMessage:
    return wire(ENCODERS[mid](VEHICLE, snap))


# --- when there is nothing to say ---------------------------------------------------------------------------

NEEDS_STATE = {
    m2.MAVLINK_MSG_ID_ATTITUDE, m2.MAVLINK_MSG_ID_ATTITUDE_QUATERNION, m2.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
    m2.MAVLINK_MSG_ID_VFR_HUD, m2.MAVLINK_MSG_ID_ALTITUDE, m2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
    m2.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED, m2.MAVLINK_MSG_ID_ATTITUDE_TARGET,
    m2.MAVLINK_MSG_ID_ESTIMATOR_STATUS,
}  # fmt: skip
ALWAYS = {
    m2.MAVLINK_MSG_ID_SYS_STATUS, m2.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, m2.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW,
    m2.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS, m2.MAVLINK_MSG_ID_BATTERY_STATUS,
}  # fmt: skip
OTHERS = {
    m2.MAVLINK_MSG_ID_HOME_POSITION,
    m2.MAVLINK_MSG_ID_GPS_RAW_INT,
    m2.MAVLINK_MSG_ID_RC_CHANNELS,
}  # RC: once sticks came


def test_every_streamed_message_has_one_encoder_of_its_own_id() -> None:
    assert set(ENCODERS) == NEEDS_STATE | ALWAYS | OTHERS
    assert set(ENCODERS) | {m2.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT} == set(DEFAULT_STREAMS_HZ)
    for mid in ALWAYS:
        assert ENCODERS[mid](VEHICLE, empty()).get_msgId() == mid


def test_without_an_estimate_origin_home_or_fix_the_encoders_have_nothing_to_say() -> None:
    snap = empty()
    for mid in NEEDS_STATE | OTHERS:
        assert ENCODERS[mid](VEHICLE, snap) is None, mid
    # an estimate alone: still no global position and no home
    with_state = empty(state=STATE, home=HOME)
    assert ENCODERS[m2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT](VEHICLE, with_state) is None
    assert ENCODERS[m2.MAVLINK_MSG_ID_HOME_POSITION](VEHICLE, with_state) is None
    assert ENCODERS[m2.MAVLINK_MSG_ID_HOME_POSITION](VEHICLE, flying(home=None)) is None
    # no trajectory or attitude setpoint: no targets
    assert ENCODERS[m2.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED](VEHICLE, flying()) is None
    assert ENCODERS[m2.MAVLINK_MSG_ID_ATTITUDE_TARGET](VEHICLE, flying()) is None
    assert ENCODERS[m2.MAVLINK_MSG_ID_ATTITUDE](VEHICLE, with_state) is not None


# --- positions and attitude: NED/FRD ------------------------------------------------------------------------


def test_local_position_ned() -> None:
    msg = encode(m2.MAVLINK_MSG_ID_LOCAL_POSITION_NED, flying())
    assert msg.time_boot_ms == 12_345
    assert (msg.x, msg.y, msg.z) == pytest.approx((10.0, 5.0, -3.0))
    assert (msg.vx, msg.vy, msg.vz) == pytest.approx((2.0, 1.0, 0.5))


def test_attitude_nose_north_rolled_right() -> None:
    msg = encode(m2.MAVLINK_MSG_ID_ATTITUDE, flying())
    assert msg.yaw == pytest.approx(0.0, abs=1e-6)
    assert msg.roll == pytest.approx(0.2, abs=1e-6)  # right wing down is positive in both frames
    assert msg.pitch == pytest.approx(0.0, abs=1e-6)
    assert (msg.rollspeed, msg.pitchspeed, msg.yawspeed) == pytest.approx((0.1, -0.2, -0.3))


@pytest.mark.parametrize(
    ("euler_enu", "q_ned_frd"),
    [
        ((0.0, 0.0, 0.0), (0.707107, 0.0, 0.0, 0.707107)),  # nose east
        ((0.0, 0.0, math.pi / 2), (1.0, 0.0, 0.0, 0.0)),  # nose north
        ((0.1, 0.2, 0.3), (0.796853, 0.099201, -0.050735, 0.593811)),
    ],
)
def test_attitude_quaternion_matches_the_shared_frame_vectors(euler_enu: tuple, q_ned_frd: tuple) -> None:
    state = dataclasses.replace(STATE, q_enu_flu=euler_to_quat(*euler_enu))
    msg = encode(m2.MAVLINK_MSG_ID_ATTITUDE_QUATERNION, flying(state=state))
    assert (msg.q1, msg.q2, msg.q3, msg.q4) == pytest.approx(q_ned_frd, abs=1e-6)
    assert (msg.rollspeed, msg.pitchspeed, msg.yawspeed) == pytest.approx((0.1, -0.2, -0.3))
    roll, pitch, yaw = euler_enu
    att = encode(m2.MAVLINK_MSG_ID_ATTITUDE, flying(state=state))
    assert (att.roll, att.pitch, att.yaw) == pytest.approx((roll, -pitch, math.pi / 2 - yaw), abs=1e-6)


def test_global_position_int_from_the_local_frame_and_relative_to_home() -> None:
    msg = encode(m2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, flying())
    lat, lon, _ = pymap3d.enu2geodetic(5.0, 10.0, 3.0, *ORIGIN)
    assert msg.lat == round(float(lat) * 1e7)
    assert msg.lon == round(float(lon) * 1e7)
    assert msg.alt == pytest.approx((ORIGIN[2] + 3.0) * 1000.0, abs=1)  # mm AMSL
    assert msg.relative_alt == 2000  # 3 m up, home 1 m up
    assert (msg.vx, msg.vy, msg.vz) == (200, 100, 50)  # cm/s NED
    assert msg.hdg == 0  # north
    east = dataclasses.replace(STATE, q_enu_flu=(1.0, 0.0, 0.0, 0.0))
    assert encode(m2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, flying(state=east)).hdg == 9000


def test_vfr_hud_and_altitude() -> None:
    hud = encode(m2.MAVLINK_MSG_ID_VFR_HUD, flying())
    assert hud.groundspeed == pytest.approx(math.sqrt(5.0))
    assert (hud.heading, hud.throttle) == (0, 47)
    assert hud.alt == pytest.approx(ORIGIN[2] + 3.0, abs=1e-3)
    assert hud.climb == pytest.approx(-0.5)
    alt = encode(m2.MAVLINK_MSG_ID_ALTITUDE, flying())
    assert alt.altitude_amsl == pytest.approx(ORIGIN[2] + 3.0, abs=1e-3)
    assert alt.altitude_local == pytest.approx(3.0)
    assert alt.altitude_relative == pytest.approx(2.0)
    no_origin = encode(m2.MAVLINK_MSG_ID_ALTITUDE, flying(frame=None, home=None))
    assert (no_origin.altitude_amsl, no_origin.altitude_relative) == (0.0, pytest.approx(3.0))


def test_home_position() -> None:
    msg = encode(m2.MAVLINK_MSG_ID_HOME_POSITION, flying())
    lat, lon, alt = pymap3d.enu2geodetic(*HOME.pos_enu_m, *ORIGIN)
    assert (msg.latitude, msg.longitude) == (round(float(lat) * 1e7), round(float(lon) * 1e7))
    assert msg.altitude == round(float(alt) * 1000.0)
    assert (msg.x, msg.y, msg.z) == pytest.approx((2.0, 1.0, -1.0))
    assert list(msg.q) == pytest.approx([1.0, 0.0, 0.0, 0.0], abs=1e-6)  # armed facing north


# --- targets ------------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("fields", "mask"),
    [
        ({"pos_enu_m": (1.0, 2.0, 3.0)}, 0b111_111_000),
        ({"pos_enu_m": (1.0, 2.0, 3.0), "vel_enu_m_s": (0.5, 0.0, 0.0)}, 0b111_000_000),
        ({"vel_enu_m_s": (0.5, 0.0, 0.0), "acc_enu_m_s2": (0.0, 0.1, 0.0)}, 0b000_000_111),
        ({"pos_enu_m": (1.0, 2.0, 3.0), "vel_enu_m_s": (0, 0, 0), "acc_enu_m_s2": (0, 0, 1)}, 0),
        ({}, 0b111_111_111),
    ],
)
def test_position_target_type_mask_says_which_parts_are_set(fields: dict, mask: int) -> None:
    sp = TrajectorySetpoint(0, yaw_rad=math.pi / 2, yaw_rate_rad_s=0.2, **fields)
    msg = encode(m2.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED, flying(setpoint=sp))
    assert msg.type_mask == mask
    assert msg.coordinate_frame == m2.MAV_FRAME_LOCAL_NED
    assert (msg.yaw, msg.yaw_rate) == pytest.approx((0.0, -0.2))
    if "pos_enu_m" in fields:
        assert (msg.x, msg.y, msg.z) == pytest.approx((2.0, 1.0, -3.0))
    if "vel_enu_m_s" in fields:
        assert msg.vy == pytest.approx(fields["vel_enu_m_s"][0])  # east
    if "acc_enu_m_s2" in fields:
        ae, an, au = fields["acc_enu_m_s2"]
        assert (msg.afx, msg.afy, msg.afz) == pytest.approx((an, ae, -au))
    if not fields:
        assert (msg.x, msg.vx, msg.afx) == (0.0, 0.0, 0.0)


def test_attitude_target() -> None:
    msg = encode(m2.MAVLINK_MSG_ID_ATTITUDE_TARGET, flying(attitude_q_enu_flu_d=(1.0, 0.0, 0.0, 0.0)))
    assert msg.type_mask == 0b111  # body rates ignored
    assert list(msg.q) == pytest.approx([0.707107, 0.0, 0.0, 0.707107], abs=1e-6)  # nose east
    assert msg.thrust == pytest.approx(0.47)


# --- motors -------------------------------------------------------------------------------------------------


@pytest.mark.parametrize(("airframe", "wire_order"), [(Frame.X, (2, 4, 1, 3)), (Frame.PLUS, (4, 2, 1, 3))])
def test_motor_outputs_in_wire_order(airframe: Frame, wire_order: tuple) -> None:
    assert WIRE_TO_SEED[airframe] == wire_order  # frames-and-wiring §2
    expected = [SEED_ROTORS[seed - 1] for seed in wire_order]
    snap = flying(airframe=airframe)
    servo = encode(m2.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW, snap)
    pwm = [servo.servo1_raw, servo.servo2_raw, servo.servo3_raw, servo.servo4_raw]
    assert pwm == [round(1000 + 1000 * v) for v in expected]
    assert (servo.servo5_raw, servo.time_usec) == (0, 12_345_678)
    status = encode(m2.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS, snap)
    assert status.active == 4
    assert list(status.actuator[:4]) == pytest.approx(expected)
    assert list(status.actuator[4:]) == [0.0] * 28


def test_motor_outputs_when_disarmed_and_saturated() -> None:
    servo = encode(m2.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW, empty())
    assert [servo.servo1_raw, servo.servo2_raw, servo.servo3_raw, servo.servo4_raw] == [1000] * 4
    assert list(encode(m2.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS, empty()).actuator[:4]) == [0.0] * 4
    over = encode(m2.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW, flying(rotor_norm=(1.2, -0.1, 0.5, 1.0)))
    assert [over.servo1_raw, over.servo2_raw, over.servo3_raw, over.servo4_raw] == [1000, 2000, 2000, 1500]


# --- status -------------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("mode", "armed", "custom", "auto"),
    [
        (FlightMode.AUTO_LOITER, False, (4 << 16) | (3 << 24), True),
        (FlightMode.AUTO_MISSION, True, (4 << 16) | (4 << 24), True),
        (FlightMode.POSCTL, True, 3 << 16, False),
        (FlightMode.OFFBOARD, True, 6 << 16, False),
    ],
)
def test_heartbeat(mode: FlightMode, armed: bool, custom: int, auto: bool) -> None:
    msg = wire(heartbeat(VEHICLE, empty(mode=mode, armed=armed)))
    assert (msg.type, msg.autopilot) == (m2.MAV_TYPE_QUADROTOR, m2.MAV_AUTOPILOT_PX4)
    assert msg.custom_mode == custom
    assert msg.base_mode & m2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert bool(msg.base_mode & m2.MAV_MODE_FLAG_SAFETY_ARMED) is armed
    assert bool(msg.base_mode & m2.MAV_MODE_FLAG_AUTO_ENABLED) is auto
    assert msg.base_mode & m2.MAV_MODE_FLAG_GUIDED_ENABLED
    assert msg.system_status == (m2.MAV_STATE_ACTIVE if armed else m2.MAV_STATE_STANDBY)


def test_sys_status_battery_status_and_extended_sys_state() -> None:
    ready = empty(state=STATE, sensors_healthy=SENSOR_BITS, prearm_ok=True)
    sys = encode(m2.MAVLINK_MSG_ID_SYS_STATUS, ready)
    assert sys.onboard_control_sensors_present & SENSOR_BITS == SENSOR_BITS
    assert sys.onboard_control_sensors_health & m2.MAV_SYS_STATUS_PREARM_CHECK
    assert (sys.voltage_battery, sys.battery_remaining, sys.current_battery) == (16200, 83, -1)
    assert sys.load == 20  # p99 lateness 80 µs of a 4 ms period: 2.0 %
    unhealthy = encode(m2.MAVLINK_MSG_ID_SYS_STATUS, empty())
    assert unhealthy.onboard_control_sensors_health & SENSOR_BITS == 0
    assert not unhealthy.onboard_control_sensors_health & m2.MAV_SYS_STATUS_PREARM_CHECK
    battery = encode(m2.MAVLINK_MSG_ID_BATTERY_STATUS, empty())
    assert list(battery.voltages) == [16200] + [65535] * 9
    assert (battery.battery_remaining, battery.current_battery, battery.temperature) == (83, -1, 32767)
    assert (battery.type, battery.battery_function) == (m2.MAV_BATTERY_TYPE_LIPO, m2.MAV_BATTERY_FUNCTION_ALL)
    for landed in LandedState:
        assert encode(m2.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, empty(landed=landed)).landed_state == landed


def test_gps_raw_int_and_estimator_status() -> None:
    fix = GpsSample(5_000_000, 47.3977, 8.5456, 490.25, (3.0, 4.0, 0.1), 0.8, 1.25, 3, 12)
    msg = encode(m2.MAVLINK_MSG_ID_GPS_RAW_INT, empty(gps=fix))
    assert (msg.time_usec, msg.fix_type, msg.satellites_visible) == (5_000_000, 3, 12)
    assert (msg.lat, msg.lon, msg.alt) == (473_977_000, 85_456_000, 490_250)
    assert (msg.eph, msg.epv, msg.vel) == (80, 125, 500)
    assert msg.cog == round(math.degrees(math.atan2(3.0, 4.0)) * 100)  # course from north towards east
    still = dataclasses.replace(fix, vel_enu_m_s=(0.01, 0.02, 0.0))
    assert encode(m2.MAVLINK_MSG_ID_GPS_RAW_INT, empty(gps=still)).cog == 65535  # unknown
    est = encode(m2.MAVLINK_MSG_ID_ESTIMATOR_STATUS, flying(pos_std_m=0.4))
    assert est.flags & m2.ESTIMATOR_POS_HORIZ_ABS
    assert est.flags & m2.ESTIMATOR_ATTITUDE
    assert est.pos_horiz_accuracy == pytest.approx(0.4)


def test_loop_health_values() -> None:
    msgs = [wire(m) for m in loop_health_values(VEHICLE, empty())]
    assert [(m.name, m.value) for m in msgs] == [
        ("LOOP_P50", 15.0), ("LOOP_P99", 80.0), ("LOOP_MAX", 950.0), ("LOOP_OVR", 2.0), ("LOOP_STALL", 1.0),
    ]  # fmt: skip
    assert all(m.time_boot_ms == 12_345 for m in msgs)


def test_snapshot_of_a_flight_core() -> None:
    bench = VehicleBench()
    snap = bench.snapshot()
    assert (snap.state, snap.frame, snap.home, snap.sensors_healthy, snap.prearm_ok) == (
        None,
        None,
        None,
        0,
        False,
    )
    assert snap.airframe is Frame.X
    bench.ready((1.0, 2.0, 0.0))
    snap = bench.snapshot()
    assert snap.state is not None
    assert snap.state.pos_enu_m == (1.0, 2.0, 0.0)
    assert snap.frame is not None
    assert (snap.frame.lat_deg, snap.frame.lon_deg, snap.frame.alt_m) == ORIGIN
    assert snap.home == Home((1.0, 2.0, 0.0), 0.0)  # provisional
    assert (snap.sensors_healthy, snap.prearm_ok, snap.armed) == (SENSOR_BITS, True, False)
    assert snap.setpoint is None
    assert snap.attitude_q_enu_flu_d is None
    assert snap.time_boot_us == bench.sim_us - bench.core.t0_us
    bench.airborne(3.0)
    snap = bench.snapshot()
    assert (snap.armed, snap.prearm_ok, snap.landed, snap.mode) == (
        True,
        False,
        LandedState.IN_AIR,
        FlightMode.AUTO_LOITER,
    )
    assert snap.setpoint is bench.core.last_sp
    assert snap.attitude_q_enu_flu_d is not None
    assert 0.2 < snap.thrust_norm < 0.8  # hovering
    assert snap.battery_remaining < 1.0  # armed time drains the nominal pack
    assert encode(m2.MAVLINK_MSG_ID_LOCAL_POSITION_NED, snap).z == pytest.approx(-3.0, abs=1e-3)
