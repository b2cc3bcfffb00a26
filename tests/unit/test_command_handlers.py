"""Every command of ``autopilot.mavlink.commands.COMMANDS``, accepted and refused, with the exact MAV_RESULT
and the STATUSTEXT reason, on a :class:`VehicleService` over a real :class:`FlightCore` (``vehicle_bench``).

Link behaviour (addressing, de-duplication, the takeoff long action, streams, offboard setpoints) is in
``test_vehicle_service.py``.
"""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import common as m2

from autopilot.mavlink.commands import COMMANDS
from autopilot.mavlink.commands.info import CAPABILITIES
from autopilot.mavlink.px4_modes import custom_mode
from autopilot.nav.mission import MissionType
from autopilot.nav.types import FlightMode, LandedState
from tests.unit.nav_bench import waypoint
from tests.unit.vehicle_bench import GCS_IDS, Reply, VehicleBench, ack_of, texts, types

NAN = math.nan
ACCEPTED, DENIED, TEMP = m2.MAV_RESULT_ACCEPTED, m2.MAV_RESULT_DENIED, m2.MAV_RESULT_TEMPORARILY_REJECTED
UNSUPPORTED, IN_PROGRESS = m2.MAV_RESULT_UNSUPPORTED, m2.MAV_RESULT_IN_PROGRESS
CUSTOM = m2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED


def answer(replies: list[Reply], cmd: int, result: int, *reason: str) -> None:
    """The ACK of ``cmd`` has ``result``; the STATUSTEXTs are ``reason`` (cut to the 50-byte field)."""
    assert ack_of(replies, cmd).result == result, replies
    assert texts(replies) == [r.encode()[:50].decode() for r in reason]
    for msg, _ in replies:
        if msg.get_type() == "STATUSTEXT":
            ok = result == ACCEPTED
            assert msg.severity == (m2.MAV_SEVERITY_INFO if ok else m2.MAV_SEVERITY_WARNING)


@pytest.fixture
def bench() -> VehicleBench:
    return VehicleBench()


@pytest.fixture
def ready() -> VehicleBench:
    b = VehicleBench()
    b.ready()
    return b


@pytest.fixture
def flying() -> VehicleBench:
    b = VehicleBench()
    b.airborne(5.0)
    return b


# --- arm, disarm, kill --------------------------------------------------------------------------------------

ARM = m2.MAV_CMD_COMPONENT_ARM_DISARM


def test_arm_without_an_estimate_is_denied_and_forced_is_accepted(bench: VehicleBench) -> None:
    answer(bench.long(ARM, 1), ARM, TEMP, "Arming denied: no position estimate yet")
    assert not bench.nav.armed
    answer(bench.long(ARM, 1, 21196), ARM, ACCEPTED)
    assert bench.nav.armed


def test_arm_and_disarm_on_the_ground(ready: VehicleBench) -> None:
    answer(ready.long(ARM, 1), ARM, ACCEPTED)
    assert ready.nav.armed
    assert ready.nav.home is not None
    answer(ready.long(ARM, 0), ARM, ACCEPTED)
    assert not ready.nav.armed


@pytest.mark.parametrize("p1", [2.0, -1.0, NAN])
def test_arm_with_another_param1_is_denied(ready: VehicleBench, p1: float) -> None:
    answer(ready.long(ARM, p1), ARM, DENIED, f"Arm/disarm: param1 must be 0 or 1, got {p1}")
    assert not ready.nav.armed


def test_disarm_in_the_air_is_denied_unless_forced(flying: VehicleBench) -> None:
    answer(flying.long(ARM, 0), ARM, DENIED, "Disarming denied: vehicle is flying (use force to kill)")
    assert flying.nav.armed
    answer(flying.long(ARM, 0, 21196), ARM, ACCEPTED)
    assert not flying.nav.armed
    assert flying.periods() == ["Killed in the air"]


# --- modes --------------------------------------------------------------------------------------------------

SET_MODE = m2.MAV_CMD_DO_SET_MODE


def test_set_mode_accepts_px4_modes_and_sends_the_new_heartbeat(flying: VehicleBench) -> None:
    replies = flying.long(SET_MODE, CUSTOM, 3, 0)  # POSCTL
    answer(replies, SET_MODE, ACCEPTED)
    assert flying.nav.mode is FlightMode.POSCTL
    assert types(replies) == ["COMMAND_ACK", "HEARTBEAT"]
    heartbeat = replies[1][0]
    assert heartbeat.custom_mode == custom_mode(FlightMode.POSCTL)
    assert heartbeat.base_mode & m2.MAV_MODE_FLAG_SAFETY_ARMED
    answer(flying.long(SET_MODE, CUSTOM, 4, 3), SET_MODE, ACCEPTED)  # AUTO.LOITER
    assert flying.nav.mode is FlightMode.AUTO_LOITER


