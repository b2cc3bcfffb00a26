"""Bad input over a real UDP link: the real plant and autopilot (lockstep), raw MAVLink from a GCS socket.

One vehicle serves the whole module (started once, torn down at the end). The ground station is a plain
UDP socket on 127.0.0.1 with pymavlink's generated codec (:class:`MavlinkCodec`), identity 255/190,
talking to the vehicle's ground-station link (``--gcs-port 0``).

Every exchange ends on a *sentinel*: after the request the GCS sends a PING (target 0/0); the vehicle
handles one link's datagrams in order and sends a request's replies from within the same call, so the
PING's answer arrives after everything the request caused. Waits are socket timeouts, never sleeps.

Every check asserts the documented answer and that nothing else changed: arming state, ``custom_mode``
and landed state (HEARTBEAT and EXTENDED_SYS_STATE requested with REQUEST_MESSAGE), parameter values
(PARAM_REQUEST_READ) and the stored mission (a download).

Expected results follow ``safety-and-security.md`` §1.3 and §6 A/B and the MAVLink meanings of
MAV_RESULT (DENIED: the parameters are invalid, retrying cannot help; TEMPORARILY_REJECTED: valid, but
not now). Where the autopilot answers differently the test states the correct answer and fails.
"""

from __future__ import annotations

import math
import random
import struct
import time
from collections.abc import Iterator
from dataclasses import dataclass

import pytest
from pymavlink.dialects.v10 import common as mavlink1
from pymavlink.dialects.v20 import common as m2

from autopilot.mavlink.codec import MAVLinkMessage
from sitl.supervisor import Child
from sitl.testing import VehicleSpec, start_vehicle
from tests.sitl.gcs import (
    ACCEPTED,
    DENIED,
    GCS_COMPID,
    GCS_SYSID,
    NAN,
    TEMPORARILY_REJECTED,
    UNSUPPORTED,
    VEHICLE,
    Gcs,
    Reply,
    State,
    armable,
    result_name,
)
from tests.sitl.procs import PAIR_CPU

pytestmark = pytest.mark.sitl

INF = math.inf
_FORCE = 21196

_AUTO_LOITER = (4 << 16) | (3 << 24)
_OFFBOARD_MAIN = 6
# SET_POSITION_TARGET_* type_mask: ignore velocity, acceleration, yaw and yaw rate (a position setpoint)
_POSITION_ONLY = (0b111 << 3) | (0b111 << 6) | (1 << 10) | (1 << 11)
# … ignore position, acceleration, yaw and yaw rate (a velocity setpoint)
_VELOCITY_ONLY = 0b111 | (0b111 << 6) | (1 << 10) | (1 << 11)


def item_fields(msg: MAVLinkMessage) -> tuple[object, ...]:
    """A MISSION_ITEM_INT as comparable wire fields (floats as float32 bits, so NaN equals NaN)."""
    bits = struct.pack("<5f", msg.param1, msg.param2, msg.param3, msg.param4, msg.z)
    return (
        msg.seq, msg.frame, msg.command, msg.current, msg.autocontinue, msg.x, msg.y, bits, msg.mission_type,
    )  # fmt: skip


def mission_reply(gcs: Gcs, *msgs: MAVLinkMessage) -> list[MAVLinkMessage]:
    """Mission-protocol messages addressed to us in answer to ``msgs``."""
    kinds = ("MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK", "MISSION_COUNT", "MISSION_ITEM_INT")
    return [
        m
        for m in gcs.exchange(*msgs)
        if m.get_type() in kinds and (m.target_system, m.target_component) == (GCS_SYSID, GCS_COMPID)
    ]


def one(msgs: list[MAVLinkMessage], kind: str) -> MAVLinkMessage:
    assert [m.get_type() for m in msgs] == [kind], f"expected one {kind}, got {msgs}"
    return msgs[0]


def ack_name(ack: MAVLinkMessage) -> str:
    return m2.enums["MAV_MISSION_RESULT"][ack.type].name


def download(gcs: Gcs) -> list[tuple[object, ...]]:
    """The stored mission, read with MISSION_REQUEST_LIST / MISSION_REQUEST_INT."""
    count = one(mission_reply(gcs, gcs.mav.mission_request_list_encode(*VEHICLE, 0)), "MISSION_COUNT").count
    items = []
    for seq in range(count):
        got = one(
            mission_reply(gcs, gcs.mav.mission_request_int_encode(*VEHICLE, seq, 0)), "MISSION_ITEM_INT"
        )
        assert got.seq == seq
        items.append(item_fields(got))
    gcs.send(gcs.mav.mission_ack_encode(*VEHICLE, m2.MAV_MISSION_ACCEPTED, 0))
    return items


def waypoint(
    gcs: Gcs,
    seq: int,
    lat_e7: int,
    lon_e7: int,
    z: float = 10.0,
    *,
    frame: int = m2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    command: int = m2.MAV_CMD_NAV_WAYPOINT,
    params: tuple[float, float, float, float] = (0.0, 0.0, 0.0, NAN),
) -> MAVLinkMessage:
    return gcs.mav.mission_item_int_encode(*VEHICLE, seq, frame, command, 0, 1, *params, lat_e7, lon_e7, z, 0)


# --- the vehicle ----------------------------------------------------------------------------------------


@dataclass
class Sitl:
    plant: Child
    autopilot: Child
    gcs: Gcs
    lat_e7: int
    lon_e7: int
    baseline: State
    mission: list[tuple[object, ...]]
    takeoff_alt: MAVLinkMessage

    def assert_unchanged(self) -> None:
        """Arming, mode and landed state as at the start, the vehicle's process alive."""
        assert self.autopilot.running, self.autopilot.text()
        assert self.gcs.state() == self.baseline


@pytest.fixture(scope="module")
def sitl(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Sitl]:
    # module-wide, so from the harness itself rather than the function-scoped sitl_vehicle fixture
    vehicle = start_vehicle(VehicleSpec(seed=5, cpu=PAIR_CPU), tmp_path_factory.mktemp("bad_input"))
    plant, autopilot = vehicle.plant, vehicle.autopilot
    gcs: Gcs | None = None
    try:
        gcs = Gcs(vehicle.gcs_port)
        # the link streams to every peer it has heard from: say hello, then wait for an armable vehicle
        # with a global position
        gcs.exchange(gcs.mav.heartbeat_encode(m2.MAV_TYPE_GCS, m2.MAV_AUTOPILOT_INVALID, 0, 0, 0))
        gcs.first(armable, 60.0, "SYS_STATUS with the pre-arm check passed")
        pos = gcs.first(lambda m: m.get_type() == "GLOBAL_POSITION_INT", 10.0, "GLOBAL_POSITION_INT")
        baseline = gcs.state()
        assert baseline == State(False, _AUTO_LOITER, m2.MAV_STATE_STANDBY, m2.MAV_LANDED_STATE_ON_GROUND)
        # a valid 2-item mission that every malformed upload must leave as it is
        lat, lon = int(pos.lat), int(pos.lon)
        items = [waypoint(gcs, 0, lat + 2000, lon), waypoint(gcs, 1, lat + 2000, lon + 3000, 15.0)]
        assert (
            one(mission_reply(gcs, gcs.mav.mission_count_encode(*VEHICLE, 2, 0)), "MISSION_REQUEST_INT").seq
            == 0
        )
        assert one(mission_reply(gcs, items[0]), "MISSION_REQUEST_INT").seq == 1
        ack = next(m for m in mission_reply(gcs, items[1]) if m.get_type() == "MISSION_ACK")
        assert ack.type == m2.MAV_MISSION_ACCEPTED, ack_name(ack)
        stored = download(gcs)
        assert stored == [item_fields(i) for i in items]
        yield Sitl(plant, autopilot, gcs, lat, lon, baseline, stored, gcs.param("MIS_TAKEOFF_ALT"))
    finally:
        if gcs is not None:
            gcs.close()
        vehicle.stop()


