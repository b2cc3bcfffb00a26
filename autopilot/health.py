"""Loop health: how late each control tick starts, overruns and stalls (pure bookkeeping).

A tick is *late* by ``actual_start − scheduled_start``. An *overrun* is a tick late by more than one
period (the loop missed its slot); a *stall* is a gap of more than ``STALL_PERIODS`` periods with no
tick at all. Lateness goes into a fixed histogram (1 µs bins up to 2 ms, then 100 µs bins up to 100 ms)
so percentiles cost nothing per tick and memory stays constant over hours.
"""

from __future__ import annotations

from dataclasses import dataclass

STALL_PERIODS = 10
_FINE_BINS = 2000  # 1 µs bins: 0 … 1999 µs
_COARSE_BIN_US = 100
_COARSE_BINS = 980  # 2 ms … 100 ms


@dataclass(frozen=True, slots=True)
class LoopHealthReport:
    """Summary of one loop.

    Attributes:
        ticks: ticks run.
        late_p50_us: median start lateness [µs].
        late_p99_us: 99th percentile [µs].
        late_max_us: worst [µs].
        overruns: ticks late by more than one period.
        stalls: gaps longer than ``STALL_PERIODS`` periods.
        period_us: nominal period [µs].
    """

    ticks: int
    late_p50_us: float
    late_p99_us: float
    late_max_us: float
    overruns: int
    stalls: int
    period_us: int


class LoopHealth:
    """Lateness histogram and counters of one periodic loop."""

    __slots__ = ("_coarse", "_fine", "_last_start_us", "max_us", "overruns", "period_us", "stalls", "ticks")

    def __init__(self, period_us: int) -> None:
        if period_us <= 0:
            raise ValueError("period must be positive")
        self.period_us = period_us
        self._fine = [0] * _FINE_BINS
        self._coarse = [0] * (_COARSE_BINS + 1)
        self.ticks = 0
        self.overruns = 0
        self.stalls = 0
        self.max_us = 0.0
        self._last_start_us: int | None = None

    def record(self, scheduled_us: int, started_us: int) -> None:
        """Log one tick scheduled for ``scheduled_us`` that started at ``started_us`` [µs]."""
        late = max(0, started_us - scheduled_us)
        self.ticks += 1
        if late < _FINE_BINS:
            self._fine[late] += 1
        else:
            self._coarse[min(_COARSE_BINS, (late - _FINE_BINS) // _COARSE_BIN_US)] += 1
        self.max_us = max(self.max_us, float(late))
        if late > self.period_us:
            self.overruns += 1
        if (
            self._last_start_us is not None
            and started_us - self._last_start_us > STALL_PERIODS * self.period_us
        ):
            self.stalls += 1
        self._last_start_us = started_us

    def percentile_us(self, q: float) -> float:
        """Lateness at quantile ``q`` in [0, 1] [µs] (bin resolution: 1 µs below 2 ms)."""
        if self.ticks == 0:
            return 0.0
        rank = q * (self.ticks - 1)
        seen = 0
        for i, n in enumerate(self._fine):
            seen += n
            if seen > rank:
                return float(i)
        for i, n in enumerate(self._coarse):
            seen += n
            if seen > rank:
                return float(_FINE_BINS + i * _COARSE_BIN_US)
        return self.max_us

    def report(self) -> LoopHealthReport:
        """Current summary."""
        return LoopHealthReport(
            ticks=self.ticks,
            late_p50_us=self.percentile_us(0.5),
            late_p99_us=self.percentile_us(0.99),
            late_max_us=self.max_us,
            overruns=self.overruns,
            stalls=self.stalls,
            period_us=self.period_us,
        )


class PaceLateness:
    """Lockstep ticks against the wall clock: how late each starts against ``factor`` × real time.

    A lockstep loop is never late on its own clock (it ticks on each sample), yet when the plant paces
    itself to ``factor`` × real time (its ``--speed-factor``) a tick can still start late against that
    schedule: the plant published late, or this process waited for a CPU. The schedule is anchored at
    the earliest tick seen: each tick's offset ``wall − sim / factor`` is compared with the smallest
    offset so far, so a tick's lateness is how much later than the best one it ran. A vehicle that falls
    behind real time for good shows that as lateness growing without bound, as it should.
    """

    __slots__ = ("_best_us", "factor", "health")

    def __init__(self, factor: float, period_us: int) -> None:
        """``factor``: the plant's speed factor (> 0); ``period_us``: the loop's period [µs].

        Raises:
            ValueError: ``factor`` is not a positive finite number.
        """
        if not (0.0 < factor < float("inf")):
            raise ValueError(f"pace factor must be a positive number, got {factor}")
        self.factor = factor
        self.health = LoopHealth(period_us)
        self._best_us: float | None = None

    def record(self, sim_us: int, wall_us: int) -> int:
        """One tick at simulated ``sim_us`` that started at wall ``wall_us`` (both [µs]); returns
        the wall time [µs] it was due at."""
        due_offset = sim_us / self.factor
        offset = wall_us - due_offset
        if self._best_us is None or offset < self._best_us:
            self._best_us = offset
        due_us = round(self._best_us + due_offset)
        self.health.record(due_us, wall_us)
        return due_us

    def restart(self) -> None:
        """A new timeline (the simulator restarted): anchor the schedule afresh."""
        self._best_us = None
