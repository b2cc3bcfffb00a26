"""Failsafes end to end: the real plant and autopilot in lockstep, a raw-MAVLink ground station.

Each test flies a fresh vehicle (``safety-and-security.md`` §6 D and E): the ground station arms and
takes off with COMMAND_LONGs, then breaks something (stops its HEARTBEATs, drains the battery, leaves
the fence, kills the plant) and watches what the vehicle says and does: STATUSTEXT, HEARTBEAT mode and
system status, SYS_STATUS bits, and the plant's truth log for where it went. Simulated durations are
read from ``time_boot_ms`` of the vehicle's own messages (streams raised to the vehicle's tick), wall
durations from the test's monotonic clock. While a test waits, the ground station sends its 1 Hz
HEARTBEAT as a real one does, unless the test is the link-loss one.
"""

from __future__ import annotations

import itertools
import math
import re
import signal
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as m2

from autopilot.mavlink.codec import MAVLinkMessage
from sitl.supervisor import Child
from sitl.testing import LOCKSTEP_CLIENT_PARAMS, SitlVehicle
from tests.sitl.gcs import ACCEPTED, NAN, TEMPORARILY_REJECTED, Gcs, Reply, armable
from tests.sitl.procs import PAIR_CPU, read_csv, stop_pair

pytestmark = pytest.mark.sitl

LOITER, RTL, LAND = (4 << 16) | (3 << 24), (4 << 16) | (5 << 24), (4 << 16) | (6 << 24)
_MODE_NAMES = {LOITER: "AUTO.LOITER", RTL: "AUTO.RTL", LAND: "AUTO.LAND"}


