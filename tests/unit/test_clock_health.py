"""The clock abstraction (lockstep and wall) and loop-health bookkeeping."""

from __future__ import annotations

import asyncio

import pytest

from autopilot.clock import ClockResetError, LockstepClock, SpinMargin, WallClock
from autopilot.health import LoopHealth, PaceLateness


async def test_lockstep_sleepers_wake_in_order_when_time_reaches_them() -> None:
    clock = LockstepClock()
    woke: list[int] = []

    async def sleeper(t: int) -> None:
        await clock.sleep_until(t)
        woke.append(t)

    tasks = [asyncio.create_task(sleeper(t)) for t in (8000, 4000, 12000)]
    await asyncio.sleep(0)
    clock.advance(4000)
    await asyncio.sleep(0)
    assert woke == [4000]
    clock.advance(9000)
    await asyncio.sleep(0)
    assert woke == [4000, 8000]
    clock.advance(12000)
    await asyncio.gather(*tasks)
    assert woke == [4000, 8000, 12000]


async def test_lockstep_refuses_going_back_and_reset_fails_sleepers() -> None:
    clock = LockstepClock()
    clock.advance(5000)
    with pytest.raises(ValueError, match="backwards"):
        clock.advance(4000)
    task = asyncio.create_task(clock.sleep_until(9000))
    await asyncio.sleep(0)
    clock.reset(0)
    with pytest.raises(ClockResetError):
        await task
    assert clock.now_us() == 0


@pytest.mark.parametrize("spin_us", [0, 300, 5000])
async def test_wall_clock_sleeps_until_the_deadline(spin_us: int) -> None:
    """With or without a spin margin (shorter or longer than the sleep), never back before the deadline."""
    clock = WallClock(spin_us=spin_us)
    try:
        for _ in range(20):
            deadline = clock.now_us() + 2000
            await clock.sleep_until(deadline)
            assert clock.now_us() >= deadline
    finally:
        clock.close()


def test_wall_clock_refuses_a_negative_spin() -> None:
    with pytest.raises(ValueError, match="spin_us"):
        WallClock(spin_us=-1)


async def test_wall_clock_single_sleeper() -> None:
    clock = WallClock()
    if not clock.precise:
        pytest.skip("no timerfd on this platform")
    try:
        first = asyncio.create_task(clock.sleep_until(clock.now_us() + 50_000))
        await asyncio.sleep(0)
        with pytest.raises(RuntimeError, match="already in use"):
            await clock.sleep_until(clock.now_us() + 10_000)
        await first
    finally:
        clock.close()


def test_loop_health_percentiles_overruns_and_stalls() -> None:
    h = LoopHealth(4000)
    t = 0
    for i in range(1000):
        late = 10 if i < 980 else 300
        h.record(t, t + late)
        t += 4000
    h.record(t, t + 5000)  # one overrun (late > one period)
    t += 100_000
    h.record(t, t)  # after a gap of 25 periods: a stall
    r = h.report()
    assert r.ticks == 1002
    assert r.late_p50_us == 10
    assert r.late_p99_us == 300
    assert r.late_max_us == 5000
    assert r.overruns == 1
    assert r.stalls == 1


def test_spin_margin_grows_to_cover_the_delays_seen() -> None:
    """Window 100, quantile 0.95: after 100 wake-ups of which 10 were 900 µs late, the margin covers them."""
    spin = SpinMargin(300, 4000, window=100, quantile=0.95, headroom_us=50)
    assert spin.margin_us == 300
    for i in range(100):
        spin.record(900 if i % 10 == 0 else 120)
    assert spin.margin_us == 950


def test_spin_margin_stays_within_its_bounds_and_narrows_again() -> None:
    spin = SpinMargin(300, 2000, window=40, quantile=0.9, headroom_us=0)
    for _ in range(20):
        spin.record(10_000)  # far beyond the cap, but only half a window: growth, not the jump
    assert spin.margin_us == 2000
    for _ in range(19):
        spin.record(50)
    assert spin.margin_us == 2000  # recomputed at 30 samples: the late ones still above the quantile
    spin.record(50)
    for _ in range(40):
        spin.record(50)  # the late ones have left the window: back to the floor, not below
    assert spin.margin_us == 300


