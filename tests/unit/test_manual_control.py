"""Stick input and the manual modes, pure: shaping, the wire decoders, the pilot's checks, the modes on
the ideal vehicle of :mod:`tests.unit.nav_bench` and the loss failsafe on its injected clock."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import common as m2

from autopilot.control.gains import PositionGains
from autopilot.control.position import PositionPid
from autopilot.mavlink.codec import MavlinkCodec
from autopilot.mavlink.encoders import heartbeat
from autopilot.mavlink.manual import OverrideChannels, Refused, from_manual_control
from autopilot.mavlink.px4_modes import custom_mode, mode_from_px4
from autopilot.messages import TrajectorySetpoint
from autopilot.nav.manual_input import ManualInput, deadzone, expo, expo_deadzone
from autopilot.nav.modes.manual import _yaw_then_tilt
from autopilot.nav.types import FlightMode, LandedState, Result
from autopilot.params import ParamStore
from autopilot.rotation import quat_to_euler
from tests.unit.nav_bench import TICK_US, Flight, state_at

CODEC = MavlinkCodec(255, 190)


def decode(msg: object) -> object:
    (out,) = CODEC.decode_datagram(CODEC.encode(msg))  # type: ignore[arg-type]
    return out


# --- shaping ------------------------------------------------------------------------------------


def test_expo_and_dead_zone_are_px4s() -> None:
    assert expo(1.0, 0.6) == 1.0 and expo(-1.0, 0.6) == -1.0 and expo(2.0, 0.6) == 1.0
    assert expo(0.5, 0.6) == pytest.approx(0.4 * 0.5 + 0.6 * 0.125)
    assert deadzone(0.1, 0.1) == 0.0 and deadzone(-0.05, 0.1) == 0.0
    assert deadzone(0.55, 0.1) == pytest.approx(0.5) and deadzone(-1.0, 0.1) == -1.0
    assert expo_deadzone(0.55, 0.6, 0.1) == pytest.approx(expo(0.5, 0.6))


# --- the wire -----------------------------------------------------------------------------------


def test_manual_control_values_invalid_axes_targets_and_range() -> None:
    p = ParamStore({})
    r = from_manual_control(decode(CODEC.mav.manual_control_encode(1, 500, -250, 800, 1000, 0)), 1, p, 7)
    assert isinstance(r, ManualInput)
    assert (r.pitch, r.roll, r.throttle, r.yaw, r.timestamp_us) == (0.5, -0.25, 0.8, 1.0, 7)
    # channels: PX4's map (1 roll, 2 pitch, 3 throttle, 4 yaw) and calibration 1000/1500/2000
    assert r.channels_us[:4] == (1375, 1750, 1800, 2000)
    r = from_manual_control(
        decode(CODEC.mav.manual_control_encode(0, 0x7FFF, 0x7FFF, 500, 0x7FFF, 0)), 1, p, 0
    )
    assert isinstance(r, ManualInput) and (r.pitch, r.roll, r.yaw) == (0.0, 0.0, 0.0)
    assert from_manual_control(decode(CODEC.mav.manual_control_encode(2, 0, 0, 500, 0, 0)), 1, p, 0) is None
    for x, z in ((1001, 500), (0, -1), (0, 1001), (0, 0x7FFF)):
        r = from_manual_control(decode(CODEC.mav.manual_control_encode(1, x, 0, z, 0, 0)), 1, p, 0)
        assert isinstance(r, Refused), (x, z)


def override(*chans: int, target: int = 1) -> object:
    values = list(chans) + [0xFFFF] * (18 - len(chans))
    return decode(CODEC.mav.rc_channels_override_encode(target, 1, *values))


def test_rc_override_map_calibration_release_and_ignore() -> None:
    p = ParamStore({})
    rc = OverrideChannels()
    assert rc.update(override(0, 0, 0, 0), 1, p, 0) is None  # nothing mapped overridden: no input
    r = rc.update(override(2000, 1250, 1500, 1000), 1, p, 5)
    assert isinstance(r, ManualInput)
    assert (r.roll, r.pitch, r.throttle, r.yaw) == (1.0, -0.5, 0.5, -1.0)
    r = rc.update(override(0xFFFF, 0xFFFF, 2000, 0xFFFF), 1, p, 6)  # ignore: the others stay
    assert isinstance(r, ManualInput) and (r.roll, r.pitch, r.throttle, r.yaw) == (1.0, -0.5, 1.0, -1.0)
    r = rc.update(override(0, 0xFFFF, 0xFFFF, 0xFFFF), 1, p, 7)  # released: centred
    assert isinstance(r, ManualInput) and r.roll == 0.0 and r.channels_us[0] == 1500
    assert isinstance(rc.update(override(2500), 1, p, 8), Refused)
    assert rc.update(override(1500, target=3), 1, p, 9) is None
    # another map and calibration: throttle on channel 5 with 1100-1900 us
    p2 = ParamStore({"RC_MAP_THROTTLE": 5, "RC5_MIN": 1100, "RC5_MAX": 1900})
    r = OverrideChannels().update(override(1500, 1500, 1000, 1500, 1700), 1, p2, 0)
    assert isinstance(r, ManualInput) and r.throttle == pytest.approx(0.75)


def test_the_stick_modes_on_the_wire() -> None:
    assert mode_from_px4(2, 0) is FlightMode.ALTCTL and mode_from_px4(7, 0) is FlightMode.STABILIZED
    assert custom_mode(FlightMode.ALTCTL) == 2 << 16 and custom_mode(FlightMode.STABILIZED) == 7 << 16


# --- the modes on the ideal vehicle ------------------------------------------------------------


def sticks(
    flight: Flight, pitch: float = 0.0, roll: float = 0.0, yaw: float = 0.0, throttle: float = 0.5
) -> None:
    """A reading now (the bench's link clock is the periods' time)."""
    flight.nav.manual.on_input(ManualInput(flight.t_us, pitch, roll, yaw, throttle, "test"))


def fly_with(flight: Flight, seconds: float, **stick: float) -> None:
    for _ in range(round(seconds * 1e6 / TICK_US)):
        sticks(flight, **stick)
        flight.step()


def test_arming_checks_and_mode_refusals() -> None:
    flight = Flight()
    flight.step()
    nav = flight.nav
    assert (
        nav.set_mode(FlightMode.ALTCTL, flight.t_us, flight.state).reason
        == "ALTCTL denied: no manual control input"
    )
    assert nav.set_mode(FlightMode.POSCTL, flight.t_us, flight.state).ok  # POSCTL without sticks: it holds
    sticks(flight, throttle=0.7)
    refused = nav.commander.arm(flight.t_us, flight.state)
    assert (
        refused.result is Result.TEMPORARILY_REJECTED
        and refused.reason == "Arming denied: throttle above center"
    )
    assert nav.set_mode(FlightMode.STABILIZED, flight.t_us, flight.state).ok
    sticks(flight, throttle=0.1)
    assert nav.commander.arm(flight.t_us, flight.state).reason == "Arming denied: high throttle"
    sticks(flight, throttle=0.0)
    assert nav.commander.arm(flight.t_us, flight.state).ok
    assert nav.commander.disarm(flight.t_us).ok
    assert nav.set_mode(FlightMode.POSCTL, flight.t_us, flight.state).ok
    flight.run(1.0)  # the sticks go stale: POSCTL is not armed in once they were lost
    assert nav.commander.arm(flight.t_us, flight.state).reason == "Arming denied: manual control lost"


def test_posctl_sticks_fly_the_heading_frame_and_hold_where_they_centre() -> None:
    flight = Flight(yaw=math.pi / 2)  # nose north
    flight.step()
    nav = flight.nav
    sticks(flight)
    assert nav.set_mode(FlightMode.POSCTL, flight.t_us, flight.state).ok
    assert nav.commander.arm(flight.t_us, flight.state).ok
    fly_with(flight, 2.0)
    assert nav.landed is LandedState.ON_GROUND  # centred throttle does not take off
    fly_with(flight, 3.0, throttle=1.0)  # full throttle: takes off, climbs at MPC_Z_VEL_MAX_UP
    assert nav.landed is LandedState.IN_AIR and flight.state.vel_enu_m_s[2] == pytest.approx(3.0)
    fly_with(flight, 3.0)
    fly_with(flight, 8.0, pitch=1.0)  # full forward, nose north
    ve, vn, _ = flight.state.vel_enu_m_s
    assert vn == pytest.approx(10.0) and abs(ve) < 1e-9
    fly_with(flight, 8.0, pitch=1.0, roll=1.0)  # diagonal: limited to MPC_VEL_MANUAL, north-east
    ve, vn, _ = flight.state.vel_enu_m_s
    assert math.hypot(ve, vn) == pytest.approx(10.0) and ve == pytest.approx(vn)
    fly_with(flight, 10.0)
    stopped = flight.pos
    fly_with(flight, 5.0)
    assert flight.pos == stopped and flight.state.vel_enu_m_s == (0.0, 0.0, 0.0)
    fly_with(flight, 0.5, yaw=1.0)  # right: clockwise, from north toward east
    assert math.degrees(nav.guidance.hold_yaw) < 90.0 - 0.4 * 150.0 * 0.5


def test_altctl_tilts_open_loop_and_stabilized_sets_the_attitude() -> None:
    flight = Flight()
    flight.airborne(10.0)
    nav = flight.nav
    sticks(flight)
    assert nav.set_mode(FlightMode.ALTCTL, flight.t_us, flight.state).ok
    sticks(flight, pitch=1.0)
    out = flight.step()
    assert out.setpoint is not None and out.setpoint.xy_open_loop
    acc = out.setpoint.acc_enu_m_s2
    assert acc is not None  # nose east (yaw 0), Euler law: a = tilt_max [rad] * g forward
    assert acc[0] == pytest.approx(math.radians(35.0) * 9.80665) and acc[1] == pytest.approx(0.0, abs=1e-12)
    sticks(flight)
    assert nav.set_mode(FlightMode.STABILIZED, flight.t_us, flight.state).ok
    sticks(flight, roll=0.5, throttle=0.5)
    out = flight.step()
    assert out.setpoint is None and out.attitude is not None
    q, thrust = out.attitude
    roll, pitch, _ = quat_to_euler(q)
    assert math.degrees(roll) == pytest.approx(17.5) and pitch == pytest.approx(0.0, abs=1e-12)
    assert thrust == nav.hover_thrust_norm  # mid stick hovers
    # a diagonal stick tilts no further than a straight one (PX4's tilt vector)
    r, p, _ = quat_to_euler(
        _yaw_then_tilt(0.3, math.radians(35.0) / math.sqrt(2), math.radians(35.0) / math.sqrt(2))
    )
    assert math.degrees(math.acos(math.cos(r) * math.cos(p))) == pytest.approx(35.0)


def test_the_position_pid_leaves_xy_open_loop_to_the_feed_forward() -> None:
    pid = PositionPid(PositionGains.from_params(ParamStore({})))
    state = state_at(0, (5.0, -3.0, 10.0), (2.0, 1.0, 0.0))
    sp = TrajectorySetpoint(0, (0.0, 0.0, 10.0), (0.0, 0.0, 0.0), (1.5, -0.5, 0.0), xy_open_loop=True)
    acc = pid.update(sp, state, 0.02)
    assert acc.acc_enu_m_s2[:2] == (1.5, -0.5)
    assert pid.integrator_enu_m_s2[:2] == (0.0, 0.0)


def test_heartbeat_says_manual_input_in_the_stick_modes() -> None:
    from autopilot.mavlink.telemetry import TelemetrySnapshot  # noqa: PLC0415

    fields = dict.fromkeys(TelemetrySnapshot.__slots__)  # type: ignore[attr-defined]
    for mode, guided in (
        (FlightMode.POSCTL, True),
        (FlightMode.ALTCTL, False),
        (FlightMode.STABILIZED, False),
    ):
        snap = TelemetrySnapshot(
            **{
                **fields,
                "armed": False,
                "mode": mode,
                "terminated": False,
                "failsafe": False,
                "sensors_lost": False,
            }
        )  # type: ignore[arg-type]
        base = heartbeat(CODEC, snap).base_mode
        assert base & m2.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
        assert bool(base & m2.MAV_MODE_FLAG_GUIDED_ENABLED) is guided


# --- loss and takeover --------------------------------------------------------------------------


def test_loss_holds_then_returns_and_never_without_input() -> None:
    flight = Flight()
    flight.airborne(10.0)
    nav = flight.nav
    flight.run(10.0)  # AUTO.LOITER, never any stick: no loss
    assert nav.commander.decision.action.name == "NONE"
    sticks(flight)
    assert nav.set_mode(FlightMode.POSCTL, flight.t_us, flight.state).ok
    fly_with(flight, 1.0)
    last = flight.t_us - TICK_US  # the last reading's time (fly_with stamps it before the period)
    flight.run_until(lambda o: nav.commander.decision.action.name == "HOLD", 2.0)
    assert 500_000 < flight.t_us - last <= 500_000 + TICK_US  # COM_RC_LOSS_T, to the period
    assert any(e == "Failsafe: manual control lost: hold, return in 5 s" for e in flight.events)
    flight.run_until(lambda o: o.mode is FlightMode.AUTO_RTL, 6.0)
    assert 5_500_000 < flight.t_us - last <= 5_500_000 + 2 * TICK_US


def test_sticks_back_in_the_hold_delay_resume_and_a_deflection_takes_over() -> None:
    flight = Flight()
    flight.airborne(10.0)
    nav = flight.nav
    sticks(flight)
    assert nav.set_mode(FlightMode.ALTCTL, flight.t_us, flight.state).ok
    fly_with(flight, 1.0)
    flight.run_until(lambda o: nav.commander.decision.delaying, 2.0)
    fly_with(flight, 0.2)  # input back (centred): the loss clears, ALTCTL again
    assert nav.commander.decision.action.name == "NONE" and nav.mode is FlightMode.ALTCTL
    # another failsafe's hold delay (data link lost): a stick beyond COM_RC_STICK_OV takes over in POSCTL
    nav.commander.on_gcs_heartbeat(flight.t_us)
    for _ in range(round(10.2e6 / TICK_US)):
        sticks(flight)
        flight.step()
        if nav.commander.decision.delaying:
            break
    assert nav.commander.decision.delaying
    fly_with(flight, 0.1, roll=0.5)
    assert nav.mode is FlightMode.POSCTL and not nav.commander.decision.delaying
    assert "Pilot took over: POSCTL" in flight.events


@pytest.mark.parametrize("mode", [FlightMode.ALTCTL, FlightMode.POSCTL])
def test_switching_from_an_auto_mode_with_the_throttle_far_from_centre_does_not_jump(
    mode: FlightMode,
) -> None:
    """PX4 starts ALTCTL/POSCTL from the current state: full (or zero) throttle at the switch ramps the
    climb rate from the hover's 0 within the smoother's acceleration and jerk limits."""
    for throttle in (1.0, 0.0):
        flight = Flight()
        flight.airborne(10.0)
        nav = flight.nav
        sticks(flight, throttle=throttle)
        start = flight.pos
        assert nav.set_mode(mode, flight.t_us, flight.state).ok
        vz = []
        for _ in range(5):
            sticks(flight, throttle=throttle)
            out = flight.step()
            assert out.setpoint is not None and out.setpoint.vel_enu_m_s is not None
            vz.append(out.setpoint.vel_enu_m_s[2])
        # MPC_JERK_AUTO 4 m/s^3: after k periods of 20 ms at most 4 (k dt)^2 / 2 m/s
        for k, v in enumerate(vz, 1):
            assert abs(v) <= 0.5 * 4.0 * (k * 0.02) ** 2 + 1e-9, vz
        assert math.dist(flight.pos, start) < 0.01


def test_the_newest_reading_wins_whatever_its_source() -> None:
    flight = Flight()
    flight.step()
    p = ParamStore({})
    mc = from_manual_control(
        decode(CODEC.mav.manual_control_encode(1, 1000, 0, 500, 0, 0)), 1, p, flight.t_us
    )
    rc = OverrideChannels().update(override(1500, 1000, 1500, 1500), 1, p, flight.t_us + 1)
    assert isinstance(mc, ManualInput) and isinstance(rc, ManualInput)
    for reading in (mc, rc):
        flight.nav.manual.on_input(reading)
    got = flight.nav.sticks(flight.t_us + 1)
    assert got is rc and got.pitch == -1.0 and got.source == "RC_CHANNELS_OVERRIDE"
    flight.nav.manual.on_input(mc)
    assert flight.nav.sticks(flight.t_us + 1) is mc and flight.nav.manual.accepted == 3