# --- commands: arguments ----------------------------------------------------------------------------------


@pytest.mark.parametrize("command", [31999, 42000, 65535])
def test_unknown_command_is_unsupported(sitl: Sitl, command: int) -> None:
    reply = sitl.gcs.command(command, 1, 2, 3, 4, 5, 6, 7)
    assert reply.result == UNSUPPORTED, reply.describe()
    sitl.assert_unchanged()


@pytest.mark.parametrize("param1", [NAN, 2.0, -1.0, INF])
def test_arm_disarm_param1_not_0_or_1_is_denied(sitl: Sitl, param1: float) -> None:
    # MAVLink: DENIED = supported command, invalid parameter (PX4 Commander answers UNSUPPORTED here,
    # safety-and-security.md B1; A5 and the MAVLink meaning say DENIED)
    reply = sitl.gcs.command(m2.MAV_CMD_COMPONENT_ARM_DISARM, param1)
    assert reply.result == DENIED, reply.describe()
    assert reply.warnings, f"no STATUSTEXT saying why: {reply.describe()}"
    sitl.assert_unchanged()


def test_set_mode_with_nan_main_mode_is_denied(sitl: Sitl) -> None:
    for params in ((1, NAN, 0), (NAN, 4, 3)):
        reply = sitl.gcs.command(m2.MAV_CMD_DO_SET_MODE, *params, NAN, NAN, NAN, NAN)
        assert reply.result == DENIED, f"{params}: {reply.describe()}"
        assert reply.warnings, f"{params}: no STATUSTEXT: {reply.describe()}"
    sitl.assert_unchanged()


@pytest.mark.parametrize(("main", "name"), [(1, "MANUAL"), (5, "ACRO"), (8, "RATTITUDE")])
def test_set_mode_to_a_px4_mode_this_vehicle_does_not_fly_is_denied(sitl: Sitl, main: int, name: str) -> None:
    reply = sitl.gcs.set_mode(main)
    assert reply.result == DENIED, reply.describe()
    assert any(name in text for text in reply.warnings), f"no STATUSTEXT naming {name}: {reply.texts}"
    for hb in reply.of_type("HEARTBEAT"):
        assert hb.custom_mode == _AUTO_LOITER
    sitl.assert_unchanged()


@pytest.mark.parametrize(("main", "name"), [(2, "ALTCTL"), (7, "STABILIZED")])
def test_set_mode_to_a_stick_mode_without_stick_input_is_temporarily_rejected(
    sitl: Sitl, main: int, name: str
) -> None:
    reply = sitl.gcs.set_mode(main)
    assert reply.result == TEMPORARILY_REJECTED, reply.describe()
    assert f"{name} denied: no manual control input" in reply.warnings, reply.texts
    sitl.assert_unchanged()


def test_set_mode_without_the_custom_mode_flag_is_denied(sitl: Sitl) -> None:
    reply = sitl.gcs.command(m2.MAV_CMD_DO_SET_MODE, 0, 4, 3)
    assert reply.result == DENIED, reply.describe()
    assert reply.warnings, reply.describe()
    sitl.assert_unchanged()


def test_set_mode_offboard_without_setpoints_is_temporarily_rejected(sitl: Sitl) -> None:
    # safety-and-security.md §1.3 and B3: a mode that is not available *now* (offboard with no setpoint
    # stream) is TEMPORARILY_REJECTED, as PX4 answers; it becomes possible once setpoints flow
    reply = sitl.gcs.set_mode(_OFFBOARD_MAIN)
    assert reply.result is not None, "no COMMAND_ACK"
    assert reply.result != ACCEPTED, reply.describe()
    sitl.assert_unchanged()
    assert reply.warnings, f"no STATUSTEXT saying why: {reply.describe()}"
    assert reply.result == TEMPORARILY_REJECTED, reply.describe()


def test_takeoff_while_disarmed_is_refused_not_because_of_nan(sitl: Sitl) -> None:
    # MAVSDK's takeoff(): all params NaN (mavsdk-vehicle-interface.md §5). Disarmed, the takeoff is valid
    # but not possible now: TEMPORARILY_REJECTED (safety-and-security.md §1.3: refused takeoff/land/RTL/
    # reposition/mode changes)
    reply = sitl.gcs.command(m2.MAV_CMD_NAV_TAKEOFF, NAN, NAN, NAN, NAN, NAN, NAN, NAN)
    assert reply.result is not None, "no COMMAND_ACK"
    assert reply.result != ACCEPTED, reply.describe()
    sitl.assert_unchanged()
    assert reply.warnings, reply.describe()
    assert not any("nan" in text.lower() or "number" in text.lower() for text in reply.warnings), reply.texts
    assert reply.result == TEMPORARILY_REJECTED, reply.describe()


@pytest.mark.parametrize("speed", [NAN, 1000.0, INF, 1e38])
def test_change_speed_nan_or_out_of_range_is_denied(sitl: Sitl, speed: float) -> None:
    reply = sitl.gcs.command(m2.MAV_CMD_DO_CHANGE_SPEED, 1, speed, -1, 0)
    assert reply.result == DENIED, reply.describe()
    assert reply.warnings, reply.describe()
    sitl.assert_unchanged()


@pytest.mark.parametrize(("lat_deg", "lon_deg"), [(95.0, None), (-95.0, None), (None, 185.0)])
def test_reposition_outside_the_globe_is_denied(
    sitl: Sitl, lat_deg: float | None, lon_deg: float | None
) -> None:
    lat = sitl.lat_e7 if lat_deg is None else round(lat_deg * 1e7)
    lon = sitl.lon_e7 if lon_deg is None else round(lon_deg * 1e7)
    reply = sitl.gcs.command_int(m2.MAV_CMD_DO_REPOSITION, NAN, 1, NAN, NAN, lat, lon, 500.0)
    assert reply.result == DENIED, reply.describe()
    assert reply.warnings, reply.describe()
    sitl.assert_unchanged()