@pytest.mark.parametrize(
    ("p1", "p2", "p3", "reason"),
    [
        (0, 4, 3, "Set mode: only PX4 custom modes are supported"),
        (CUSTOM, 1, 0, "Mode MANUAL not supported"),
        (CUSTOM, 5, 0, "Mode ACRO not supported"),
        (CUSTOM, 4, 7, "Mode AUTO.RTGS not supported"),
        (CUSTOM, 9, 0, "Mode main 9 sub 0 not supported"),
        (CUSTOM, NAN, 0, "Set mode: base mode and main mode must be numbers"),
    ],
)
def test_set_mode_refusals(ready: VehicleBench, p1: float, p2: float, p3: float, reason: str) -> None:
    replies = ready.long(SET_MODE, p1, p2, p3)
    answer(replies, SET_MODE, DENIED, reason)
    assert "HEARTBEAT" not in types(replies)
    assert ready.nav.mode is FlightMode.AUTO_LOITER


def test_set_mode_refused_by_the_navigator_says_why(ready: VehicleBench) -> None:
    replies = ready.long(SET_MODE, CUSTOM, 6, 0)  # OFFBOARD without setpoints
    answer(replies, SET_MODE, TEMP, "Offboard denied: no recent setpoint")
    assert types(replies)[-1] == "HEARTBEAT"  # the mode it is still in
    assert replies[-1][0].custom_mode == custom_mode(FlightMode.AUTO_LOITER)


# --- takeoff, land, return ----------------------------------------------------------------------------------

TAKEOFF, LAND, RTL = m2.MAV_CMD_NAV_TAKEOFF, m2.MAV_CMD_NAV_LAND, m2.MAV_CMD_NAV_RETURN_TO_LAUNCH
ORIGIN_ALT = 488.0  # the local origin's altitude AMSL: the ground


def test_takeoff_is_a_long_action_to_an_amsl_altitude(ready: VehicleBench) -> None:
    answer(ready.long(ARM, 1), ARM, ACCEPTED)
    replies = ready.long(TAKEOFF, 0, 0, 0, NAN, NAN, NAN, ORIGIN_ALT + 4.0)
    ack = ack_of(replies, TAKEOFF)
    assert (ack.result, ack.progress) == (IN_PROGRESS, 0)
    assert ready.nav.mode is FlightMode.AUTO_TAKEOFF
    assert ready.nav.takeoff_mode.target_z == pytest.approx(4.0, abs=1e-3)


def test_takeoff_refusals(bench: VehicleBench) -> None:
    answer(bench.long(TAKEOFF, 0, 0, 0, NAN, NAN, NAN, 500.0), TAKEOFF, TEMP, "Takeoff: no home altitude yet")
    bench.ready()
    answer(bench.long(TAKEOFF, 0, 0, 0, NAN, NAN, NAN, NAN), TAKEOFF, TEMP, "Takeoff denied: arm first")
    answer(bench.long(ARM, 1), ARM, ACCEPTED)
    answer(
        bench.long(TAKEOFF, 0, 0, 0, NAN, NAN, NAN, ORIGIN_ALT + 2000.0),
        TAKEOFF, DENIED, "Takeoff denied: altitude 2000 m out of range",
    )  # fmt: skip
    assert bench.nav.mode is FlightMode.AUTO_LOITER


def test_land_and_return_to_launch(flying: VehicleBench) -> None:
    answer(flying.long(LAND), LAND, ACCEPTED)
    assert flying.nav.mode is FlightMode.AUTO_LAND
    assert flying.nav.landed is LandedState.LANDING
    answer(flying.long(RTL), RTL, ACCEPTED)
    assert flying.nav.mode is FlightMode.AUTO_RTL


def test_land_and_return_are_refused_on_the_ground(ready: VehicleBench) -> None:
    answer(ready.long(LAND), LAND, TEMP, "Land denied: not flying")
    answer(ready.long(RTL), RTL, TEMP, "RTL denied: not flying")


# --- reposition, speed, home --------------------------------------------------------------------------------

REPOSITION, SPEED, SET_HOME = m2.MAV_CMD_DO_REPOSITION, m2.MAV_CMD_DO_CHANGE_SPEED, m2.MAV_CMD_DO_SET_HOME


