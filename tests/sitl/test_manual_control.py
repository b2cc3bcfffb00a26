"""Manual flight over MAVLink (issue 15): the real processes flown from sticks.

* MAVSDK's ManualControl plugin (``mavsdk.asyncio``) on both airframes: POSCTL at full stick with the
  nose north and east, centring and holding; ALTCTL's altitude hold and full-throttle climb; a
  STABILIZED roll step; the loss of the stick stream (``COM_RC_LOSS_T``, ``NAV_RCL_ACT``).
* QGroundControl's exact MANUAL_CONTROL stream (25 Hz, z 0…1000, x/y/r −1000…1000) from pymavlink on
  the ground-station link: the arming check, the climb, RC_CHANNELS and the SYS_STATUS RC bit, a
  refused out-of-range message.

The stick streams run in wall time (as a ground station's do) against a lockstep vehicle running as
fast as it goes, so every figure is read from the plant's ground truth on simulated time and every
stick change is followed by a wait for its effect, never by a sleep. Loss timing is on the ground
link's clock (wall time), where ``COM_RC_LOSS_T`` counts.
"""

from __future__ import annotations

import asyncio
import json
import math
import statistics
import threading
import time
from collections.abc import Callable
from typing import Any

import pytest
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.manual_control import ManualControlAsync
from mavsdk.asyncio.plugins.telemetry import FlightMode, TelemetryAsync

from autopilot.rotation import quat_to_euler, quat_yaw
from sitl.testing import SitlVehicle
from tests.sitl.procs import PAIR_CPU
from tests.sitl.test_mavsdk import first

pytestmark = pytest.mark.sitl

STICK_HZ = 20.0  # MAVSDK's docs ask for 10 Hz or more
V_MANUAL_M_S = 10.0  # MPC_VEL_MANUAL
CLIMB_M_S = 3.0  # MPC_Z_VEL_MAX_UP
TILT_DEG = 35.0  # MPC_MAN_TILT_MAX
# centring at 10 m/s: the braking ramp (MPC_ACC_HOR 3 m/s², MPC_JERK_AUTO 4 m/s³) takes 20 m, the vehicle
# trails it by 0.7 m, and a stick change takes up to 0.2 simulated s to arrive here (2 m); measured 22.6-24.5
STOP_WITHIN_M = 26.0


class Sticks:
    """The current stick values, sent by a task at :data:`STICK_HZ` until stopped."""

    def __init__(self, manual: ManualControlAsync) -> None:
        self.manual = manual
        self.x = self.y = self.r = 0.0
        self.z = 0.5
        self.sending = True
        self.last_sent = 0.0  # wall time of the last message [s, monotonic]

    def set(self, x: float = 0.0, y: float = 0.0, z: float = 0.5, r: float = 0.0) -> None:
        self.x, self.y, self.z, self.r = x, y, z, r

    async def run(self) -> None:
        while self.sending:
            await self.manual.set_manual_control_input(self.x, self.y, self.z, self.r)
            self.last_sent = time.monotonic()
            await asyncio.sleep(1.0 / STICK_HZ)  # the stream's own period (wall time), not a wait


def speed_ne(v: SitlVehicle) -> tuple[float, float]:
    """(north, east) velocity of the truth [m/s]."""
    t = v.truth
    assert t is not None
    return t.vel_enu_m_s[1], t.vel_enu_m_s[0]


def yaw_enu(v: SitlVehicle) -> float:
    t = v.truth
    assert t is not None
    return quat_yaw(t.q_enu_flu)


async def wait_sim(v: SitlVehicle, condition: Callable[[], bool], timeout_sim_s: float, what: str) -> float:
    """``SitlVehicle.wait_until`` off the event loop (the stick task keeps running meanwhile)."""
    return await asyncio.to_thread(v.wait_until, condition, timeout_sim_s, what=what)


async def hold_for(v: SitlVehicle, sim_s: float) -> list[Any]:
    """The truth samples of the next ``sim_s`` simulated seconds."""
    start = v.sim_time_s
    await wait_sim(v, lambda: v.sim_time_s >= start + sim_s, sim_s + 5.0, f"{sim_s} s to pass")
    return [t for t in v.truth_history if t.timestamp_us / 1e6 >= start]