def test_flight_commands_while_disarmed_are_temporarily_rejected(sitl: Sitl) -> None:
    # MAVSDK's land(), return_to_launch(), goto_location() and the mode changes behind them, all with NaN in
    # the unused params. Valid commands that cannot run *now* (not flying): TEMPORARILY_REJECTED
    # (safety-and-security.md §1.3, B3) with a reason that is not about NaN, and nothing changes.
    gcs = sitl.gcs
    results: dict[str, str] = {}
    texts: dict[str, list[str]] = {}
    replies = {
        "NAV_LAND": lambda: gcs.command(m2.MAV_CMD_NAV_LAND, NAN, NAN, NAN, NAN, NAN, NAN, NAN),
        "NAV_RETURN_TO_LAUNCH": lambda: gcs.command(
            m2.MAV_CMD_NAV_RETURN_TO_LAUNCH, NAN, NAN, NAN, NAN, NAN, NAN, NAN
        ),
        "DO_REPOSITION": lambda: gcs.command_int(
            m2.MAV_CMD_DO_REPOSITION,
            NAN,
            1,
            NAN,
            NAN,
            sitl.lat_e7,
            sitl.lon_e7,
            NAN,
            frame=m2.MAV_FRAME_GLOBAL,
        ),
        "DO_SET_MODE AUTO.LAND": lambda: gcs.set_mode(4, 6),
        "DO_SET_MODE AUTO.RTL": lambda: gcs.set_mode(4, 5),
        "DO_SET_MODE AUTO.TAKEOFF": lambda: gcs.set_mode(4, 2),
    }
    for name, send in replies.items():
        reply = send()
        results[name] = result_name(reply.result)
        texts[name] = reply.warnings
        assert reply.result not in (None, ACCEPTED), f"{name}: {reply.describe()}"
        assert reply.warnings, f"{name}: no STATUSTEXT saying why"
        assert not any("nan" in t.lower() or "number" in t.lower() for t in reply.warnings), texts
    sitl.assert_unchanged()
    assert set(results.values()) == {"MAV_RESULT_TEMPORARILY_REJECTED"}, f"{results}; {texts}"


def _home(gcs: Gcs) -> tuple[int, int, int]:
    reply = gcs.command(
        m2.MAV_CMD_REQUEST_MESSAGE, m2.MAVLINK_MSG_ID_HOME_POSITION, NAN, NAN, NAN, NAN, gcs.nonce()
    )
    assert reply.result == ACCEPTED, reply.describe()
    (home,) = reply.of_type("HOME_POSITION")
    return home.latitude, home.longitude, home.altitude


def test_set_home_with_non_finite_or_out_of_range_position_is_denied(sitl: Sitl) -> None:
    # safety-and-security.md §1.3 / B4: DO_SET_HOME with non-finite lat/lon/alt → DENIED; home unchanged
    gcs = sitl.gcs
    before = _home(gcs)
    lat, lon = sitl.lat_e7, sitl.lon_e7
    cases = {
        "COMMAND_LONG lat NaN": lambda: gcs.command(
            m2.MAV_CMD_DO_SET_HOME, 0, NAN, NAN, NAN, NAN, lon / 1e7, 500.0
        ),
        "COMMAND_LONG alt NaN": lambda: gcs.command(
            m2.MAV_CMD_DO_SET_HOME, 0, NAN, NAN, NAN, lat / 1e7, lon / 1e7, NAN
        ),
        "COMMAND_LONG lon Inf": lambda: gcs.command(
            m2.MAV_CMD_DO_SET_HOME, 0, NAN, NAN, NAN, lat / 1e7, INF, 500.0
        ),
        "COMMAND_INT lat 95": lambda: gcs.command_int(
            m2.MAV_CMD_DO_SET_HOME, 0, NAN, NAN, NAN, 950_000_000, lon, 500.0
        ),
        "COMMAND_INT alt Inf": lambda: gcs.command_int(
            m2.MAV_CMD_DO_SET_HOME, 0, NAN, NAN, NAN, lat, lon, INF
        ),
    }
    for name, send in cases.items():
        reply = send()
        assert reply.result == DENIED, f"{name}: {reply.describe()}"
        assert reply.warnings, f"{name}: no STATUSTEXT"
    # until the first arming, home follows the estimate (provisional home): a few mm of noise, not a new home
    after = _home(gcs)
    assert abs(after[0] - before[0]) < 100 and abs(after[1] - before[1]) < 100, (before, after)  # < ~1 m
    assert abs(after[2] - before[2]) < 1000, (before, after)  # mm
    sitl.assert_unchanged()


def test_flight_termination_while_disarmed_is_denied(sitl: Sitl) -> None:
    # safety-and-security.md §1.3 / B4: DO_FLIGHTTERMINATION while disarmed → DENIED (as PX4)
    reply = sitl.gcs.command(m2.MAV_CMD_DO_FLIGHTTERMINATION, 1, NAN, NAN, NAN, NAN, NAN, NAN)
    sitl.assert_unchanged()
    assert reply.result == DENIED, reply.describe()


# --- SET_MESSAGE_INTERVAL and REQUEST_MESSAGE ---------------------------------------------------------


def test_set_message_interval_bad_arguments(sitl: Sitl) -> None:
    gcs = sitl.gcs
    nan_id = gcs.command(m2.MAV_CMD_SET_MESSAGE_INTERVAL, NAN, 100_000)
    assert nan_id.result == DENIED, nan_id.describe()
    assert nan_id.warnings, nan_id.describe()
    nan_interval = gcs.command(m2.MAV_CMD_SET_MESSAGE_INTERVAL, m2.MAVLINK_MSG_ID_ATTITUDE, NAN)
    assert nan_interval.result == DENIED, nan_interval.describe()
    for unknown in (12345, 0xFFFFFF):
        reply = gcs.command(m2.MAV_CMD_SET_MESSAGE_INTERVAL, unknown, 100_000)
        assert reply.result == UNSUPPORTED, f"{unknown}: {reply.describe()}"
    # the ATTITUDE stream is untouched by all of that
    gcs.first(lambda m: m.get_type() == "ATTITUDE", 1.0, "ATTITUDE")
    sitl.assert_unchanged()


def test_set_message_interval_minus_one_stops_and_zero_restores(sitl: Sitl) -> None:
    gcs = sitl.gcs
    stop = gcs.command(m2.MAV_CMD_SET_MESSAGE_INTERVAL, m2.MAVLINK_MSG_ID_ATTITUDE, -1, NAN, NAN, NAN, NAN, 0)
    assert stop.result == ACCEPTED, stop.describe()
    try:
        # 20 Hz by default: 0.5 s without one means the stream is off (the sentinel flushed the queue)
        late = [m for m in gcs.messages(0.5) if m.get_type() == "ATTITUDE"]
        assert not late, f"{len(late)} ATTITUDE after interval -1"
        assert gcs.first(lambda m: m.get_type() == "ATTITUDE_QUATERNION", 1.0, "ATTITUDE_QUATERNION")
    finally:
        restore = gcs.command(
            m2.MAV_CMD_SET_MESSAGE_INTERVAL, m2.MAVLINK_MSG_ID_ATTITUDE, 0, NAN, NAN, NAN, NAN, 0
        )
    assert restore.result == ACCEPTED, restore.describe()
    gcs.first(lambda m: m.get_type() == "ATTITUDE", 1.0, "ATTITUDE after interval 0 (default rate)")
    sitl.assert_unchanged()