def test_reposition_to_a_global_position_with_speed_and_yaw(flying: VehicleBench) -> None:
    lat, lon, _ = flying.local.enu_to_geodetic(30.0, 40.0, 0.0)
    # yaw in radians, as MAVSDK 4.1.0 sends it (mavsdk-vehicle-interface.md): π/2 NED is east
    replies = flying.int_(REPOSITION, m2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, (3.0, 1, 0, math.pi / 2),
                          round(lat * 1e7), round(lon * 1e7), 8.0)  # fmt: skip
    answer(replies, REPOSITION, ACCEPTED)
    g = flying.nav.guidance
    assert g.hold == pytest.approx((30.0, 40.0, 8.0), abs=0.02)  # 8 m above home (on the ground at 0)
    assert g.hold_yaw == pytest.approx(0.0, abs=1e-6)
    assert g.speed_override == 3.0
    assert flying.nav.mode is FlightMode.AUTO_LOITER


def test_reposition_with_nan_fields_keeps_the_current_ones(flying: VehicleBench) -> None:
    lat, _, _ = flying.local.enu_to_geodetic(0.0, 10.0, 0.0)
    answer(flying.long(REPOSITION, -1, 1, 0, NAN, lat, NAN, NAN), REPOSITION, ACCEPTED)
    # only the latitude given (a float32 on COMMAND_LONG: within 0.25 m)
    assert flying.nav.guidance.hold == pytest.approx((0.0, 10.0, 5.0), abs=0.25)
    assert flying.nav.guidance.hold[0] == pytest.approx(0.0, abs=1e-6)
    assert flying.nav.guidance.hold[2] == 5.0
    assert flying.nav.guidance.speed_override is None


def test_reposition_refusals(bench: VehicleBench) -> None:
    answer(
        bench.long(REPOSITION, -1, 1, 0, NAN, NAN, NAN, NAN),
        REPOSITION,
        TEMP,
        "Reposition: no position estimate",
    )
    bench.ready()
    answer(
        bench.long(REPOSITION, -1, 1, 0, NAN, 47.4, 8.5, 10.0),
        REPOSITION,
        TEMP,
        "Reposition denied: take off first",
    )
    answer(
        bench.long(REPOSITION, -1, 1, 0, NAN, 95.0, 8.5, 500.0),
        REPOSITION, DENIED, "Reposition: position out of range (95.0, 8.5, 500.0)",
    )  # fmt: skip


def test_change_speed(flying: VehicleBench) -> None:
    answer(flying.long(SPEED, 1, 3.0, -1), SPEED, ACCEPTED)
    assert flying.nav.guidance.speed_override == 3.0
    answer(flying.long(SPEED, 1, 50.0, -1), SPEED, DENIED, "Speed 50 m/s out of range")
    assert flying.nav.guidance.speed_override == 3.0
    answer(flying.long(SPEED, 1, NAN, -1), SPEED, DENIED, "Change speed: speed must be a finite number")
    answer(flying.long(SPEED, 1, -1.0, -1), SPEED, ACCEPTED)
    assert flying.nav.guidance.speed_override is None


def test_set_home_here_and_at_a_position(bench: VehicleBench) -> None:
    answer(bench.long(SET_HOME, 1), SET_HOME, TEMP, "Set home: no position estimate")
    bench.ready((2.0, 3.0, 0.0))
    bench.put((4.0, 5.0, 1.0))
    bench.period()
    answer(bench.long(SET_HOME, 1), SET_HOME, ACCEPTED)
    assert bench.nav.home.pos_enu_m == (4.0, 5.0, 1.0)
    lat, lon, alt = bench.local.enu_to_geodetic(-10.0, 20.0, 3.0)
    replies = bench.int_(
        SET_HOME, m2.MAV_FRAME_GLOBAL_INT, (0, 0, 0, NAN), round(lat * 1e7), round(lon * 1e7), alt
    )
    answer(replies, SET_HOME, ACCEPTED)  # z AMSL
    assert bench.nav.home.pos_enu_m == pytest.approx((-10.0, 20.0, 3.0), abs=0.02)
    answer(bench.long(SET_HOME, 0, 0, 0, NAN, 47.4, 200.0, 500.0), SET_HOME, DENIED,
           "Set home: position out of range (47.400001525878906, 200.0, 500.0)")  # fmt: skip
    assert bench.nav.home.pos_enu_m == pytest.approx((-10.0, 20.0, 3.0), abs=0.02)