@dataclass
class Vehicle:
    plant: Child
    autopilot: Child
    gcs: Gcs
    out_dir: Path
    texts: list[tuple[float, int, str]]  # (wall s, time_boot_ms of the latest message, text)
    boot_ms: int = 0  # time_boot_ms of the latest message seen
    heartbeats: bool = True  # the GCS sends its 1 Hz HEARTBEAT while waiting
    _last_hb_s: float = 0.0

    def hello(self) -> None:
        self.gcs.send(self.gcs.mav.heartbeat_encode(m2.MAV_TYPE_GCS, m2.MAV_AUTOPILOT_INVALID, 0, 0, 0))
        self._last_hb_s = time.monotonic()

    def watch(self, done: Callable[[MAVLinkMessage], bool], timeout_s: float, what: str) -> MAVLinkMessage:
        """Read the vehicle's messages until ``done`` holds for one (wall ``timeout_s``), keeping the
        STATUSTEXTs and the simulated clock, and sending HEARTBEATs when :attr:`heartbeats`."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if self.heartbeats and time.monotonic() - self._last_hb_s >= 1.0:
                self.hello()
            for msg in self.gcs.messages(min(0.2, max(0.0, deadline - time.monotonic()))):
                boot = getattr(msg, "time_boot_ms", None)
                if isinstance(boot, int):
                    self.boot_ms = max(self.boot_ms, boot)
                if msg.get_type() == "STATUSTEXT":
                    self.texts.append((time.monotonic(), self.boot_ms, msg.text))
                if done(msg):
                    return msg
                if self.heartbeats and time.monotonic() - self._last_hb_s >= 1.0:
                    break
        raise AssertionError(f"no {what} within {timeout_s} s; STATUSTEXTs: {[t for _, _, t in self.texts]}")

    def text(self, prefix: str, timeout_s: float = 30.0) -> tuple[float, int, str]:
        """The first STATUSTEXT starting with ``prefix`` (seen already, or within ``timeout_s``)."""
        for seen in self.texts:
            if seen[2].startswith(prefix):
                return seen
        self.watch(lambda m: m.get_type() == "STATUSTEXT" and m.text.startswith(prefix), timeout_s, prefix)
        return self.texts[-1]

    def mode(self, custom_mode: int, timeout_s: float = 30.0) -> MAVLinkMessage:
        return self.watch(
            lambda m: (
                m.get_type() == "HEARTBEAT" and m.get_srcComponent() == 1 and m.custom_mode == custom_mode
            ),
            timeout_s,
            f"HEARTBEAT in {_MODE_NAMES.get(custom_mode, custom_mode)}",
        )

    def disarmed(self, timeout_s: float = 60.0) -> MAVLinkMessage:
        return self.watch(
            lambda m: m.get_type() == "HEARTBEAT" and not m.base_mode & m2.MAV_MODE_FLAG_SAFETY_ARMED,
            timeout_s,
            "disarmed HEARTBEAT",
        )

    def command(self, command: int, *params: float) -> Reply:
        return self.gcs.command(command, *params)

    def take_off(self, alt_m: float = 10.0) -> None:
        """Arm and take off to MIS_TAKEOFF_ALT (``alt_m``, as the vehicle was started with)."""
        arm = self.command(m2.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        assert arm.result == ACCEPTED, arm.describe()
        takeoff = self.command(m2.MAV_CMD_NAV_TAKEOFF, NAN, NAN, NAN, NAN, NAN, NAN, NAN)
        assert takeoff.result in (ACCEPTED, m2.MAV_RESULT_IN_PROGRESS), takeoff.describe()
        self.watch(
            lambda m: m.get_type() == "GLOBAL_POSITION_INT" and m.relative_alt > (alt_m - 0.3) * 1000,
            30.0,
            f"{alt_m} m up",
        )
        self.mode(LOITER)

    def go(self, east_m: float, north_m: float, up_m: float) -> None:
        """DO_REPOSITION to a point of the local frame (from the vehicle's home at the plant origin)."""
        home = self.watch(lambda m: m.get_type() == "HOME_POSITION", 10.0, "HOME_POSITION")
        lat0, lon0 = home.latitude / 1e7, home.longitude / 1e7
        lat = lat0 + math.degrees(north_m / 6378137.0)
        lon = lon0 + math.degrees(east_m / (6378137.0 * math.cos(math.radians(lat0))))
        reply = self.gcs.command_int(
            m2.MAV_CMD_DO_REPOSITION, -1.0, 1.0, 0.0, NAN, round(lat * 1e7), round(lon * 1e7), up_m,
            frame=m2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
        )  # fmt: skip
        assert reply.result == ACCEPTED, reply.describe()

    def truth(self) -> dict[str, list[float]]:
        """The plant's truth log (written when it exits)."""
        return read_csv(self.out_dir / "truth.csv")


def _request_fast_streams(gcs: Gcs) -> None:
    """GLOBAL_POSITION_INT at 50 Hz of wall time: its time_boot_ms is the test's simulated clock."""
    reply = gcs.command(m2.MAV_CMD_SET_MESSAGE_INTERVAL, m2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 20_000)
    assert reply.result == ACCEPTED, reply.describe()


@pytest.fixture
def start(sitl_vehicle: Callable[..., SitlVehicle]) -> Iterator[Callable[..., Vehicle]]:
    """A factory: a started vehicle (the plugin's) with extra parameters; the plugin stops them all."""
    started: list[Vehicle] = []

    def make(speed_factor: float = 0.0, **params: float) -> Vehicle:
        """``speed_factor`` 0: lockstep as fast as it goes; 1: paced to real time (a wall-clock test)."""
        # a wall-clock client's parameters at any speed; take_off() climbs to MIS_TAKEOFF_ALT
        params = {**LOCKSTEP_CLIENT_PARAMS, "MIS_TAKEOFF_ALT": 10.0, **params}
        vehicle = sitl_vehicle(seed=3, speed_factor=speed_factor, params=params, cpu=PAIR_CPU)
        v = Vehicle(vehicle.plant, vehicle.autopilot, Gcs(vehicle.gcs_port), vehicle.log_dir, [])
        started.append(v)
        v.hello()
        v.watch(armable, 60.0, "SYS_STATUS with the pre-arm check passed")
        _request_fast_streams(v.gcs)
        return v

    try:
        yield make
    finally:
        for v in started:
            v.gcs.close()


def sim_time_of(v: Vehicle, event: str) -> float:
    """Simulated time [s] at which the autopilot logged ``event`` (its log lines end in ``[t=… s]``)."""
    _, match, _ = v.autopilot.wait_match(re.escape(event) + r".*\[t=([0-9.]+) s\]", 5.0)
    return float(match.group(1))


def _landing_distance_m(v: Vehicle) -> float:
    stop_pair(v.autopilot, v.plant)
    truth = v.truth()
    return math.hypot(truth["x_enu_m"][-1] - truth["x_enu_m"][0], truth["y_enu_m"][-1] - truth["y_enu_m"][0])


def test_link_loss_holds_returns_and_lands_at_home(start: Callable[..., Vehicle]) -> None:
    """D1: HEARTBEATs stop → failsafe at COM_DL_LOSS_T (wall), Hold for COM_FAIL_ACT_T, Return, land
    within 2 m of home, disarm."""
    v = start()
    v.take_off()
    v.go(30.0, 20.0, 10.0)
    v.watch(lambda m: m.get_type() == "GLOBAL_POSITION_INT" and abs(m.vx) + abs(m.vy) < 10, 30.0, "arrival")
    v.hello()
    last_hb = time.monotonic()
    v.heartbeats = False
    wall_s, _, text = v.text("Failsafe: data link lost", 15.0)
    lost_after_s = wall_s - last_hb
    assert 10.0 <= lost_after_s <= 10.3, lost_after_s
    assert text == "Failsafe: data link lost: hold, return in 5 s"
    v.mode(RTL, 10.0)
    hold_s = sim_time_of(v, "Returning to launch") - sim_time_of(v, "Failsafe: data link lost")
    assert 5.0 <= hold_s <= 5.0 + 0.04, hold_s  # COM_FAIL_ACT_T, to two position periods
    v.disarmed(90.0)
    distance = _landing_distance_m(v)
    assert distance < 2.0, distance
    print(
        f"link loss after {lost_after_s:.3f} s wall, hold {hold_s:.2f} s sim, "
        f"landed {distance:.2f} m from home"
    )


def test_link_back_during_the_hold_delay_cancels_the_failsafe(start: Callable[..., Vehicle]) -> None:
    v = start()
    v.take_off()
    v.heartbeats = False
    v.text("Failsafe: data link lost", 15.0)
    v.heartbeats = True
    v.hello()
    v.text("Failsafe cleared: data link lost", 5.0)
    state = v.gcs.state()
    assert (state.armed, state.custom_mode) == (True, LOITER)


def test_battery_drain_warns_returns_lands_and_refuses_to_arm(start: Callable[..., Vehicle]) -> None:
    """D5 with COM_LOW_BAT_ACT = 3: warning at 15 %, Return at 7 %, Land at 5 %; arming refused below
    BAT_LOW_THR afterwards."""
    v = start(SIM_BAT_MIN_PCT=0.0, SIM_BAT_DRAIN=400.0)  # 7 % to 5 %: 8 s, more than the hold delay
    v.take_off()
    v.go(40.0, 0.0, 10.0)
    v.text("Failsafe: battery emergency: land", 240.0)
    low, crit = sim_time_of(v, "Warning: battery low"), sim_time_of(v, "Failsafe: battery critical")
    back, emergency = sim_time_of(v, "Returning to launch"), sim_time_of(v, "Failsafe: battery emergency")
    landing = sim_time_of(v, "Landing")
    # the pack drains 0.25 %/s of armed time: low (15 %) to critical (7 %) 32 s, to emergency (5 %) 8 s more
    assert crit - low == pytest.approx(32.0, abs=0.05)
    assert emergency - crit == pytest.approx(8.0, abs=0.05)
    assert back - crit == pytest.approx(5.0, abs=0.05)  # COM_FAIL_ACT_T before the Return
    assert landing == emergency  # the emergency lands at once
    battery = v.watch(lambda m: m.get_type() == "BATTERY_STATUS", 5.0, "BATTERY_STATUS")
    assert 0 <= battery.battery_remaining <= 5
    v.disarmed(60.0)
    refused = v.command(m2.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert refused.result == TEMPORARILY_REJECTED
    assert any(t.startswith("Arming denied: battery low") for t in refused.texts), refused.texts
    status = v.watch(lambda m: m.get_type() == "SYS_STATUS", 5.0, "SYS_STATUS")
    assert not status.onboard_control_sensors_health & m2.MAV_SYS_STATUS_PREARM_CHECK


def test_geofence_distance_breach_holds_at_once(start: Callable[..., Vehicle]) -> None:
    """D6: GF_MAX_HOR_DIST = 50 m, a reposition to 80 m: Hold, not deferred, when braking would stop
    outside (GF_PREDICT, PX4's default): the vehicle stays inside, the overshoot within v²/2a + 1 m
    either way; SYS_STATUS reports the fence enabled. (Detection within a tick of the crossing, GF_PREDICT 0:
    the navigator's unit test.)"""
    v = start(GF_MAX_HOR_DIST=50.0)
    fence = v.watch(lambda m: m.get_type() == "SYS_STATUS", 5.0, "SYS_STATUS")
    assert fence.onboard_control_sensors_enabled & m2.MAV_SYS_STATUS_GEOFENCE
    assert fence.onboard_control_sensors_health & m2.MAV_SYS_STATUS_GEOFENCE
    v.take_off()
    v.go(80.0, 0.0, 10.0)
    v.text("Failsafe: geofence breached: hold", 60.0)
    # stopped: the vehicle brakes and holds (10 s of simulated time)
    start_ms = v.boot_ms
    v.watch(lambda m: v.boot_ms - start_ms > 10_000, 30.0, "10 s of holding")
    state = v.gcs.state()
    assert state.custom_mode == LOITER
    stop_pair(v.autopilot, v.plant)
    truth = v.truth()
    dist = [math.hypot(x, y) for x, y in zip(truth["x_enu_m"], truth["y_enu_m"], strict=True)]
    cruise, acc = 5.0, 3.0  # MPC_XY_CRUISE and MPC_ACC_HOR defaults (the reposition's speed and braking)
    overshoot = max(dist) - 50.0
    assert overshoot <= cruise**2 / (2 * acc) + 1.0, overshoot
    print(f"geofence overshoot {overshoot:.2f} m (bound {cruise**2 / (2 * acc) + 1.0:.2f} m)")


def test_arming_outside_a_fence_polygon_is_refused(start: Callable[..., Vehicle]) -> None:
    """B2/D6: an inclusion polygon uploaded with the mission protocol that home is not in: arming is
    refused, naming the fence; SYS_STATUS shows the fence enabled and breached."""
    v = start()
    home = v.watch(lambda m: m.get_type() == "GLOBAL_POSITION_INT", 10.0, "GLOBAL_POSITION_INT")
    lat0, lon0 = home.lat / 1e7, home.lon / 1e7

    def at(east_m: float, north_m: float) -> tuple[int, int]:
        lat = lat0 + math.degrees(north_m / 6378137.0)
        lon = lon0 + math.degrees(east_m / (6378137.0 * math.cos(math.radians(lat0))))
        return round(lat * 1e7), round(lon * 1e7)

    corners = [at(e, n) for e, n in ((100, -20), (140, -20), (140, 20), (100, 20))]
    fence = m2.MAV_MISSION_TYPE_FENCE
    gcs = v.gcs
    reply = gcs.exchange(gcs.mav.mission_count_encode(1, 1, len(corners), fence))
    for seq, (lat, lon) in enumerate(corners):
        assert any(m.get_type() == "MISSION_REQUEST_INT" and m.seq == seq for m in reply), reply
        item = gcs.mav.mission_item_int_encode(
            1, 1, seq, m2.MAV_FRAME_GLOBAL, m2.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, 0, 1,
            float(len(corners)), 0.0, 0.0, 0.0, lat, lon, 0.0, fence,
        )  # fmt: skip
        reply = gcs.exchange(item)
    acks = [m for m in reply if m.get_type() == "MISSION_ACK"]
    assert acks and acks[0].type == m2.MAV_MISSION_ACCEPTED, reply
    refused = v.command(m2.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert refused.result == TEMPORARILY_REJECTED, refused.describe() + "\n" + v.autopilot.tail()
    assert any(t.startswith("Arming denied: vehicle outside the geofence") for t in refused.texts), (
        refused.texts
    )
    status = v.watch(lambda m: m.get_type() == "SYS_STATUS", 5.0, "SYS_STATUS")
    assert status.onboard_control_sensors_enabled & m2.MAV_SYS_STATUS_GEOFENCE
    assert not status.onboard_control_sensors_health & m2.MAV_SYS_STATUS_GEOFENCE
    assert not status.onboard_control_sensors_health & m2.MAV_SYS_STATUS_PREARM_CHECK


def test_plant_killed_in_flight_is_seen_within_0_2_s_of_wall_time(start: Callable[..., Vehicle]) -> None:
    """E1: SIGKILL of the plant while hovering: 'Simulator lost' within 0.2 s of wall time; sensors
    unhealthy in SYS_STATUS, HEARTBEAT CRITICAL and still at 1 Hz."""
    v = start(MIS_TAKEOFF_ALT=5.0)
    v.take_off(5.0)
    v.plant.signal(signal.SIGKILL)
    killed = time.monotonic()
    wall_s, _, _ = v.text("Simulator lost", 5.0)
    assert wall_s - killed <= 0.2 + 0.05, wall_s - killed  # watchdog 0.15 s, checked every 10 ms
    hb = v.watch(
        lambda m: (
            m.get_type() == "HEARTBEAT"
            and m.get_srcComponent() == 1
            and m.system_status == m2.MAV_STATE_CRITICAL
        ),
        3.0,
        "CRITICAL HEARTBEAT",
    )
    assert hb.base_mode & m2.MAV_MODE_FLAG_SAFETY_ARMED
    status = v.watch(lambda m: m.get_type() == "SYS_STATUS", 3.0, "SYS_STATUS")
    assert not status.onboard_control_sensors_health & m2.MAV_SYS_STATUS_SENSOR_3D_GYRO
    first = time.monotonic()
    v.watch(lambda m: m.get_type() == "HEARTBEAT" and time.monotonic() - first > 2.5, 5.0, "heartbeats go on")
    print(f"simulator loss reported {1000 * (wall_s - killed):.0f} ms after the kill")


# --- offboard loss (D3) ----------------------------------------------------------------------------------

_OFFBOARD = 6 << 16
_POSITION_ONLY = (0b111 << 3) | (0b111 << 6) | (1 << 10) | (1 << 11)  # type_mask: position setpoint


def _stream_setpoints(v: Vehicle, north_east_down_m: tuple[float, float, float], seconds: float) -> int:
    """Position setpoints at 20 Hz of the vehicle's clock for ``seconds`` of it, as an offboard script
    streams them; returns the vehicle time [ms] at which the last one arrived.

    Each setpoint shares its datagram with a REQUEST_MESSAGE for ALTITUDE (a stream the test turned
    off), so the ALTITUDE that answers carries the vehicle's clock of the pass that took the setpoint:
    the arrival itself, not a later or earlier telemetry stamp (at 5x speed a few ms of host delay
    are tens of ms of vehicle time)."""
    mav, gcs = v.gcs.mav, v.gcs
    end_ms = v.boot_ms + round(seconds * 1000)
    request = gcs.command_long(m2.MAV_CMD_REQUEST_MESSAGE, m2.MAVLINK_MSG_ID_ALTITUDE)
    while True:
        setpoint = mav.set_position_target_local_ned_encode(
            0, 1, 1, m2.MAV_FRAME_LOCAL_NED, _POSITION_ONLY, *north_east_down_m, *(0.0,) * 8
        )
        arrived_ms = None
        for msg in gcs.exchange(setpoint, request, one_datagram=True):
            boot = getattr(msg, "time_boot_ms", None)
            if isinstance(boot, int):
                v.boot_ms = max(v.boot_ms, boot)
            if msg.get_type() == "ALTITUDE":
                arrived_ms = msg.time_usec // 1000
        assert arrived_ms is not None, "REQUEST_MESSAGE(ALTITUDE) sent with the setpoint was not answered"
        v.boot_ms = max(v.boot_ms, arrived_ms)
        if arrived_ms >= end_ms:
            return arrived_ms
        due = arrived_ms + 50
        v.watch(lambda m, due=due: getattr(m, "time_boot_ms", 0) >= due, 5.0, "the next 50 ms")  # type: ignore[misc]


@pytest.mark.parametrize(("speed_factor", "loss_s"), [(1.0, 1.0), (5.0, 0.5)])
def test_offboard_loss_holds_without_deferral(
    start: Callable[..., Vehicle], speed_factor: float, loss_s: float
) -> None:
    """D3: the setpoint stream stops → COM_OBL_RC_ACT (Hold) within COM_OF_LOSS_T + 2 ticks, not
    deferred by COM_FAIL_ACT_T; then the vehicle holds still (≤ 1 m horizontal drift over 10 s)."""
    v = start(speed_factor, MIS_TAKEOFF_ALT=5.0, COM_OF_LOSS_T=loss_s)
    gcs = v.gcs
    reply = gcs.command(m2.MAV_CMD_SET_MESSAGE_INTERVAL, m2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 4_000)
    assert reply.result == ACCEPTED, reply.describe()  # the vehicle's clock to one 250 Hz tick
    quiet = gcs.command(m2.MAV_CMD_SET_MESSAGE_INTERVAL, m2.MAVLINK_MSG_ID_ALTITUDE, -1)
    assert quiet.result == ACCEPTED, quiet.describe()  # ALTITUDE only as the answer of a request
    v.take_off(5.0)
    here = v.watch(lambda m: m.get_type() == "LOCAL_POSITION_NED", 5.0, "LOCAL_POSITION_NED")
    hover = (float(here.x), float(here.y), -5.0)
    _stream_setpoints(v, hover, 0.5)
    offboard = gcs.set_mode(6)
    assert offboard.result == ACCEPTED, offboard.describe()
    last_ms = _stream_setpoints(v, hover, 2.0)
    _, _, text = v.text("Failsafe: offboard lost", 10.0)
    # when it acted, on its own clock: its log line's stamp (telemetry polls on wall time, so at 5x the
    # newest time_boot_ms beside the STATUSTEXT can be 20 ms of vehicle time old)
    reaction_s = sim_time_of(v, "Failsafe: offboard lost") - last_ms / 1000
    # both ends to 1 ms and one 250 Hz tick (sample time vs clock); the position loop runs at 50 Hz
    assert loss_s - 0.004 <= reaction_s <= loss_s + 2 * 0.020 + 0.004, (reaction_s, text)
    assert "return" not in text and "land" not in text, text  # COM_OBL_RC_ACT default: Hold
    v.mode(LOITER, 5.0)
    start_pos = v.watch(lambda m: m.get_type() == "LOCAL_POSITION_NED", 5.0, "LOCAL_POSITION_NED")
    t0_ms, drift_m = v.boot_ms, 0.0
    while v.boot_ms < t0_ms + 10_000:
        pos = v.watch(lambda m: m.get_type() == "LOCAL_POSITION_NED", 5.0, "LOCAL_POSITION_NED")
        drift_m = max(drift_m, math.hypot(pos.x - start_pos.x, pos.y - start_pos.y))
    assert drift_m <= 1.0, drift_m
    state = gcs.state()
    assert (state.armed, state.custom_mode) == (True, LOITER)
    print(f"speed {speed_factor:g}x: offboard loss after {reaction_s:.3f} s (COM_OF_LOSS_T {loss_s} s), "
          f"drift {drift_m:.2f} m over 10 s")  # fmt: skip


# --- long commands (B6) ----------------------------------------------------------------------------------


def test_takeoff_reports_progress_at_least_every_second_then_one_result(
    start: Callable[..., Vehicle],
) -> None:
    """B6 at real-time speed (in lockstep the climb is over in a fraction of a wall second): NAV_TAKEOFF
    answers IN_PROGRESS with a progress in 0–100 at least once a second of wall time while it climbs,
    then exactly one final ACCEPTED (100)."""
    v = start(1.0)
    arm = v.command(m2.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    assert arm.result == ACCEPTED, arm.describe()
    sent_s = time.monotonic()
    first = v.command(m2.MAV_CMD_NAV_TAKEOFF, NAN, NAN, NAN, NAN, NAN, NAN, NAN)
    acks: list[tuple[float, int, int]] = [(time.monotonic(), a.result, a.progress) for a in first.acks]

    def takeoff_ack(m: MAVLinkMessage) -> bool:
        if m.get_type() == "COMMAND_ACK" and m.command == m2.MAV_CMD_NAV_TAKEOFF:
            acks.append((time.monotonic(), m.result, m.progress))
            return m.result != m2.MAV_RESULT_IN_PROGRESS
        return False

    v.watch(takeoff_ack, 60.0, "the final NAV_TAKEOFF result")
    later: list[MAVLinkMessage] = []

    def any_later(m: MAVLinkMessage) -> bool:
        if m.get_type() == "COMMAND_ACK" and m.command == m2.MAV_CMD_NAV_TAKEOFF:
            later.append(m)
        return False

    # a single final result: nothing more about the takeoff in the next 1.5 s (three progress periods)
    with pytest.raises(AssertionError, match="no more NAV_TAKEOFF answers"):
        v.watch(any_later, 1.5, "no more NAV_TAKEOFF answers")
    assert later == [], later
    times = [sent_s] + [t for t, _, _ in acks]
    gaps = [b - a for a, b in itertools.pairwise(times)]
    results = [r for _, r, _ in acks]
    progress = [p for _, r, p in acks if r == m2.MAV_RESULT_IN_PROGRESS]
    assert results[-1] == ACCEPTED and acks[-1][2] == 100, acks
    assert all(r == m2.MAV_RESULT_IN_PROGRESS for r in results[:-1]), acks
    assert len(progress) >= 5, acks  # a 10 m climb takes several seconds at real time
    assert all(0 <= p <= 100 for p in progress) and progress == sorted(progress), progress
    assert max(gaps) <= 1.0, gaps
    print(f"takeoff: {len(progress)} IN_PROGRESS, largest gap {max(gaps):.2f} s, then ACCEPTED")