def test_request_message_unknown_nan_and_autopilot_version(sitl: Sitl) -> None:
    gcs = sitl.gcs
    for unknown in (12345, 0xFFFFFF):
        reply = gcs.command(m2.MAV_CMD_REQUEST_MESSAGE, unknown)
        assert reply.result == UNSUPPORTED, f"{unknown}: {reply.describe()}"
    nan_id = gcs.command(m2.MAV_CMD_REQUEST_MESSAGE, NAN)
    assert nan_id.result == DENIED, nan_id.describe()
    # NaN in the unused params 2-6 is "unset", not an error
    version = gcs.command(
        m2.MAV_CMD_REQUEST_MESSAGE, m2.MAVLINK_MSG_ID_AUTOPILOT_VERSION, NAN, NAN, NAN, NAN, NAN, 0
    )
    assert version.result == ACCEPTED, version.describe()
    (av,) = version.of_type("AUTOPILOT_VERSION")
    assert av.capabilities & m2.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    sitl.assert_unchanged()


# --- retransmissions ----------------------------------------------------------------------------------


def test_retransmitted_request_is_acked_again_but_answered_once(sitl: Sitl) -> None:
    gcs = sitl.gcs
    nonce = gcs.nonce()
    version = m2.MAVLINK_MSG_ID_AUTOPILOT_VERSION
    first = gcs.command(m2.MAV_CMD_REQUEST_MESSAGE, version, NAN, NAN, NAN, NAN, nonce, 0)
    again = gcs.command(m2.MAV_CMD_REQUEST_MESSAGE, version, NAN, NAN, NAN, NAN, nonce, 0, confirmation=1)
    assert (first.result, again.result) == (ACCEPTED, ACCEPTED), (first.describe(), again.describe())
    assert len(first.of_type("AUTOPILOT_VERSION")) == 1
    assert not again.of_type("AUTOPILOT_VERSION"), "a retransmission was executed again"


def test_retransmitted_refusal_is_acked_again_with_the_same_result(sitl: Sitl) -> None:
    gcs = sitl.gcs
    first = gcs.command(m2.MAV_CMD_COMPONENT_ARM_DISARM, 3)
    again = gcs.command(m2.MAV_CMD_COMPONENT_ARM_DISARM, 3, confirmation=1)
    assert first.result == again.result == DENIED, (first.describe(), again.describe())
    assert first.warnings, first.describe()
    assert not again.warnings, f"a retransmission ran again (second STATUSTEXT): {again.texts}"
    sitl.assert_unchanged()


# --- targeting -------------------------------------------------------------------------------------------


def test_commands_for_another_system_or_component_get_no_ack(sitl: Sitl) -> None:
    gcs = sitl.gcs
    gcs.drain()
    foreign = [
        gcs.command_long(m2.MAV_CMD_COMPONENT_ARM_DISARM, 1, target=(7, 1)),
        gcs.command_long(m2.MAV_CMD_COMPONENT_ARM_DISARM, 1, target=(7, 0)),
        gcs.command_long(m2.MAV_CMD_COMPONENT_ARM_DISARM, 1, target=(1, 42)),
        gcs.command_long(m2.MAV_CMD_DO_SET_MODE, 1, 6, 0, target=(7, 1)),
        gcs.command_long(m2.MAV_CMD_REQUEST_MESSAGE, m2.MAVLINK_MSG_ID_AUTOPILOT_VERSION, target=(7, 1)),
        gcs.mav.command_int_encode(7, 1, 0, m2.MAV_CMD_DO_REPOSITION, 0, 0, NAN, 1, NAN, NAN, 0, 0, 500.0),
    ]
    gcs.send(*foreign)
    acks = [m for m in gcs.messages(1.0) if m.get_type() == "COMMAND_ACK"]
    assert not acks, f"ACKs for commands not addressed to us: {acks}"
    sitl.assert_unchanged()


def test_broadcast_command_is_answered(sitl: Sitl) -> None:
    gcs = sitl.gcs
    for target in ((0, 0), (0, 1), (1, 0)):
        version = m2.MAVLINK_MSG_ID_AUTOPILOT_VERSION
        reply = gcs.command(
            m2.MAV_CMD_REQUEST_MESSAGE, version, NAN, NAN, NAN, NAN, gcs.nonce(), target=target
        )
        assert reply.result == ACCEPTED, f"{target}: {reply.describe()}"
        assert len(reply.of_type("AUTOPILOT_VERSION")) == 1
    refused = gcs.command(m2.MAV_CMD_COMPONENT_ARM_DISARM, 4, target=(0, 0))
    assert refused.result == DENIED, refused.describe()
    sitl.assert_unchanged()


# --- armed on the ground --------------------------------------------------------------------------------


def _disarm(sitl: Sitl) -> None:
    gcs = sitl.gcs
    state = gcs.state()
    if state.armed:
        gcs.command(m2.MAV_CMD_COMPONENT_ARM_DISARM, 0, _FORCE, NAN, NAN, NAN, NAN, NAN)
        state = gcs.state()
    assert not state.armed


def test_arm_retransmit_and_reboot_while_armed(sitl: Sitl) -> None:
    gcs = sitl.gcs
    try:
        # MAVSDK's arm(): p2..p7 NaN; the retransmission (confirmation 1) is acked again and arms once
        mark = len(gcs.armed_log)
        arm = gcs.command(m2.MAV_CMD_COMPONENT_ARM_DISARM, 1, NAN, NAN, NAN, NAN, NAN, NAN)
        assert arm.result == ACCEPTED, arm.describe()
        armed = gcs.state()
        assert armed.armed, armed
        assert armed.custom_mode == _AUTO_LOITER
        again = gcs.command(m2.MAV_CMD_COMPONENT_ARM_DISARM, 1, NAN, NAN, NAN, NAN, NAN, NAN, confirmation=1)
        assert again.result == ACCEPTED, again.describe()
        # the first arm's own "Armed" event (INFO, broadcast at the next position-loop tick) may arrive in
        # this window; what must not come is a second execution or a refusal
        replies = [
            m
            for m in again.msgs
            if m.get_type() == "COMMAND_ACK"
            or (m.get_type() == "STATUSTEXT" and m.text.rstrip("\x00") != "Armed")
        ]
        assert [m.get_type() for m in replies] == ["COMMAND_ACK"], [
            (m.get_type(), getattr(m, "text", None)) for m in again.msgs
        ]
        assert gcs.state() == armed
        # B8: reboot while armed → DENIED, still armed
        for p1 in (1, 2):
            reboot = gcs.command(m2.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, p1, 0, NAN, NAN, NAN, NAN, NAN)
            assert reboot.result == DENIED, f"p1={p1}: {reboot.describe()}"
            assert reboot.warnings, reboot.describe()
        assert gcs.state() == armed
        # MAVSDK's disarm(): p2..p7 NaN
        disarm = gcs.command(m2.MAV_CMD_COMPONENT_ARM_DISARM, 0, NAN, NAN, NAN, NAN, NAN, NAN)
        assert disarm.result == ACCEPTED, disarm.describe()
        assert not gcs.state().armed
        # every HEARTBEAT seen meanwhile (streamed and requested): one arming, one disarming
        transitions = [
            a for k, a in enumerate(gcs.armed_log[mark:]) if k == 0 or a != gcs.armed_log[mark + k - 1]
        ]
        assert transitions in ([False, True, False], [True, False]), gcs.armed_log[mark:]
    finally:
        _disarm(sitl)
    sitl.assert_unchanged()