# --- termination, reboot ------------------------------------------------------------------------------------

TERMINATE, REBOOT = m2.MAV_CMD_DO_FLIGHTTERMINATION, m2.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN


def test_flight_termination_stops_the_motors_in_the_air(flying: VehicleBench) -> None:
    answer(flying.long(TERMINATE, 0.0), TERMINATE, ACCEPTED)  # below 0.5: nothing happens
    assert flying.nav.armed
    answer(flying.long(TERMINATE, 1.0), TERMINATE, ACCEPTED)
    assert not flying.nav.armed
    flying.periods(7)  # (the last attitude setpoint flies on until the position loop runs: see below)
    assert flying.core.rotor_norm == (0.0, 0.0, 0.0, 0.0)
    answer(flying.long(TERMINATE, 1.0), TERMINATE, DENIED, "Flight termination denied: not armed")
    # termination never clears (PX4): no arming until a reboot
    answer(flying.long(ARM, 1), ARM, TEMP, "Arming denied: flight terminated, reboot first")
    answer(flying.long(REBOOT, 1), REBOOT, ACCEPTED, "Rebooting")
    assert not flying.nav.commander.terminated


@pytest.mark.xfail(
    strict=True,
    reason="after DO_FLIGHTTERMINATION (or a forced disarm) FlightCore.control keeps running the attitude "
    "law on the last attitude setpoint until the navigator and the position law have run: 2 to 6 more "
    "control periods (8-24 ms) of armed outputs at flight thrust; a kill should stop the next output",
)
def test_flight_termination_stops_the_very_next_output(flying: VehicleBench) -> None:
    answer(flying.long(TERMINATE, 1.0), TERMINATE, ACCEPTED)
    flying.core.on_sensor(flying.sim_us, None, None, None)
    out = flying.core.control(flying.sim_us)
    assert not out.armed
    assert out.rotor_norm == (0.0, 0.0, 0.0, 0.0)


def test_reboot_only_while_disarmed_and_no_shutdown(ready: VehicleBench) -> None:
    answer(ready.long(ARM, 1), ARM, ACCEPTED)
    answer(ready.long(REBOOT, 1), REBOOT, DENIED, "Reboot/shutdown denied while armed")
    assert ready.reboots == 0
    answer(ready.long(ARM, 0), ARM, ACCEPTED)
    answer(ready.long(REBOOT, 2), REBOOT, UNSUPPORTED, "Shutdown is not supported in SITL")
    answer(ready.long(REBOOT, 0), REBOOT, ACCEPTED)  # "do nothing"
    assert ready.reboots == 0
    answer(ready.long(REBOOT, 1), REBOOT, ACCEPTED, "Rebooting")
    assert ready.reboots == 1
    assert ready.nav.home is None  # the navigator started again


# --- mission, info, telemetry -------------------------------------------------------------------------------

MISSION_START = m2.MAV_CMD_MISSION_START
CAPS, PROTOCOL = m2.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, m2.MAV_CMD_REQUEST_PROTOCOL_VERSION
INTERVAL, REQUEST, GET_HOME = (
    m2.MAV_CMD_SET_MESSAGE_INTERVAL,
    m2.MAV_CMD_REQUEST_MESSAGE,
    m2.MAV_CMD_GET_HOME_POSITION,
)


def test_mission_start_needs_a_mission(flying: VehicleBench) -> None:
    answer(flying.long(MISSION_START), MISSION_START, DENIED, "Mission denied: no valid mission")
    lat, lon, _ = flying.local.enu_to_geodetic(0.0, 20.0, 0.0)
    flying.core.mission_store.replace(
        MissionType.MISSION, [waypoint(0, (round(lat * 1e7), round(lon * 1e7)), 5.0)]
    )
    answer(flying.long(MISSION_START), MISSION_START, ACCEPTED)
    assert flying.nav.mode is FlightMode.AUTO_MISSION


def test_autopilot_capabilities(bench: VehicleBench) -> None:
    replies = bench.long(CAPS, 1)
    answer(replies, CAPS, ACCEPTED)
    assert types(replies) == ["COMMAND_ACK", "AUTOPILOT_VERSION"]
    version = replies[1][0]
    assert version.capabilities == CAPABILITIES
    assert version.capabilities & m2.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    assert version.flight_sw_version >> 16 == (1 << 8) | 15  # 1.15
    # for another component no answer at all: there is no refusal of this command
    assert bench.long(CAPS, 1, target=(1, 2)) == []