async def face(action: ActionAsync, telemetry: TelemetryAsync, v: SitlVehicle, yaw_deg_ned: float) -> None:
    """DO_REPOSITION to where the vehicle is with a heading (AUTO.LOITER), and wait for it to settle."""
    pos = await first(telemetry.subscribe_position(), lambda p: True, 10.0)
    await action.goto_location(pos.latitude_deg, pos.longitude_deg, pos.absolute_altitude_m, yaw_deg_ned)
    want = math.radians(90.0 - yaw_deg_ned)

    def settled() -> bool:
        n, e = speed_ne(v)
        return abs(math.remainder(yaw_enu(v) - want, math.tau)) < 0.03 and math.hypot(n, e) < 0.2

    await wait_sim(v, settled, 40.0, f"heading {yaw_deg_ned} deg")


async def full_forward(sticks: Sticks, v: SitlVehicle, axis: int) -> float:
    """Full forward stick until the speed along ``axis`` (0 north, 1 east) settles; its mean [m/s]."""
    sticks.set(x=1.0)
    await wait_sim(v, lambda: speed_ne(v)[axis] > 0.95 * V_MANUAL_M_S, 30.0, "full-stick speed")
    await hold_for(v, 3.0)  # the last of the ramp and the drag offset
    samples = await hold_for(v, 2.0)
    along = [t.vel_enu_m_s[1 - axis] for t in samples]  # ENU: east is index 0, north 1
    across = [t.vel_enu_m_s[axis] for t in samples]
    assert max(abs(c) for c in across) < 0.5, across
    return statistics.fmean(along)


async def centre_and_stop(sticks: Sticks, v: SitlVehicle) -> tuple[float, float]:
    """Centre the sticks: (distance from the centring point to where it stopped, drift over 5 s) [m]."""
    t0 = v.truth
    assert t0 is not None
    sticks.set()
    await wait_sim(v, lambda: math.hypot(*speed_ne(v)) < 0.1, 40.0, "the stop")
    await hold_for(v, 3.0)  # the last creep onto the point where the braking ramp ended
    stop = v.truth
    assert stop is not None
    held = await hold_for(v, 10.0)
    drift = max(math.dist(t.pos_enu_m, stop.pos_enu_m) for t in held)
    return math.dist(stop.pos_enu_m[:2], t0.pos_enu_m[:2]), drift