def test_shell_and_log_services_are_ignored(sitl: Sitl) -> None:
    # safety-and-security.md B8: no shell (SERIAL_CONTROL) and no log download (LOG_REQUEST_*) on this
    # vehicle; they get no answer and change nothing (MAVLink FTP is NAKed: tests/unit/test_params_service)
    gcs = sitl.gcs
    mav = gcs.mav
    requests = [
        mav.serial_control_encode(10, 0x02 | 0x04, 0, 0, 9, list(b"reboot\n") + [0] * 63),
        mav.log_request_list_encode(*VEHICLE, 0, 0xFFFF),
        mav.log_request_data_encode(*VEHICLE, 0, 0, 90),
        mav.log_erase_encode(*VEHICLE),
    ]
    answers = [m.get_type() for m in gcs.exchange(*requests)]
    assert not {"SERIAL_CONTROL", "LOG_ENTRY", "LOG_DATA", "COMMAND_ACK"} & set(answers), answers
    sitl.assert_unchanged()


def test_arm_disarm_arm_within_the_dedupe_window_arms_again(sitl: Sitl) -> None:
    # MAVSDK serializes commands with the same id and sends confirmation 0 every time: arm(), disarm(),
    # arm() are three new commands. Whatever is acked ACCEPTED must have happened.
    gcs = sitl.gcs
    try:
        results = []
        for p1 in (1, 0, 1):
            reply = gcs.command(m2.MAV_CMD_COMPONENT_ARM_DISARM, p1, 0, 0, 0, 0, 0, 0)
            results.append(result_name(reply.result))
        assert results == ["MAV_RESULT_ACCEPTED"] * 3
        state = gcs.state()
        assert state.armed, f"third ARM acked ACCEPTED but the vehicle is disarmed: {state}"
    finally:
        _disarm(sitl)
    sitl.assert_unchanged()


def test_nan_in_reserved_params_takeoff_and_land_behave_normally(sitl: Sitl) -> None:
    # MAVSDK's arm(), takeoff() and land(): every unused param NaN (PX4 test_mavlink_param_validation:
    # NaN in reserved slots is accepted)
    gcs = sitl.gcs
    try:
        arm = gcs.command(m2.MAV_CMD_COMPONENT_ARM_DISARM, 1, 0, NAN, NAN, NAN, NAN, NAN)
        assert arm.result == ACCEPTED, arm.describe()
        takeoff = gcs.command(m2.MAV_CMD_NAV_TAKEOFF, NAN, NAN, NAN, NAN, NAN, NAN, NAN)
        # a long action: IN_PROGRESS first, the final ACCEPTED when the climb is done
        assert takeoff.result == m2.MAV_RESULT_IN_PROGRESS, takeoff.describe()
        # AUTO.TAKEOFF, or already AUTO.LOITER: in lockstep a 2.5 m climb can end before the next heartbeat
        assert gcs.state().custom_mode in ((4 << 16) | (2 << 24), _AUTO_LOITER)
        land = gcs.command(m2.MAV_CMD_NAV_LAND, NAN, NAN, NAN, NAN, NAN, NAN, NAN)
        assert land.result == ACCEPTED, land.describe()
        # AUTO.LAND until the land detector sees the touchdown (it barely left the ground), then disarmed
        after = gcs.state()
        assert (after.armed, after.custom_mode) in ((True, (4 << 16) | (6 << 24)), (False, _AUTO_LOITER)), (
            after
        )
        gcs.first(
            lambda m: m.get_type() == "HEARTBEAT" and not m.base_mode & m2.MAV_MODE_FLAG_SAFETY_ARMED,
            20.0,
            "disarmed HEARTBEAT after the landing",
        )
    finally:
        _disarm(sitl)
    sitl.assert_unchanged()


# --- parameters -----------------------------------------------------------------------------------------


def _param_set(gcs: Gcs, name: bytes, value: float, kind: int, target: tuple[int, int] = VEHICLE) -> Reply:
    return Reply(gcs.exchange(gcs.mav.param_set_encode(*target, name, value, kind)))


@pytest.mark.parametrize(
    ("value", "kind"),
    [(1000.0, m2.MAV_PARAM_TYPE_REAL32), (0.0, m2.MAV_PARAM_TYPE_REAL32), (NAN, m2.MAV_PARAM_TYPE_REAL32),
     (INF, m2.MAV_PARAM_TYPE_REAL32), (5.0, m2.MAV_PARAM_TYPE_INT32)],
)  # fmt: skip
def test_param_set_refused_echoes_the_old_value(sitl: Sitl, value: float, kind: int) -> None:
    gcs = sitl.gcs
    old = sitl.takeoff_alt
    reply = _param_set(gcs, b"MIS_TAKEOFF_ALT", value, kind)
    echoes = reply.of_type("PARAM_VALUE")
    assert len(echoes) == 1, reply.msgs
    assert echoes[0].param_id == "MIS_TAKEOFF_ALT"
    assert struct.pack("<f", echoes[0].param_value) == struct.pack("<f", old.param_value)
    assert echoes[0].param_type == old.param_type == m2.MAV_PARAM_TYPE_REAL32
    assert reply.warnings, f"no STATUSTEXT saying why: {reply.msgs}"
    now = gcs.param("MIS_TAKEOFF_ALT")
    assert struct.pack("<f", now.param_value) == struct.pack("<f", old.param_value)
    sitl.assert_unchanged()


def test_param_set_int_out_of_range_echoes_the_old_value(sitl: Sitl) -> None:
    gcs = sitl.gcs
    old = gcs.param("MPC_TILT_COMP")
    wire = struct.unpack("<f", struct.pack("<i", 7))[0]  # PX4 byte-wise INT32
    reply = _param_set(gcs, b"MPC_TILT_COMP", wire, m2.MAV_PARAM_TYPE_INT32)
    echoes = reply.of_type("PARAM_VALUE")
    assert len(echoes) == 1, reply.msgs
    assert struct.pack("<f", echoes[0].param_value) == struct.pack("<f", old.param_value)
    assert reply.warnings, reply.msgs
    assert struct.pack("<f", gcs.param("MPC_TILT_COMP").param_value) == struct.pack("<f", old.param_value)