def test_protocol_version(bench: VehicleBench) -> None:
    replies = bench.long(PROTOCOL, 1)
    answer(replies, PROTOCOL, ACCEPTED)
    assert types(replies) == ["COMMAND_ACK", "PROTOCOL_VERSION"]
    answer(bench.long(PROTOCOL, 0), PROTOCOL, DENIED, "Protocol version: param1 must be 1, got 0.0")


def test_set_message_interval_accepts_and_refuses(bench: VehicleBench) -> None:
    answer(bench.long(INTERVAL, m2.MAVLINK_MSG_ID_ATTITUDE, 100_000), INTERVAL, ACCEPTED)
    assert bench.service.streams.interval_us(m2.MAVLINK_MSG_ID_ATTITUDE) == 100_000
    answer(bench.long(INTERVAL, m2.MAVLINK_MSG_ID_HEARTBEAT, 5_000), INTERVAL, ACCEPTED)  # always 1 Hz
    answer(
        bench.long(INTERVAL, m2.MAVLINK_MSG_ID_ATTITUDE, 500),
        INTERVAL,
        DENIED,
        "Set message interval: at most 1 kHz",
    )
    answer(
        bench.long(INTERVAL, 12345, 100_000),
        INTERVAL,
        UNSUPPORTED,
        "Message 12345 is not streamed by this vehicle",
    )
    answer(
        bench.long(INTERVAL, NAN, 100_000),
        INTERVAL,
        DENIED,
        "Set message interval: id and interval must be numbers",
    )
    assert bench.service.streams.interval_us(m2.MAVLINK_MSG_ID_ATTITUDE) == 100_000


def test_request_message(bench: VehicleBench) -> None:
    answer(bench.long(REQUEST, m2.MAVLINK_MSG_ID_ATTITUDE), REQUEST, TEMP, "Message 30 not available yet")
    answer(bench.long(REQUEST, 9999), REQUEST, UNSUPPORTED, "Message 9999 is not supported")
    answer(bench.long(REQUEST, NAN), REQUEST, DENIED, "Request message: id must be a number")
    bench.ready((0.0, 0.0, 0.0), yaw=math.pi / 2)
    for mid, kind in (
        (m2.MAVLINK_MSG_ID_ATTITUDE, "ATTITUDE"),
        (m2.MAVLINK_MSG_ID_AUTOPILOT_VERSION, "AUTOPILOT_VERSION"),
        (m2.MAVLINK_MSG_ID_HEARTBEAT, "HEARTBEAT"),
        (m2.MAVLINK_MSG_ID_HOME_POSITION, "HOME_POSITION"),
        (m2.MAVLINK_MSG_ID_MISSION_CURRENT, "MISSION_CURRENT"),
        (300, "PROTOCOL_VERSION"),
    ):
        replies = bench.long(REQUEST, mid)
        answer(replies, REQUEST, ACCEPTED)
        assert types(replies) == ["COMMAND_ACK", kind]
        assert all(to == ("127.0.0.1", 14550) for _, to in replies)
    (attitude, _) = bench.long(REQUEST, m2.MAVLINK_MSG_ID_ATTITUDE)[1]
    assert attitude.yaw == pytest.approx(0.0, abs=1e-6)  # nose north


def test_get_home_position(bench: VehicleBench) -> None:
    answer(bench.long(GET_HOME), GET_HOME, TEMP, "No home position yet")
    bench.ready((3.0, 4.0, 0.0))
    replies = bench.long(GET_HOME)
    answer(replies, GET_HOME, ACCEPTED)
    home = replies[1][0]
    assert home.get_type() == "HOME_POSITION"
    assert (home.x, home.y, home.z) == pytest.approx((4.0, 3.0, 0.0))  # NED


# --- failure injection -------------------------------------------------------------------------------------

INJECT = m2.MAV_CMD_INJECT_FAILURE
GPS, BATTERY, SIGNAL = (
    m2.FAILURE_UNIT_SENSOR_GPS,
    m2.FAILURE_UNIT_SYSTEM_BATTERY,
    m2.FAILURE_UNIT_SYSTEM_MAVLINK_SIGNAL,
)
OK, OFF, SLOW = m2.FAILURE_TYPE_OK, m2.FAILURE_TYPE_OFF, m2.FAILURE_TYPE_SLOW


def test_inject_failure_is_refused_unless_enabled(bench: VehicleBench) -> None:
    answer(
        bench.long(INJECT, GPS, OFF, 0), INJECT, DENIED, "Failure injection disabled: set SYS_FAILURE_EN to 1"
    )


