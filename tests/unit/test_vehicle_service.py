"""The vehicle service as a link sees it: addressing, de-duplication of retransmits, the NAV_TAKEOFF long
action, stream rates (SET_MESSAGE_INTERVAL) and the heartbeat over simulated wall time, PING/TIMESYNC,
and offboard setpoints (SET_POSITION_TARGET_LOCAL_NED / _GLOBAL_INT, SET_ATTITUDE_TARGET), on a real
:class:`FlightCore` (``vehicle_bench``)."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import common as m2

from autopilot.mavlink.codec import MavlinkCodec
from autopilot.mavlink.frames import q_enu_flu_to_ned_frd
from autopilot.nav.types import FlightMode
from autopilot.rotation import euler_to_quat
from tests.unit.vehicle_bench import GCS, VehicleBench, ack_of, texts, types

NAN = math.nan
ARM, TAKEOFF, REBOOT = (
    m2.MAV_CMD_COMPONENT_ARM_DISARM,
    m2.MAV_CMD_NAV_TAKEOFF,
    m2.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN,
)
SPEED = m2.MAV_CMD_DO_CHANGE_SPEED
IGNORE_POS, IGNORE_VEL, IGNORE_ACC = 0b111, 0b111 << 3, 0b111 << 6
IGNORE_YAW, IGNORE_YAW_RATE = 1 << 10, 1 << 11
POSITION_MASK = IGNORE_VEL | IGNORE_ACC | IGNORE_YAW_RATE  # MAVSDK's set_position_ned
VELOCITY_MASK = IGNORE_POS | IGNORE_ACC | IGNORE_YAW  # MAVSDK's set_velocity_body (yaw rate used)


# --- addressing and retransmits -----------------------------------------------------------------------------


def test_a_command_for_another_system_or_component_gets_no_answer_and_is_not_run() -> None:
    bench = VehicleBench()
    for target in ((2, 1), (1, 2)):
        assert bench.long(REBOOT, 1, target=target) == []
    assert bench.service.commands_handled == 0
    assert bench.reboots == 0
    replies = bench.long(REBOOT, 1, target=(0, 0))  # broadcast: ours too
    assert ack_of(replies, REBOOT).result == m2.MAV_RESULT_ACCEPTED
    assert bench.reboots == 1


def test_a_retransmit_gets_the_same_ack_without_running_the_command_again() -> None:
    bench = VehicleBench()
    first = bench.long(REBOOT, 1)
    assert types(first) == ["COMMAND_ACK", "STATUSTEXT"]
    assert bench.reboots == 1
    for _ in range(3):  # MAVSDK retries every 0.5 s
        again = bench.long(REBOOT, 1, wall_step_us=500_000)
        assert types(again) == ["COMMAND_ACK"]
        assert again[0][0].result == first[0][0].result
        assert again[0][1] == GCS
    assert bench.reboots == 1
    assert bench.service.commands_handled == 1
    # 1.5 s later it is a new command
    bench.long(REBOOT, 1, wall_step_us=1_600_000)
    assert bench.reboots == 2


def test_only_the_latest_command_of_a_sender_counts_as_retransmitted() -> None:
    bench = VehicleBench()
    bench.long(REBOOT, 1)
    bench.long(SPEED, 1, 3.0, -1, wall_step_us=100_000)  # another command in between
    bench.long(REBOOT, 1, wall_step_us=100_000)
    assert bench.reboots == 2
    # the same command with other parameters is another command
    bench.long(REBOOT, 0, wall_step_us=100_000)
    assert bench.service.commands_handled == 4
    # and a COMMAND_INT is not a retransmit of the same COMMAND_LONG
    bench.send(
        bench.gcs.mav.command_int_encode(1, 1, 0, REBOOT, 0, 0, 0, 0, 0, 0, 0, 0, 0), wall_step_us=100_000
    )
    assert bench.service.commands_handled == 5


def test_ping_and_timesync_are_answered_to_the_sender() -> None:
    bench = VehicleBench()
    (pong, to), = bench.send(bench.gcs.mav.ping_encode(123_456, 7, 0, 0))  # fmt: skip
    assert (pong.get_type(), pong.time_usec, pong.seq, to) == ("PING", 123_456, 7, GCS)
    assert (pong.target_system, pong.target_component) == (255, 190)
    assert bench.send(bench.gcs.mav.ping_encode(1, 8, 255, 190)) == []  # a reply to someone: not ours
    (sync, to), = bench.send(bench.gcs.mav.timesync_encode(0, 42))  # fmt: skip
    assert (sync.tc1, sync.ts1, to) == (bench.wall_us * 1000, 42, GCS)
    assert bench.send(bench.gcs.mav.timesync_encode(5, 42)) == []  # an answer, not a request


# --- the takeoff long action --------------------------------------------------------------------------------


def takeoff_acks(bench: VehicleBench, seconds: float) -> list[tuple[int, int]]:
    """(result, progress) of the NAV_TAKEOFF ACKs that ``poll`` (every 20 ms) sends over ``seconds``."""
    got = []
    for _ in range(round(seconds / 0.02)):
        bench.fly(0.02)
        got += [(m.result, m.progress) for m in bench.poll(bench.wall_us) if m.get_type() == "COMMAND_ACK"]
    return got


def test_takeoff_answers_in_progress_then_accepted_when_the_climb_ends() -> None:
    bench = VehicleBench()
    bench.ready()
    assert ack_of(bench.long(ARM, 1), ARM).result == m2.MAV_RESULT_ACCEPTED
    ack = ack_of(bench.long(TAKEOFF, 0, 0, 0, NAN, NAN, NAN, NAN), TAKEOFF)
    assert (ack.result, ack.progress) == (m2.MAV_RESULT_IN_PROGRESS, 0)
    first_poll = takeoff_acks(bench, 0.4)
    assert first_poll[0][0] == m2.MAV_RESULT_IN_PROGRESS
    # a retransmit while it climbs (MAVSDK retries after 0.5 s): IN_PROGRESS with the progress of now,
    # not a second takeoff
    again = ack_of(bench.long(TAKEOFF, 0, 0, 0, NAN, NAN, NAN, NAN, wall_step_us=100_000), TAKEOFF)
    assert again.result == m2.MAV_RESULT_IN_PROGRESS
    assert again.progress == bench.nav.takeoff_progress() > 0
    assert bench.service.commands_handled == 2
    acks = takeoff_acks(bench, 1.5)
    assert len(acks) == 3  # a progress report every 0.5 s of link time
    assert all(result == m2.MAV_RESULT_IN_PROGRESS for result, _ in acks)
    assert again.progress <= acks[0][1] < 100
    acks = takeoff_acks(bench, 5.0)
    assert acks[-1] == (m2.MAV_RESULT_ACCEPTED, 100)
    assert bench.nav.mode is FlightMode.AUTO_LOITER
    assert takeoff_acks(bench, 2.0) == []  # done: no more ACKs
    assert bench.pos[2] == pytest.approx(2.5, abs=1e-3)  # MIS_TAKEOFF_ALT


def test_takeoff_ends_failed_when_the_vehicle_is_disarmed_during_the_climb() -> None:
    bench = VehicleBench()
    bench.ready()
    bench.long(ARM, 1)
    bench.long(TAKEOFF, 0, 0, 0, NAN, NAN, NAN, NAN)
    takeoff_acks(bench, 0.5)
    assert ack_of(bench.long(ARM, 0, 21196), ARM).result == m2.MAV_RESULT_ACCEPTED
    assert takeoff_acks(bench, 0.1) == [(m2.MAV_RESULT_FAILED, 0)]


# --- streams ------------------------------------------------------------------------------------------------


def count(bench: VehicleBench, kind: str, seconds: float, step_us: int = 10_000) -> int:
    """How many ``kind`` messages ``poll`` sends over ``seconds`` of link time, polled every ``step_us``."""
    n = 0
    for _ in range(round(seconds * 1e6 / step_us)):
        n += sum(m.get_type() == kind for m in bench.poll(bench.wall_us + step_us))
    return n


def test_the_retransmission_memory_stays_bounded_and_forgets_in_time_order() -> None:
    # safety A7: a flood of 1000 commands a second must neither grow memory without bound nor make
    # each command scan every remembered answer (that scan cost 0.4 ms a command at 1000/s)
    bench = VehicleBench()
    service = bench.service
    for k in range(5000):  # 5000 different refused commands within 0.5 s of link time
        bench.long(ARM, 7, 0, 0, 0, 0, float(k), wall_step_us=100)
    assert len(service._recent) == 4096  # the oldest went first
    # a retransmission (confirmation 1) of the latest is still recognised: the same answer, not run again
    handled = service.commands_handled
    resent = bench.gcs.mav.command_long_encode(1, 1, ARM, 1, 7, 0, 0, 0, 0, 4999.0, 0)
    again = bench.send(resent, wall_step_us=100)
    assert ack_of(again, ARM).result == m2.MAV_RESULT_DENIED
    assert service.commands_handled == handled
    # 1.5 s later everything is forgotten; a clock that went back forgets everything too
    bench.long(ARM, 7, 0, 0, 0, 0, -1.0, wall_step_us=1_600_000)
    assert len(service._recent) == 1
    bench.wall_us -= 10_000_000
    bench.long(ARM, 7, 0, 0, 0, 0, -2.0, wall_step_us=0)
    assert len(service._recent) == 1


def test_only_a_ground_stations_heartbeat_keeps_the_data_link_alive() -> None:
    # safety A7: a flood of HEARTBEATs from other vehicles never counts as the ground station (PX4 takes
    # MAV_TYPE_GCS only); a ground station's does
    bench = VehicleBench()
    commander = bench.nav.commander
    assert commander.gcs_last_us is None
    for sysid in (7, 42, 200):
        vehicle = MavlinkCodec(sysid, 1)
        hb = vehicle.mav.heartbeat_encode(m2.MAV_TYPE_QUADROTOR, m2.MAV_AUTOPILOT_PX4, 0, 0, 4)
        (received,) = bench.vehicle.decode_datagram(vehicle.encode(hb))
        assert bench.service.handle(received, ("127.0.0.1", 14560 + sysid), bench.wall_us) == []
    assert commander.gcs_last_us is None
    bench.send(bench.gcs.mav.heartbeat_encode(m2.MAV_TYPE_GCS, m2.MAV_AUTOPILOT_INVALID, 0, 0, 0))
    assert commander.gcs_last_us == bench.sim_us


def test_the_heartbeat_goes_out_at_1_hz_even_before_an_estimate() -> None:
    bench = VehicleBench()
    assert count(bench, "HEARTBEAT", 5.0) in (5, 6)
    assert count(bench, "ATTITUDE", 1.0) == 0  # no state: nothing to say


def test_set_message_interval_changes_a_streams_rate_and_minus_one_turns_it_off() -> None:
    bench = VehicleBench()
    bench.ready()
    count(bench, "ATTITUDE", 0.5)  # past the staggered start
    assert count(bench, "ATTITUDE", 2.0) in (39, 40, 41)  # 20 Hz default
    interval = m2.MAV_CMD_SET_MESSAGE_INTERVAL
    assert (
        ack_of(bench.long(interval, m2.MAVLINK_MSG_ID_ATTITUDE, 200_000, wall_step_us=0), interval).result
        == 0
    )
    assert count(bench, "ATTITUDE", 2.0) in (10, 11)  # 5 Hz
    assert count(bench, "LOCAL_POSITION_NED", 2.0) in (19, 20, 21)  # the others keep theirs
    bench.long(interval, m2.MAVLINK_MSG_ID_ATTITUDE, -1, wall_step_us=0)
    assert count(bench, "ATTITUDE", 2.0) == 0
    assert bench.service.streams.interval_us(m2.MAVLINK_MSG_ID_ATTITUDE) is None
    bench.long(interval, m2.MAVLINK_MSG_ID_ATTITUDE, 0, wall_step_us=0)  # 0: the default again
    assert count(bench, "ATTITUDE", 2.0) in (40, 41)
    # a stream that is off by default can be turned on: 1 Hz ESTIMATOR_STATUS to 50 Hz
    bench.long(interval, m2.MAVLINK_MSG_ID_ESTIMATOR_STATUS, 20_000, wall_step_us=0)
    assert count(bench, "ESTIMATOR_STATUS", 1.0, step_us=5_000) in (50, 51)


def test_loop_health_goes_out_as_named_values_at_1_hz() -> None:
    bench = VehicleBench()
    names: list[str] = []
    for _ in range(200):
        names += [m.name for m in bench.poll(bench.wall_us + 10_000) if m.get_type() == "NAMED_VALUE_FLOAT"]
    assert names[:5] == ["LOOP_P50", "LOOP_P99", "LOOP_MAX", "LOOP_OVR", "LOOP_STALL"]
    assert len(names) in (10, 15)


# --- offboard setpoints -------------------------------------------------------------------------------------


def local_ned(bench: VehicleBench, frame: int, mask: int, *fields: float, target: int = 1) -> list:
    f = (*fields, *([0.0] * (11 - len(fields))))
    return bench.send(bench.gcs.mav.set_position_target_local_ned_encode(0, target, 1, frame, mask, *f))


def test_local_ned_position_becomes_an_enu_offboard_target_stamped_with_the_autopilot_clock() -> None:
    bench = VehicleBench()
    bench.ready()
    assert (
        local_ned(bench, m2.MAV_FRAME_LOCAL_NED, POSITION_MASK, 10.0, 5.0, -3.0, 0, 0, 0, 0, 0, 0, 0.0) == []
    )
    target = bench.nav.offboard_mode.target
    assert target.pos_enu_m == pytest.approx((5.0, 10.0, 3.0))  # 10 m north, 5 m east, 3 m up
    assert target.yaw_rad == pytest.approx(math.pi / 2)  # NED yaw 0: nose north
    assert (target.vel_enu_m_s, target.acc_enu_m_s2, target.yaw_rate_rad_s) == (None, None, None)
    assert target.timestamp_us == bench.sim_us
    # then OFFBOARD and arming fly it: the core's setpoint is the target itself
    assert ack_of(bench.long(m2.MAV_CMD_DO_SET_MODE, 1, 6, 0), m2.MAV_CMD_DO_SET_MODE).result == 0
    assert ack_of(bench.long(ARM, 1), ARM).result == 0
    bench.fly(0.1)
    assert bench.core.last_sp is not None
    assert bench.core.last_sp.pos_enu_m == pytest.approx((5.0, 10.0, 3.0))


@pytest.mark.parametrize(
    ("yaw_enu", "expected_enu"), [(0.0, (2.0, -1.0, 0.5)), (math.pi / 2, (1.0, 2.0, 0.5))]
)
def test_body_ned_velocity_is_turned_by_the_heading(yaw_enu: float, expected_enu: tuple) -> None:
    bench = VehicleBench()
    bench.ready(yaw=yaw_enu)
    # forward 2, right 1, down -0.5 (climbing), yaw rate 0.3 rad/s clockwise
    local_ned(bench, m2.MAV_FRAME_BODY_NED, VELOCITY_MASK, 0, 0, 0, 2.0, 1.0, -0.5, 0, 0, 0, 0, 0.3)
    target = bench.nav.offboard_mode.target
    assert target.pos_enu_m is None
    assert target.vel_enu_m_s == pytest.approx(expected_enu, abs=1e-9)
    assert target.yaw_rate_rad_s == pytest.approx(-0.3)  # counter-clockwise positive inside
    assert target.yaw_rad is None


@pytest.mark.parametrize(
    ("mask", "fields", "reason"),
    [
        (POSITION_MASK, (NAN, 0.0, -2.0), "Offboard setpoint refused: NaN/Inf or absurd field"),
        (VELOCITY_MASK, (0, 0, 0, math.inf), "Offboard setpoint refused: NaN/Inf or absurd field"),
        (POSITION_MASK, (2e5, 0.0, -2.0), "Offboard setpoint refused: NaN/Inf or absurd field"),
        (
            IGNORE_VEL | IGNORE_ACC,
            (0, 0, -2.0, 0, 0, 0, 0, 0, 0, 0, NAN),
            "Offboard setpoint refused: NaN/Inf or absurd field",
        ),
    ],
)
def test_bad_offboard_setpoints_are_refused_whole_with_a_statustext(
    mask: int, fields: tuple, reason: str
) -> None:
    bench = VehicleBench()
    bench.ready()
    local_ned(bench, m2.MAV_FRAME_LOCAL_NED, POSITION_MASK, 1.0, 2.0, -3.0)
    good = bench.nav.offboard_mode.target
    replies = local_ned(bench, m2.MAV_FRAME_LOCAL_NED, mask, *fields)
    assert texts(replies) == [reason]
    assert replies[0][0].severity == m2.MAV_SEVERITY_WARNING
    assert replies[0][1] == GCS
    assert bench.nav.offboard_mode.target is good  # the last good one stays


def test_a_nan_in_an_ignored_field_is_fine_and_other_frames_are_refused() -> None:
    bench = VehicleBench()
    bench.ready()
    assert local_ned(bench, m2.MAV_FRAME_LOCAL_NED, POSITION_MASK, 1.0, 2.0, -3.0, NAN, NAN, NAN) == []
    assert bench.nav.offboard_mode.target.pos_enu_m == (2.0, 1.0, 3.0)
    refused = local_ned(bench, m2.MAV_FRAME_LOCAL_ENU, POSITION_MASK, 1.0, 2.0, -3.0)
    assert texts(refused) == [f"Offboard frame {m2.MAV_FRAME_LOCAL_ENU} not supported"]
    assert local_ned(bench, m2.MAV_FRAME_LOCAL_NED, POSITION_MASK, 9.0, 9.0, -9.0, target=7) == []  # not ours
    assert bench.nav.offboard_mode.target.pos_enu_m == (2.0, 1.0, 3.0)


def test_global_int_position_with_a_relative_altitude() -> None:
    bench = VehicleBench()
    bench.ready((0.0, 0.0, 0.0))
    lat, lon, _ = bench.local.enu_to_geodetic(-20.0, 30.0, 0.0)
    msg = bench.gcs.mav.set_position_target_global_int_encode(
        0, 1, 1, m2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, POSITION_MASK, round(lat * 1e7), round(lon * 1e7), 6.0,
        0, 0, 0, 0, 0, 0, 0.0, 0.0,
    )  # fmt: skip
    assert bench.send(msg) == []
    assert bench.nav.offboard_mode.target.pos_enu_m == pytest.approx((-20.0, 30.0, 6.0), abs=0.02)


def attitude_target(bench: VehicleBench, q: tuple, thrust: float, mask: int = 0b111) -> list:
    return bench.send(bench.gcs.mav.set_attitude_target_encode(0, 1, 1, mask, list(q), 0.0, 0.0, 0.0, thrust))


def test_set_attitude_target_flies_the_attitude_and_thrust_without_the_position_loop() -> None:
    bench = VehicleBench()
    bench.airborne(3.0)
    q_enu = euler_to_quat(0.1, -0.05, 1.0)
    assert attitude_target(bench, q_ned := q_enu_flu_to_ned_frd(q_enu), 0.55) == []
    target = bench.nav.offboard_mode.target
    assert target.q_enu_flu == pytest.approx(q_enu, abs=1e-6)
    assert target.thrust_norm == pytest.approx(0.55)
    assert ack_of(bench.long(m2.MAV_CMD_DO_SET_MODE, 1, 6, 0), m2.MAV_CMD_DO_SET_MODE).result == 0
    bench.periods(10)
    att_sp = bench.core.att_sp
    assert att_sp is not None
    assert att_sp.q_enu_flu_d == pytest.approx(q_enu, abs=1e-6)
    vehicle = bench.core.vehicle
    assert att_sp.thrust_acc_enu_m_s2[2] == pytest.approx(
        0.55 * 4 * vehicle.thrust_max_per_rotor_n / vehicle.mass_kg
    )
    assert bench.core.last_sp is None  # no trajectory setpoint while the attitude flies
    assert q_ned[0] >= 0.0


@pytest.mark.parametrize(
    ("q", "thrust", "mask", "reason"),
    [
        ((1.0, 0.0, 0.0, 0.0), 0.5, 1 << 7, "Offboard body-rate targets are not supported"),
        ((0.5, 0.0, 0.0, 0.0), 0.5, 0b111, "Offboard attitude refused: not a unit quaternion"),
        ((NAN, 0.0, 0.0, 0.0), 0.5, 0b111, "Offboard attitude refused: not a unit quaternion"),
        ((1.0, 0.0, 0.0, 0.0), 1.5, 0b111, "Offboard attitude refused: thrust not in [0, 1]"),
    ],
)
def test_bad_attitude_targets_are_refused(q: tuple, thrust: float, mask: int, reason: str) -> None:
    bench = VehicleBench()
    bench.ready()
    assert texts(attitude_target(bench, q, thrust, mask)) == [reason]
    assert bench.nav.offboard_mode.target is None


def test_an_attitude_target_without_thrust_is_accepted_with_thrust_ignored() -> None:
    bench = VehicleBench()
    bench.ready()
    assert attitude_target(bench, (1.0, 0.0, 0.0, 0.0), NAN, mask=0b111 | 1 << 6) == []
    target = bench.nav.offboard_mode.target
    assert target.thrust_norm is None
    assert target.q_enu_flu == pytest.approx((math.sqrt(0.5), 0.0, 0.0, math.sqrt(0.5)), abs=1e-9)  # north