@pytest.mark.parametrize("name", [b"NO_SUCH_PARAM", b"X" * 16, b"../../etc/passwd", b"MIS_TAKEOFF_AL"])
def test_param_set_unknown_name_gets_statustext_only(sitl: Sitl, name: bytes) -> None:
    reply = _param_set(sitl.gcs, name, 3.0, m2.MAV_PARAM_TYPE_REAL32)
    assert not reply.of_type("PARAM_VALUE"), reply.msgs
    assert reply.warnings, f"no STATUSTEXT: {reply.msgs}"
    now = sitl.gcs.param("MIS_TAKEOFF_ALT")
    assert struct.pack("<f", now.param_value) == struct.pack("<f", sitl.takeoff_alt.param_value)


def test_param_set_for_another_system_or_broadcast_is_ignored(sitl: Sitl) -> None:
    gcs = sitl.gcs
    for target in ((7, 1), (0, 0), (1, 42)):
        reply = _param_set(gcs, b"MIS_TAKEOFF_ALT", 3.0, m2.MAV_PARAM_TYPE_REAL32, target)
        assert not reply.of_type("PARAM_VALUE"), f"{target}: {reply.msgs}"
    now = gcs.param("MIS_TAKEOFF_ALT")
    assert struct.pack("<f", now.param_value) == struct.pack("<f", sitl.takeoff_alt.param_value)


# --- mission uploads -------------------------------------------------------------------------------------


def _start_upload(gcs: Gcs, count: int) -> None:
    got = one(mission_reply(gcs, gcs.mav.mission_count_encode(*VEHICLE, count, 0)), "MISSION_REQUEST_INT")
    assert got.seq == 0


def _cancel_upload(gcs: Gcs) -> None:
    gcs.send(gcs.mav.mission_ack_encode(*VEHICLE, m2.MAV_MISSION_OPERATION_CANCELLED, 0))


def _bad_item(sitl: Sitl, name: str) -> MAVLinkMessage:
    gcs, lat, lon = sitl.gcs, sitl.lat_e7, sitl.lon_e7
    return {
        "lat": waypoint(gcs, 1, 950_000_000, lon),
        "lat_max_int": waypoint(gcs, 1, 2**31 - 1, lon),
        "lon": waypoint(gcs, 1, lat, 1_850_000_000),
        "alt": waypoint(gcs, 1, lat, lon, 1e6),
        "alt_nan": waypoint(gcs, 1, lat, lon, NAN),
        "frame": waypoint(gcs, 1, lat, lon, frame=99),
        "terrain_frame": waypoint(gcs, 1, lat, lon, frame=m2.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT),
        "do_jump": waypoint(gcs, 1, 0, 0, 0.0, frame=m2.MAV_FRAME_MISSION, command=m2.MAV_CMD_DO_JUMP,
                            params=(0.0, 3.0, 0.0, 0.0)),
        "unknown_command": waypoint(gcs, 1, lat, lon, command=31999),
        "inf_param": waypoint(gcs, 1, lat, lon, params=(INF, 0.0, 0.0, NAN)),
    }[name]  # fmt: skip


@pytest.mark.parametrize(
    ("bad", "result"),
    [
        ("lat", m2.MAV_MISSION_INVALID_PARAM5_X),
        ("lat_max_int", m2.MAV_MISSION_INVALID_PARAM5_X),
        ("lon", m2.MAV_MISSION_INVALID_PARAM6_Y),
        ("alt", m2.MAV_MISSION_INVALID_PARAM7),
        ("alt_nan", m2.MAV_MISSION_INVALID_PARAM7),
        ("frame", m2.MAV_MISSION_UNSUPPORTED_FRAME),
        ("terrain_frame", m2.MAV_MISSION_UNSUPPORTED_FRAME),
        ("do_jump", m2.MAV_MISSION_UNSUPPORTED),
        ("unknown_command", m2.MAV_MISSION_UNSUPPORTED),
        ("inf_param", m2.MAV_MISSION_INVALID_PARAM1),
    ],
)
def test_mission_upload_with_a_bad_item_is_refused_and_the_old_mission_kept(
    sitl: Sitl, bad: str, result: int
) -> None:
    gcs = sitl.gcs
    _start_upload(gcs, 2)
    # item 0 is fine: the refusal of item 1 must not leave half a new mission behind
    assert (
        one(mission_reply(gcs, waypoint(gcs, 0, sitl.lat_e7, sitl.lon_e7, 20.0)), "MISSION_REQUEST_INT").seq
        == 1
    )
    ack = one(mission_reply(gcs, _bad_item(sitl, bad)), "MISSION_ACK")
    assert ack.type == result, f"{bad}: {ack_name(ack)}, want {m2.enums['MAV_MISSION_RESULT'][result].name}"
    assert ack.mission_type == 0
    assert download(gcs) == sitl.mission
    sitl.assert_unchanged()


def _upload(gcs: Gcs, mission_type: int, items: list[MAVLinkMessage]) -> tuple[MAVLinkMessage, Reply]:
    """Upload ``items`` as the ``mission_type`` plan: the MISSION_ACK that ends it, and the last reply
    (its STATUSTEXTs say why a plan was refused)."""
    reply = mission_reply(gcs, gcs.mav.mission_count_encode(*VEHICLE, len(items), mission_type))
    for item in items:
        assert one(reply, "MISSION_REQUEST_INT").seq == item.seq
        last = Reply(gcs.exchange(item))
        reply = [m for m in last.msgs if m.get_type().startswith("MISSION_")]
    return one([m for m in reply if m.get_type() == "MISSION_ACK"], "MISSION_ACK"), last