def test_inject_failure_forwards_sensor_and_motor_failures_to_the_simulator() -> None:
    bench = VehicleBench({"SYS_FAILURE_EN": 1})
    forwarded: list[tuple[int, int, int]] = []
    answer(
        bench.long(INJECT, GPS, OFF, 0), INJECT, m2.MAV_RESULT_FAILED, "Failure injection: no simulator link"
    )
    bench.service.inject_failure = lambda u, k, i: forwarded.append((u, k, i))
    answer(bench.long(INJECT, GPS, OFF, 0), INJECT, ACCEPTED, "Failure injected: sensor_gps off")
    answer(
        bench.long(INJECT, m2.FAILURE_UNIT_SYSTEM_MOTOR, OFF, 2),
        INJECT,
        ACCEPTED,
        "Failure injected: system_motor2 off",
    )
    assert forwarded == [(GPS, OFF, 0), (m2.FAILURE_UNIT_SYSTEM_MOTOR, OFF, 2)]
    answer(
        bench.long(INJECT, m2.FAILURE_UNIT_SYSTEM_MOTOR, OFF, 5),
        INJECT,
        DENIED,
        "Failure injection: motor instance 5 (0 all, 1-4)",
    )
    answer(
        bench.long(INJECT, GPS, SLOW, 0),
        INJECT,
        UNSUPPORTED,
        f"Failure injection: unit {GPS} type {SLOW} not supported",
    )
    answer(
        bench.long(INJECT, NAN, OFF, 0),
        INJECT,
        DENIED,
        "Failure injection: unit, type and instance must be numbers",
    )
    assert len(forwarded) == 2


def test_inject_battery_and_mavlink_signal_failures_act_in_the_autopilot() -> None:
    bench = VehicleBench({"SYS_FAILURE_EN": 1})
    battery = bench.core.battery
    bench.service.battery_failed = lambda failed: setattr(battery, "failed", failed)
    muted: list[bool] = []
    bench.service.mute = muted.append
    answer(bench.long(INJECT, BATTERY, OFF, 0), INJECT, ACCEPTED, "Failure injected: system_battery off")
    assert battery.remaining == 0.0
    answer(bench.long(INJECT, BATTERY, OK, 0), INJECT, ACCEPTED, "Failure injected: system_battery ok")
    assert battery.remaining == 1.0
    answer(
        bench.long(INJECT, SIGNAL, OFF, 0), INJECT, ACCEPTED, "Failure injected: system_mavlink_signal off"
    )
    assert muted == [True]


def test_every_command_of_the_table_is_covered_here() -> None:
    """A command added to the table needs its accepted and refused cases in this file."""
    covered = {ARM, SET_MODE, TAKEOFF, LAND, RTL, REPOSITION, SPEED, SET_HOME, TERMINATE, REBOOT,
               MISSION_START, CAPS, PROTOCOL, INTERVAL, REQUEST, GET_HOME, INJECT}  # fmt: skip
    assert set(COMMANDS) == covered


def test_an_unknown_command_is_unsupported(bench: VehicleBench) -> None:
    replies = bench.long(31_999)
    assert types(replies) == ["COMMAND_ACK"]
    assert replies[0][0].result == UNSUPPORTED
    assert (replies[0][0].target_system, replies[0][0].target_component) == GCS_IDS


# --- the simulator restarting (matrix E2) -------------------------------------------------------------------


def test_a_simulator_restart_disarms_and_says_so(flying: VehicleBench) -> None:
    """Time going back in the samples is a new simulator timeline: no resuming from stale state, the
    vehicle disarms (arming again is the operator's), with a STATUSTEXT-bound event."""
    assert flying.nav.armed
    flying.sim_us = 1_000_000  # back before the flight: the plant restarted
    events = flying.periods(10)
    assert "Disarmed: simulator restarted" in events
    assert not flying.nav.armed
    assert flying.core.rotor_norm == (0.0, 0.0, 0.0, 0.0)


def test_a_non_finite_state_stops_the_motors_instead_of_crashing(flying: VehicleBench) -> None:
    """A NaN in the state (a diverged estimate, a bad truth) reaches no law: the cascade refuses it and
    the navigator, whose land detector refuses non-finite input, gets no state; the rotors stop."""
    flying.put(flying.pos, vel=(math.nan, 0.0, 0.0))
    flying.periods(10)
    assert flying.core.rotor_norm == (0.0, 0.0, 0.0, 0.0)