@pytest.mark.parametrize("frame", ["x", "+"])
async def test_mavsdk_manual_control_positions_altitude_stabilized_and_loss(
    frame: str, sitl_vehicle: Callable[..., SitlVehicle]
) -> None:
    # paced to 4x real time: a stick change reaches the vehicle some 10-50 ms of wall time after it is
    # made, 0.04-0.2 simulated s here (as fast as lockstep goes, 20x, it would be up to 1 s: 10 m at
    # 10 m/s in the stopping distance)
    v = sitl_vehicle(frame=frame, seed=4, cpu=PAIR_CPU, speed_factor=4.0)
    config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(config) as mavsdk:
        await mavsdk.add_any_connection(v.mavsdk_url)
        system = await mavsdk.first_autopilot(timeout_s=20.0)
        assert system is not None
        telemetry, action, manual = TelemetryAsync(system), ActionAsync(system), ManualControlAsync(system)
        await first(telemetry.subscribe_health_all_ok(), bool, 60.0)
        conn = v.mavlink()  # a second ground station, opened before the stick stream (it blocks)
        texts: list[tuple[float, str]] = []

        async def collect() -> None:
            async for st in telemetry.subscribe_status_text():  # an endless stream: append as they come
                texts.append((time.monotonic(), st.text))  # noqa: PERF401

        collector = asyncio.create_task(collect())
        sticks = Sticks(manual)
        sender = asyncio.create_task(sticks.run())
        try:
            # inputs flow before start_position_control (MAVSDK's rule); the RC indicator turns on
            await first(telemetry.subscribe_rc_status(), lambda rc: rc.is_available, 10.0)
            await manual.start_position_control()
            await first(telemetry.subscribe_flight_mode(), lambda m: m == FlightMode.POSCTL, 10.0)
            await action.arm()
            sticks.set(z=1.0)  # full throttle: the manual takeoff, climbing at MPC_Z_VEL_MAX_UP
            await wait_sim(v, lambda: v.truth is not None and v.truth.pos_enu_m[2] > 12.0, 30.0, "12 m up")
            sticks.set()
            await wait_sim(v, lambda: abs(v.truth.vel_enu_m_s[2]) < 0.1, 20.0, "the climb to stop")  # type: ignore[union-attr]

            # POSCTL, nose north then nose east: full forward reaches MPC_VEL_MANUAL along the nose
            results = {}
            for name, yaw_ned, axis in (("north", 0.0, 0), ("east", 90.0, 1)):
                await face(action, telemetry, v, yaw_ned)
                await manual.start_position_control()
                results[name] = await full_forward(sticks, v, axis)
                results[name + "_stop"], results[name + "_drift"] = await centre_and_stop(sticks, v)
            print(f"{frame}: POSCTL {results}")
            for name in ("north", "east"):
                assert results[name] == pytest.approx(V_MANUAL_M_S, rel=0.05)
                assert results[name + "_stop"] < STOP_WITHIN_M
                assert results[name + "_drift"] < 0.3

            # ALTCTL: centred throttle holds the altitude for 30 s; full throttle climbs at 3 m/s
            await manual.start_altitude_control()
            await first(telemetry.subscribe_flight_mode(), lambda m: m == FlightMode.ALTCTL, 10.0)
            held = await hold_for(v, 30.0)
            z = [t.pos_enu_m[2] for t in held]
            assert max(z) - min(z) < 0.6 and max(abs(h - z[0]) for h in z) < 0.3, (min(z), max(z), z[0])
            sticks.set(z=1.0)
            start_z = v.truth.pos_enu_m[2]  # type: ignore[union-attr]
            await wait_sim(v, lambda: v.truth.pos_enu_m[2] > start_z + 4.0, 20.0, "the climb")  # type: ignore[union-attr]
            climb = statistics.fmean(t.vel_enu_m_s[2] for t in await hold_for(v, 2.0))
            sticks.set()
            print(
                f"{frame}: ALTCTL hold {max(z) - min(z):.3f} m peak-to-peak over 30 s, climb {climb:.3f} m/s"
            )
            assert climb == pytest.approx(CLIMB_M_S, rel=0.10)
            await wait_sim(v, lambda: abs(v.truth.vel_enu_m_s[2]) < 0.1, 20.0, "the climb to stop")  # type: ignore[union-attr]

            # STABILIZED (MAVSDK has no call for it: DO_SET_MODE 7 from a second ground station)
            conn.mav.command_long_send(1, 1, 176, 0, 81, 7, 0, 0, 0, 0, 0)
            await first(telemetry.subscribe_flight_mode(), lambda m: m == FlightMode.STABILIZED, 10.0)
            await hold_for(v, 2.0)
            sticks.set(y=0.5)
            want = 0.5 * TILT_DEG
            await wait_sim(
                v, lambda: math.degrees(quat_to_euler(v.truth.q_enu_flu)[0]) > 0.9 * want, 5.0, "roll"
            )  # type: ignore[union-attr]
            rolls = [math.degrees(quat_to_euler(t.q_enu_flu)[0]) for t in await hold_for(v, 1.0)]
            sticks.set()
            print(f"{frame}: STABILIZED roll step {want} deg: peak {max(rolls):.2f}, end {rolls[-1]:.2f}")
            assert max(rolls) <= 1.10 * want
            assert rolls[-1] == pytest.approx(want, abs=1.0)
            await manual.start_position_control()
            await first(telemetry.subscribe_flight_mode(), lambda m: m == FlightMode.POSCTL, 10.0)

            # loss: the stream stops; after COM_RC_LOSS_T (wall clock, the link's) Hold, then Return
            sticks.sending = False
            await sender
            stopped = sticks.last_sent
            await first(telemetry.subscribe_flight_mode(), lambda m: m == FlightMode.HOLD, 10.0)
            await first(telemetry.subscribe_flight_mode(), lambda m: m == FlightMode.RETURN_TO_LAUNCH, 30.0)
            said = [(t - stopped, s) for t, s in texts if s.startswith("Failsafe: manual control lost")]
            assert said, texts
            print(f"{frame}: loss reported {said[0][0]:.3f} s after the last input (COM_RC_LOSS_T 0.5 s)")
            assert 0.5 <= said[0][0] <= 1.0
        finally:
            sticks.sending = False
            if not sender.done():
                await sender
            collector.cancel()