def test_mission_leaving_the_geofence_is_refused_at_upload(sitl: Sitl) -> None:
    # safety-and-security.md A6 (PX4's mission feasibility check): a waypoint outside the fence ends the
    # upload with INVALID_PARAM5_X, or above GF_MAX_VER_DIST with INVALID_PARAM7; the old mission stays
    gcs, lat, lon = sitl.gcs, sitl.lat_e7, sitl.lon_e7
    circle = gcs.mav.mission_item_int_encode(
        *VEHICLE, 0, m2.MAV_FRAME_GLOBAL, m2.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, 0, 1,
        100.0, 0.0, 0.0, 0.0, lat, lon, 0.0, m2.MAV_MISSION_TYPE_FENCE,
    )  # fmt: skip
    fence, _ = _upload(gcs, m2.MAV_MISSION_TYPE_FENCE, [circle])
    assert fence.type == m2.MAV_MISSION_ACCEPTED, ack_name(fence)
    old_ver = gcs.param("GF_MAX_VER_DIST")
    try:
        # 0.0018° of latitude is 200 m north, beyond the 100 m circle around the vehicle
        ack, reply = _upload(gcs, 0, [waypoint(gcs, 0, lat + 2000, lon), waypoint(gcs, 1, lat + 18_000, lon)])
        assert ack.type == m2.MAV_MISSION_INVALID_PARAM5_X, ack_name(ack)
        assert any("item 1 outside the fence" in t for t in reply.texts), reply.texts
        assert download(gcs) == sitl.mission
        # inside the circle, but 30 m above home with GF_MAX_VER_DIST 25 m
        assert _param_set(gcs, b"GF_MAX_VER_DIST", 25.0, m2.MAV_PARAM_TYPE_REAL32).of_type("PARAM_VALUE")
        high, _ = _upload(gcs, 0, [waypoint(gcs, 0, lat + 2000, lon, 20.0), waypoint(gcs, 1, lat, lon, 30.0)])
        assert high.type == m2.MAV_MISSION_INVALID_PARAM7, ack_name(high)
        assert download(gcs) == sitl.mission
        # the same mission at 20 m fits: accepted (then the original is put back)
        fits = [waypoint(gcs, 0, lat + 2000, lon, 20.0), waypoint(gcs, 1, lat, lon, 20.0)]
        assert _upload(gcs, 0, fits)[0].type == m2.MAV_MISSION_ACCEPTED
    finally:
        _param_set(gcs, b"GF_MAX_VER_DIST", old_ver.param_value, m2.MAV_PARAM_TYPE_REAL32)
        gcs.exchange(gcs.mav.mission_clear_all_encode(*VEHICLE, m2.MAV_MISSION_TYPE_FENCE))
        original = [
            waypoint(gcs, 0, lat + 2000, lon), waypoint(gcs, 1, lat + 2000, lon + 3000, 15.0)
        ]  # fmt: skip
        assert _upload(gcs, 0, original)[0].type == m2.MAV_MISSION_ACCEPTED
    assert download(gcs) == sitl.mission
    assert gcs.param("GF_MAX_VER_DIST").param_value == old_ver.param_value
    sitl.assert_unchanged()


@pytest.mark.parametrize("count", [501, 65535])
def test_mission_count_too_large_is_no_space(sitl: Sitl, count: int) -> None:
    gcs = sitl.gcs
    ack = one(mission_reply(gcs, gcs.mav.mission_count_encode(*VEHICLE, count, 0)), "MISSION_ACK")
    assert ack.type == m2.MAV_MISSION_NO_SPACE, ack_name(ack)
    assert download(gcs) == sitl.mission


def test_mission_item_beyond_count_is_invalid_sequence(sitl: Sitl) -> None:
    gcs = sitl.gcs
    _start_upload(gcs, 2)
    ack = one(mission_reply(gcs, waypoint(gcs, 5, sitl.lat_e7, sitl.lon_e7)), "MISSION_ACK")
    assert ack.type == m2.MAV_MISSION_INVALID_SEQUENCE, ack_name(ack)
    assert download(gcs) == sitl.mission


def test_mission_items_out_of_order_are_re_requested_or_dropped(sitl: Sitl) -> None:
    gcs = sitl.gcs
    lat, lon = sitl.lat_e7, sitl.lon_e7
    _start_upload(gcs, 3)
    try:
        # item 1 before item 0: item 0 was lost, ask for it again
        ahead = one(mission_reply(gcs, waypoint(gcs, 1, lat, lon)), "MISSION_REQUEST_INT")
        assert ahead.seq == 0
        assert one(mission_reply(gcs, waypoint(gcs, 0, lat, lon)), "MISSION_REQUEST_INT").seq == 1
        # item 0 again: a duplicate, dropped without an error (a resend of the request for 1 is fine)
        dup = mission_reply(gcs, waypoint(gcs, 0, lat, lon))
        assert all(m.get_type() == "MISSION_REQUEST_INT" and m.seq == 1 for m in dup), dup
    finally:
        _cancel_upload(gcs)
    assert download(gcs) == sitl.mission
    sitl.assert_unchanged()


def test_mission_download_request_beyond_count_is_invalid_sequence(sitl: Sitl) -> None:
    gcs = sitl.gcs
    count = one(mission_reply(gcs, gcs.mav.mission_request_list_encode(*VEHICLE, 0)), "MISSION_COUNT")
    assert count.count == len(sitl.mission)
    ack = one(mission_reply(gcs, gcs.mav.mission_request_int_encode(*VEHICLE, 9, 0)), "MISSION_ACK")
    assert ack.type == m2.MAV_MISSION_INVALID_SEQUENCE, ack_name(ack)
    assert download(gcs) == sitl.mission


def test_abandoned_mission_upload_times_out_within_5_s(sitl: Sitl) -> None:
    # safety-and-security.md A6: the upload state machine resets within 5 s, the old mission untouched
    gcs = sitl.gcs
    _start_upload(gcs, 2)
    started = time.monotonic()
    ack = gcs.first(
        lambda m: m.get_type() == "MISSION_ACK" and m.target_system == GCS_SYSID, 5.0, "MISSION_ACK (timeout)"
    )
    assert time.monotonic() - started < 5.0
    assert ack.type == m2.MAV_MISSION_OPERATION_CANCELLED, ack_name(ack)
    assert download(gcs) == sitl.mission


# --- offboard setpoints -------------------------------------------------------------------------------------


def _setpoint(gcs: Gcs, mask: int, pos: tuple[float, float, float], rest: float = 0.0) -> MAVLinkMessage:
    return gcs.mav.set_position_target_local_ned_encode(
        0, *VEHICLE, m2.MAV_FRAME_LOCAL_NED, mask, *pos, rest, rest, rest, rest, rest, rest, rest, rest
    )


def _offboard_refused(sitl: Sitl, context: str = "") -> None:
    """DO_SET_MODE OFFBOARD is refused: no setpoint was taken.

    If it was taken after all, the mode is put back and the setpoint left to go stale (COM_OF_LOSS_T,
    1 s) before the failure is reported, so it cannot make a later check pass.
    """
    gcs = sitl.gcs
    reply = gcs.set_mode(_OFFBOARD_MAIN)
    if reply.result == ACCEPTED:
        assert gcs.set_mode(4, 3).result == ACCEPTED
        for _ in range(5):
            gcs.first(lambda m: m.get_type() == "HEARTBEAT", 2.0, "HEARTBEAT")
            retry = gcs.set_mode(_OFFBOARD_MAIN)
            if retry.result != ACCEPTED:
                break
            assert gcs.set_mode(4, 3).result == ACCEPTED
    assert reply.result in (DENIED, TEMPORARILY_REJECTED), (
        f"offboard after a bad setpoint: {reply.describe()} {context}"
    )


@pytest.mark.parametrize(
    ("mask", "pos", "rest"),
    [
        (_POSITION_ONLY, (NAN, 0.0, -5.0), 0.0),
        (_POSITION_ONLY, (0.0, 0.0, INF), 0.0),
        (_VELOCITY_ONLY, (0.0, 0.0, 0.0), NAN),
        (_VELOCITY_ONLY, (0.0, 0.0, 0.0), -INF),
        (0, (0.0, 0.0, -5.0), NAN),
    ],
)
def test_offboard_setpoint_with_nan_or_inf_is_refused(
    sitl: Sitl, mask: int, pos: tuple[float, float, float], rest: float
) -> None:
    reply = Reply(sitl.gcs.exchange(_setpoint(sitl.gcs, mask, pos, rest)))
    assert reply.warnings, f"no STATUSTEXT refusing the setpoint: {reply.msgs}"
    _offboard_refused(sitl)
    sitl.assert_unchanged()