def test_spin_margin_stops_sleeping_once_a_full_window_needs_more_than_a_quarter_of_the_cap() -> None:
    spin = SpinMargin(300, 4000, window=40, quantile=0.9, headroom_us=0)
    for _ in range(30):
        spin.record(1200)  # past a quarter of the cap before the window is full: grows to 1200 only
    assert spin.margin_us == 1200
    for _ in range(10):
        spin.record(1200)  # full window, still past a quarter of the cap: the whole cap
    assert spin.margin_us == 4000


def test_spin_margin_below_a_quarter_of_the_cap_does_not_jump() -> None:
    spin = SpinMargin(300, 4000, window=40, quantile=0.9, headroom_us=0)
    for _ in range(80):
        spin.record(900)
    assert spin.margin_us == 900


def test_spin_margin_is_fixed_when_max_is_not_above_min() -> None:
    spin = SpinMargin(300, 0, window=4)
    for _ in range(20):
        spin.record(5000)
    assert spin.margin_us == 300


def test_spin_margin_ignores_a_small_minority_of_outliers() -> None:
    """Quantile 0.998 of 1000 (the defaults): three outliers in 2000 wake-ups do not move the margin."""
    spin = SpinMargin(300, 4000)
    for i in range(2000):
        spin.record(8000 if i in (5, 500, 1500) else 100)
    assert spin.margin_us == 300


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"min_us": -1, "max_us": 0}, "must be >= 0"),
        ({"min_us": 0, "max_us": 0, "headroom_us": -5}, "must be >= 0"),
        ({"min_us": 0, "max_us": 0, "window": 3}, "window"),
        ({"min_us": 0, "max_us": 0, "quantile": 0.0}, "quantile"),
        ({"min_us": 0, "max_us": 0, "quantile": 1.5}, "quantile"),
    ],
)
def test_spin_margin_refuses_bad_settings(kwargs: dict[str, float], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        SpinMargin(**kwargs)  # type: ignore[arg-type]


async def test_wall_clock_serves_other_tasks_while_it_spins() -> None:
    """A margin longer than the sleep means polling the whole time; other tasks must still run."""
    clock = WallClock(spin_us=500_000)
    ticks = 0

    async def other() -> None:
        nonlocal ticks
        while True:
            ticks += 1
            await asyncio.sleep(0)

    task = asyncio.create_task(other())
    try:
        deadline = clock.now_us() + 200_000  # long enough for a loaded machine to turn the loop often
        await clock.sleep_until(deadline)
        assert clock.now_us() >= deadline
        assert ticks > 10
    finally:
        task.cancel()
        clock.close()


def test_pace_lateness_measures_ticks_against_the_earliest_one() -> None:
    """Lockstep against F × real time: the schedule is anchored at the earliest tick; a tick that runs
    later than that schedule is late by the difference, and one that falls behind for good stays late."""
    pace = PaceLateness(1.0, 4000)
    wall0 = 1_000_000_000
    # ticks every 4 ms of sim time; the first one 300 µs late, the second on the best schedule
    for sim_us, extra_us in [(0, 300), (4000, 0), (8000, 50), (12000, 2500), (16000, 0)]:
        pace.record(sim_us, wall0 + sim_us + extra_us)
    report = pace.health.report()
    # against the anchor of the 2nd tick: 0 (the first was judged before it), 0, 50, 2500, 0
    assert (report.ticks, report.late_max_us, report.late_p50_us, report.overruns) == (5, 2500.0, 0.0, 0)
    for k in range(5, 10):  # 6 ms behind from now on: every tick late by that much, five over a period
        pace.record(k * 4000, wall0 + k * 4000 + 6000)
    assert pace.health.report().overruns == 5
    assert pace.health.percentile_us(1.0) == 6000.0


def test_pace_lateness_at_five_times_real_time_and_after_a_restart() -> None:
    pace = PaceLateness(5.0, 4000)
    for k in range(10):  # 4 ms of sim time every 0.8 ms of wall time: on time
        pace.record(k * 4000, 5_000_000 + k * 800)
    assert pace.health.report().late_max_us == 0.0
    pace.restart()  # a new timeline starting at sim 0 again, later on the wall clock: not late
    pace.record(0, 9_000_000)
    pace.record(4000, 9_000_800 + 200)
    assert (pace.health.ticks, pace.health.max_us) == (12, 200.0)


@pytest.mark.parametrize("factor", [0.0, -1.0, float("nan"), float("inf")])
def test_pace_lateness_refuses_a_factor_that_is_not_positive(factor: float) -> None:
    with pytest.raises(ValueError, match="positive"):
        PaceLateness(factor, 4000)
