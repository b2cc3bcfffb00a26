"""Land detector: staged ground contact → maybe landed → landed, takeoff, refusal, closed-loop landing."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable

import pytest

from autopilot.airframe import Frame, load_builtin_vehicle
from autopilot.messages import TrajectorySetpoint
from autopilot.nav.land_detector import LandDetector, LandDetectorConfig, LandState
from autopilot.nav.trajectory import SetpointSmoother, SmootherLimits
from autopilot.params import ParamStore
from autopilot.rotation import Vec3
from sitl.dynamics import Plant
from sitl.inprocess import fly

TICK_US = 20_000  # 50 Hz position loop
Sample = tuple[Vec3, float]  # (velocity ENU [m/s], thrust / hover thrust)


def in_air(t0_us: int = 0) -> LandDetector:
    det = LandDetector(ParamStore())
    det.reset(t0_us, landed=False)
    return det


def feed(det: LandDetector, samples: Iterable[Sample], t0_us: int = 0) -> list[LandState]:
    return [det.update(t0_us + k * TICK_US, vel, thrust) for k, (vel, thrust) in enumerate(samples)]


def repeat(sample: Sample, seconds: float) -> list[Sample]:
    return [sample] * round(seconds * 1e6 / TICK_US)


HOVER: Sample = ((0.0, 0.0, 0.0), 1.0)
DESCEND_LAND_SPEED: Sample = ((0.0, 0.0, -0.7), 0.99)
TOUCHED_DOWN: Sample = ((0.0, 0.0, 0.0), 0.72)  # the setpoint is below the ground: thrust well below hover


def first_landed(states: list[LandState]) -> int:
    return next(k for k, s in enumerate(states) if s is LandState.ON_GROUND)


# --- enum and configuration ---------------------------------------------------------------------------------


def test_land_state_uses_mav_landed_state_numbers_and_is_truthy_when_landed() -> None:
    assert [s.value for s in LandState] == [0, 1, 2, 3, 4]
    assert [s.name for s in LandState] == ["UNDEFINED", "ON_GROUND", "IN_AIR", "TAKEOFF", "LANDING"]
    assert bool(LandState.ON_GROUND)
    assert not any(bool(s) for s in LandState if s is not LandState.ON_GROUND)


def test_config_reads_lndmc_z_vel_max() -> None:
    det = LandDetector(ParamStore({"LNDMC_Z_VEL_MAX": 0.4}))
    assert det.config.z_vel_max_m_s == 0.4
    assert LandDetector().config.z_vel_max_m_s == ParamStore().get("LNDMC_Z_VEL_MAX")


@pytest.mark.parametrize(
    "changes", [{"trigger_time_s": 0.0}, {"z_vel_max_m_s": math.nan}, {"min_thrust_fraction": 0.95}]
)
def test_config_is_validated(changes: dict[str, float]) -> None:
    with pytest.raises(ValueError, match="must"):
        dataclasses.replace(LandDetectorConfig(), **changes)


# --- synthetic series ---------------------------------------------------------------------------------------


def test_touchdown_is_landed_after_the_trigger_time_and_within_1_5_s() -> None:
    det = in_air()
    series = repeat(HOVER, 5.0) + repeat(DESCEND_LAND_SPEED, 5.0)
    touchdown = len(series)
    states = feed(det, series + repeat(TOUCHED_DOWN, 3.0))
    k = first_landed(states)
    assert k >= touchdown
    delay_s = (k - touchdown) * TICK_US / 1e6
    assert 1.0 <= delay_s <= 1.5
    assert all(s is LandState.ON_GROUND for s in states[k:])
    assert det.landed and det.state is LandState.ON_GROUND


def test_never_landed_while_hovering_or_descending_at_land_speed() -> None:
    det = in_air()
    states = feed(det, repeat(HOVER, 30.0) + repeat(DESCEND_LAND_SPEED, 30.0))
    assert all(s is LandState.IN_AIR for s in states)


def test_never_landed_in_a_hover_with_a_light_vehicle_or_a_slow_creep() -> None:
    det = in_air()
    # an integrator that learnt a 12 % lighter vehicle, and a creep at LNDMC_Z_VEL_MAX / 2
    series = repeat(((0.0, 0.0, 0.0), 0.88), 20.0) + repeat(((0.0, 0.0, -0.12), 0.95), 20.0)
    assert all(s is LandState.IN_AIR for s in feed(det, series))


def test_thrust_dip_at_the_start_of_a_descent_is_not_a_landing() -> None:
    # jerk-limited start of a 1.5 m/s descent: thrust down to 0.8 while |vz| is still small
    series: list[Sample] = []
    for k in range(40):
        t = k * TICK_US / 1e6
        vz = -min(1.5, 2.0 * t * t) if t < 0.6 else -1.5
        series.append(((0.0, 0.0, vz), 0.8 if t < 0.6 else 1.0))
    det = in_air()
    assert all(s is LandState.IN_AIR for s in feed(det, repeat(HOVER, 1.0) + series + repeat(HOVER, 3.0)))


def test_any_interruption_restarts_the_stages() -> None:
    det = in_air()
    bounce: Sample = ((0.0, 0.0, 0.4), 0.72)
    series = [*repeat(TOUCHED_DOWN, 0.9), bounce, *repeat(TOUCHED_DOWN, 2.0)]
    states = feed(det, series)
    k = first_landed(states)
    assert (k - 46) * TICK_US / 1e6 >= 1.0  # counted again from after the bounce (tick 45)


def test_ground_contact_then_maybe_landed_then_landed() -> None:
    det = in_air()
    stage_ticks = round(1e6 / 3 / TICK_US) + 1
    for k in range(3 * stage_ticks + 1):
        det.update(k * TICK_US, *TOUCHED_DOWN)
        if k == stage_ticks - 2:
            assert not det.ground_contact
        if k == stage_ticks:
            assert det.ground_contact and not det.maybe_landed
        if k == 2 * stage_ticks:
            assert det.maybe_landed and not det.landed
    assert det.landed


def test_low_thrust_but_not_much_below_hover_is_only_ground_contact() -> None:
    det = in_air()
    states = feed(det, repeat(((0.0, 0.0, 0.0), 0.87), 10.0))  # below 0.9 but not below 0.85
    assert all(s is LandState.IN_AIR for s in states)
    assert det.ground_contact and not det.maybe_landed


def test_horizontal_movement_prevents_landing() -> None:
    det = in_air()
    assert all(s is LandState.IN_AIR for s in feed(det, repeat(((2.0, 0.0, 0.0), 0.72), 5.0)))


def test_height_above_ground_prevents_landing() -> None:
    det = in_air()
    states = [det.update(k * TICK_US, *TOUCHED_DOWN, alt_agl_m=3.0) for k in range(250)]
    assert all(s is LandState.IN_AIR for s in states)


# --- takeoff, arming ----------------------------------------------------------------------------------------


def test_takeoff_needs_thrust_and_climb_or_height() -> None:
    det = LandDetector(ParamStore())
    det.reset(0)
    assert det.update(0, (0.0, 0.0, 0.0), 1.3) is LandState.ON_GROUND  # spinning up, not moving
    assert det.update(TICK_US, (0.0, 0.0, 0.5), 0.3) is LandState.ON_GROUND  # carried up by hand
    assert det.update(2 * TICK_US, (0.0, 0.0, 0.2), 1.2) is LandState.ON_GROUND  # climbing too slowly
    assert det.update(3 * TICK_US, (0.0, 0.0, 0.35), 1.2) is LandState.IN_AIR
    det.reset(4 * TICK_US)
    assert det.update(5 * TICK_US, (0.0, 0.0, 0.0), 1.0, alt_agl_m=0.6) is LandState.IN_AIR


def test_landed_stays_landed_with_thrust_up_until_a_climb() -> None:
    det = in_air()
    feed(det, repeat(TOUCHED_DOWN, 2.0))
    assert det.landed
    later = 3_000_000
    assert det.update(later, (0.0, 0.0, 0.0), 1.05) is LandState.ON_GROUND
    assert det.update(later + TICK_US, (0.0, 0.0, 0.6), 1.1) is LandState.IN_AIR


def test_disarmed_is_on_the_ground_and_forgets_the_evidence() -> None:
    det = in_air()
    feed(det, repeat(TOUCHED_DOWN, 0.8))
    assert det.update(800_000, (0.0, 0.0, 3.0), 1.5, armed=False) is LandState.ON_GROUND
    assert det.landed and not det.ground_contact


# --- refusal ------------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("vel", "thrust", "alt"),
    [
        ((math.nan, 0.0, 0.0), 1.0, None),
        ((0.0, 0.0, math.inf), 1.0, None),
        ((0.0, 0.0, 0.0), math.nan, None),
        ((0.0, 0.0, 0.0), 1.0, math.nan),
    ],
)
def test_non_finite_input_is_refused(vel: Vec3, thrust: float, alt: float | None) -> None:
    det = in_air()
    feed(det, repeat(TOUCHED_DOWN, 0.5))
    with pytest.raises(ValueError, match="non-finite"):
        det.update(600_000, vel, thrust, alt_agl_m=alt)
    assert det.state is LandState.IN_AIR and det.ground_contact


def test_time_going_backwards_is_refused() -> None:
    det = in_air()
    det.update(1_000_000, *HOVER)
    with pytest.raises(ValueError, match="backwards"):
        det.update(999_999, *HOVER)


# --- closed loop: the cascade lands the plant, the detector watches -----------------------------------------


@pytest.mark.slow
@pytest.mark.parametrize("frame", [Frame.X, Frame.PLUS], ids=["x", "plus"])
def test_closed_loop_landing_is_detected_within_1_5_s_of_touchdown(frame: Frame) -> None:
    """Hover 3 s at 3 m, then descend at MPC_LAND_SPEED towards a point 1 m below the ground."""
    params = ParamStore()
    vehicle = load_builtin_vehicle(frame)
    w = vehicle.hover_rotor_speed_rad_s
    start = (0.0, 0.0, 3.0)
    initial = Plant(vehicle).initial_state(start, rotor_speed_rad_s=(w, w, w, w))
    limits = dataclasses.replace(
        SmootherLimits.from_params(params), vel_down_m_s=params.get("MPC_LAND_SPEED")
    )
    sm = SetpointSmoother(limits)
    sm.reset(start)
    att_hz = params.get_int("LOOP_ATT_HZ")
    every = round(att_hz / params.get_int("LOOP_POS_HZ"))
    last: dict[int, TrajectorySetpoint] = {}

    def schedule(t: float) -> TrajectorySetpoint:
        tick = round(t * att_hz) // every
        if tick not in last:
            last.clear()
            last[tick] = sm.update(start if t < 3.0 else (0.0, 0.0, -1.0), 0.0, every / att_hz)
        return last[tick]

    log = fly(vehicle, schedule, 10.0, params=params, initial=initial)
    det = LandDetector(params)
    det.reset(0, landed=False)
    touchdown_s = next(s.t_s for s in log if s.state.on_ground)
    landed_s = math.inf
    for s in log[::every]:  # the position-loop rate
        collective = sum(x * x for x in s.state.rotor_speed_rad_s) / (4.0 * w * w)
        if det.update(round(s.t_s * 1e6), s.state.vel_enu_m_s, collective):
            landed_s = min(landed_s, s.t_s)
    assert 3.0 + 2.5 < touchdown_s < 3.0 + 5.5  # 3 m at 0.7 m/s
    assert touchdown_s < landed_s <= touchdown_s + 1.5
    assert det.landed