@pytest.mark.parametrize("value", [1e38, -1e38])
def test_offboard_setpoint_of_1e38_is_refused(sitl: Sitl, value: float) -> None:
    # safety-and-security.md A4: NaN, ±Inf, ±1e38 and denormals in an unmasked field: not applied
    reply = Reply(sitl.gcs.exchange(_setpoint(sitl.gcs, _POSITION_ONLY, (value, 0.0, -5.0))))
    _offboard_refused(sitl, f"(the setpoint got STATUSTEXTs {reply.texts})")
    sitl.assert_unchanged()
    assert reply.warnings, f"no STATUSTEXT refusing the setpoint: {reply.msgs}"


def test_offboard_setpoint_with_nan_only_in_masked_fields_is_taken(sitl: Sitl) -> None:
    # A4 checks "every float field not masked out by type_mask"; masked fields are not read (PX4), and NaN
    # is how some senders fill them. The setpoint counts: OFFBOARD may be entered (then left again).
    gcs = sitl.gcs
    reply = Reply(gcs.exchange(_setpoint(gcs, _POSITION_ONLY, (0.0, 0.0, -2.0), NAN)))
    offboard = gcs.set_mode(_OFFBOARD_MAIN)
    if offboard.result == ACCEPTED:
        back = gcs.set_mode(4, 3)
        assert back.result == ACCEPTED, back.describe()
    sitl.assert_unchanged()
    assert not reply.warnings, f"setpoint refused for NaN in masked-out fields: {reply.texts}"
    assert offboard.result == ACCEPTED, offboard.describe()


# --- fuzz ------------------------------------------------------------------------------------------------


def _fuzz_datagrams(gcs: Gcs, rng: random.Random, count: int) -> list[bytes]:
    """``count`` malformed datagrams from the dictionary of safety-and-security.md §2.5.

    Valid frames used as templates are harmless if one ever got through (addressed to system 7, or
    refused anyway); the mutations break them (CRC, length, ids, flags) or replace them with noise.
    """
    mav = gcs.mav
    templates = [
        gcs.codec.encode(m)
        for m in (
            mav.heartbeat_encode(m2.MAV_TYPE_GCS, m2.MAV_AUTOPILOT_INVALID, 0, 0, 0),
            mav.command_long_encode(7, 1, m2.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0),
            mav.command_long_encode(
                1, 1, m2.MAV_CMD_COMPONENT_ARM_DISARM, 0, 2, NAN, NAN, NAN, NAN, NAN, NAN
            ),
            mav.param_set_encode(7, 1, b"MIS_TAKEOFF_ALT", 50.0, m2.MAV_PARAM_TYPE_REAL32),
            mav.mission_count_encode(7, 1, 65535, 0),
            mav.mission_item_int_encode(7, 1, 0, 6, 16, 0, 1, 0, 0, 0, NAN, 2**31 - 1, -(2**31), NAN, 0),
            _setpoint(gcs, 0, (NAN, INF, -INF), 1e38),
            mav.ping_encode(1, 1, 7, 1),
        )
    ]
    v1 = mavlink1.MAVLink(None, srcSystem=255, srcComponent=190)
    v1_frame = bytes(v1.heartbeat_encode(6, 8, 0, 0, 0).pack(v1))
    zero = m2.MAVLink(None, srcSystem=0, srcComponent=0)
    zero_frame = bytes(zero.heartbeat_encode(6, 8, 0, 0, 0).pack(zero))
    out: list[bytes] = []
    for _ in range(count):
        frame = bytearray(rng.choice(templates))
        kind = rng.randrange(11)
        if kind == 0:  # noise
            out.append(rng.randbytes(rng.randint(1, 300)))
            continue
        if kind == 1:  # noise behind a v2 start marker
            out.append(b"\xfd" + rng.randbytes(rng.randint(0, 299)))
            continue
        if kind == 2:  # bad CRC
            frame[-1 - rng.randrange(2)] ^= 1 + rng.randrange(255)
        elif kind == 3:  # truncated
            frame = frame[: rng.randrange(1, len(frame))]
        elif kind == 4:  # len field wrong (bigger, smaller or 0)
            frame[1] = rng.choice([0, max(0, frame[1] - 1), min(255, frame[1] + 1), rng.randrange(256)])
        elif kind == 5:  # unknown msgid, up to 0xFFFFFF
            msgid = rng.choice([0xFFFFFF, rng.randrange(20000, 0xFFFFFF)])
            frame[7:10] = msgid.to_bytes(3, "little")
        elif kind == 6:  # incompat flags other than 0x01
            frame[2] = rng.randrange(2, 256)
        elif kind == 7:  # signed flag without the signature trailer
            frame[2] |= 0x01
        elif kind == 8:  # MAVLink 1, or sysid/compid 0 (valid frames: a heartbeat, harmless)
            frame = bytearray(rng.choice([v1_frame, zero_frame, v1_frame[:-1]]))
        elif kind == 9:  # several frames, one broken, in one datagram
            frame = frame + bytearray(rng.randbytes(rng.randint(1, 20))) + bytearray(rng.choice(templates))
        else:  # one random byte flipped anywhere
            frame[rng.randrange(len(frame))] ^= 1 + rng.randrange(255)
        out.append(bytes(frame))
    return out


def test_fuzzed_datagrams_leave_the_vehicle_answering_and_unchanged(sitl: Sitl) -> None:
    gcs = sitl.gcs
    datagrams = _fuzz_datagrams(gcs, random.Random(1), 300)
    assert len(datagrams) <= 300
    # in batches of 20, each followed by the PING sentinel: the vehicle's socket buffer (rmem_default,
    # ~200 kB of kernel accounting) would otherwise drop part of a 300-datagram burst, sentinel included.
    # A3: the valid PING right after the garbage is decoded and answered every time.
    for start in range(0, len(datagrams), 20):
        for data in datagrams[start : start + 20]:
            gcs.send_raw(data)
        gcs.exchange(timeout_s=3.0)
    reply = gcs.command(
        m2.MAV_CMD_REQUEST_MESSAGE, m2.MAVLINK_MSG_ID_AUTOPILOT_VERSION, NAN, NAN, NAN, NAN, gcs.nonce()
    )
    assert reply.result == ACCEPTED, reply.describe()
    sitl.assert_unchanged()
    assert download(gcs) == sitl.mission
    now = gcs.param("MIS_TAKEOFF_ALT")
    assert struct.pack("<f", now.param_value) == struct.pack("<f", sitl.takeoff_alt.param_value)
    gcs.first(lambda m: m.get_type() == "HEARTBEAT", 2.0, "HEARTBEAT after the fuzz")
    assert sitl.autopilot.running
    log = sitl.autopilot.text()
    assert "Traceback" not in log, log
    assert " failed on " not in log, log