def test_qgc_manual_control_stream_arming_climb_rc_channels_and_refusals(
    sitl_vehicle: Callable[..., SitlVehicle],
) -> None:
    """QGroundControl's virtual joystick: MANUAL_CONTROL at 25 Hz, z 0…1000, over the GCS link."""
    from pymavlink.dialects.v20 import common as m2  # noqa: PLC0415

    v = sitl_vehicle(frame="+", seed=5, cpu=PAIR_CPU)
    conn = v.mavlink()
    v.wait_armable()
    stick = {"x": 0, "y": 0, "z": 500, "r": 0}
    stop = threading.Event()
    sent = [0]

    def stream() -> None:
        while not stop.wait(0.04):  # QGC's 40 ms joystick period (wall time)
            conn.mav.manual_control_send(1, stick["x"], stick["y"], stick["z"], stick["r"], 0)
            sent[0] += 1

    sender = threading.Thread(target=stream, daemon=True)
    try:

        def ack(command: int) -> Any:
            m = conn.recv_match(
                type="COMMAND_ACK", condition=f"COMMAND_ACK.command=={command}", blocking=True, timeout=10
            )
            assert m is not None, f"no COMMAND_ACK for {command}"
            return m

        def text(prefix: str) -> str:
            deadline = time.monotonic() + 10.0
            while time.monotonic() < deadline:
                m = conn.recv_match(type="STATUSTEXT", blocking=True, timeout=1.0)
                if m is not None and m.text.startswith(prefix):
                    return str(m.text)
            raise AssertionError(f"no STATUSTEXT {prefix!r}")

        # no sticks yet: ALTCTL is refused
        conn.mav.command_long_send(1, 1, m2.MAV_CMD_DO_SET_MODE, 0, 81, 2, 0, 0, 0, 0, 0)
        assert ack(m2.MAV_CMD_DO_SET_MODE).result == m2.MAV_RESULT_TEMPORARILY_REJECTED
        assert text("ALTCTL denied: no manual control input")
        sender.start()
        # RC_CHANNELS mirrors the stream (throttle z 500 → channel 3 at 1500 us) and SYS_STATUS says RC
        m = conn.recv_match(type="RC_CHANNELS", blocking=True, timeout=10)
        conn.mav.command_long_send(1, 1, m2.MAV_CMD_DO_SET_MODE, 0, 81, 2, 0, 0, 0, 0, 0)  # ALTCTL
        assert ack(m2.MAV_CMD_DO_SET_MODE).result == m2.MAV_RESULT_ACCEPTED
        assert (
            m is not None
            and m.chancount == 8
            and (m.chan1_raw, m.chan2_raw, m.chan3_raw, m.chan4_raw) == (1500,) * 4
        )
        m = conn.recv_match(type="SYS_STATUS", blocking=True, timeout=10)
        assert m is not None and m.onboard_control_sensors_health & m2.MAV_SYS_STATUS_SENSOR_RC_RECEIVER
        # throttle above centre: arming refused with PX4's words
        stick["z"] = 900
        m = conn.recv_match(
            type="RC_CHANNELS", condition="RC_CHANNELS.chan3_raw==1900", blocking=True, timeout=10
        )
        assert m is not None  # the vehicle has the new throttle
        conn.mav.command_long_send(1, 1, m2.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
        got = ack(m2.MAV_CMD_COMPONENT_ARM_DISARM)
        assert got.result == m2.MAV_RESULT_TEMPORARILY_REJECTED
        assert text("Arming denied: throttle above center")
        # throttle centred: arms; then 800 climbs, 500 holds
        stick["z"] = 500
        m = conn.recv_match(
            type="RC_CHANNELS", condition="RC_CHANNELS.chan3_raw==1500", blocking=True, timeout=10
        )
        conn.mav.command_long_send(1, 1, m2.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
        assert ack(m2.MAV_CMD_COMPONENT_ARM_DISARM).result == m2.MAV_RESULT_ACCEPTED
        stick["z"] = 800
        v.wait_until(lambda: v.truth is not None and v.truth.pos_enu_m[2] > 5.0, 30.0, what="5 m up")
        m = conn.recv_match(
            type="RC_CHANNELS", condition="RC_CHANNELS.chan3_raw==1800", blocking=True, timeout=10
        )
        assert m is not None
        stick["z"] = 500
        v.wait_until(lambda: abs(v.truth.vel_enu_m_s[2]) < 0.1, 20.0, what="the hold")  # type: ignore[union-attr]
        # out of range: refused, said, counted; the vehicle keeps flying on the good stream
        conn.mav.manual_control_send(1, 0, 0, 1500, 0, 0)
        assert "out of range" in text("Manual control refused")
        hb = conn.recv_match(type="HEARTBEAT", condition="HEARTBEAT.type==2", blocking=True, timeout=10)
        assert hb is not None and hb.custom_mode == 2 << 16 and hb.base_mode & m2.MAV_MODE_FLAG_SAFETY_ARMED
    finally:
        stop.set()
        if sender.is_alive():
            sender.join()
    v.stop()  # summary.json is written at exit: the refused message was counted, the stream taken
    counts = json.loads((v.log_dir / "summary.json").read_text(encoding="utf-8"))["manual_control"]
    # loopback loses nothing; the last datagram may still be on its way at the SIGTERM
    assert counts["rejected"] == 1 and sent[0] - 1 <= counts["accepted"] <= sent[0], (counts, sent)
