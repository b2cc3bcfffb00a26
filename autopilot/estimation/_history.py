"""A short, timestamped history of the IMU's running delta-velocity, for GPS alignment."""

from __future__ import annotations

from collections import deque

Integrals = tuple[float, float, float, float, float, float]
"""``(Δv_e, Δv_n, Δv_u, ∫f_x, ∫f_y, ∫f_z)``: ∫(R̂ f_c − g ẑ) dt [m/s, ENU] and ∫f_c dt [m/s, FLU]."""

_ZERO6: Integrals = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


class DeltaVelocityHistory:
    """Running integrals of the bias-corrected specific force, sampled at every IMU step.

    ``at(t)`` interpolates them at a GPS timestamp, so a fix can be compared with (and propagated
    by) exactly the IMU interval it belongs to, whatever its delivery latency.

    Args:
        span_us: how far back lookups must reach [µs]; older entries are dropped.
    """

    __slots__ = ("_cum", "_hist", "_span_us")

    def __init__(self, span_us: int) -> None:
        self._span_us = span_us
        self._cum: list[float] = [0.0] * 6
        self._hist: deque[tuple[int, Integrals]] = deque()

    def clear(self, t_us: int) -> None:
        """Restart the integrals at zero at time ``t_us`` [µs]."""
        self._cum = [0.0] * 6
        self._hist.clear()
        self._hist.append((t_us, _ZERO6))

    @property
    def latest(self) -> Integrals:
        """The integrals at the newest entry."""
        return self._hist[-1][1] if self._hist else _ZERO6

    def add(self, t_us: int, dv_enu: tuple[float, float, float], df_flu: tuple[float, float, float]) -> None:
        """Accumulate one IMU step's increments (already multiplied by dt) ending at ``t_us``."""
        c = self._cum
        c[0] += dv_enu[0]
        c[1] += dv_enu[1]
        c[2] += dv_enu[2]
        c[3] += df_flu[0]
        c[4] += df_flu[1]
        c[5] += df_flu[2]
        hist = self._hist
        hist.append((t_us, (c[0], c[1], c[2], c[3], c[4], c[5])))
        oldest_needed = t_us - self._span_us
        while len(hist) > 1 and hist[1][0] <= oldest_needed:
            hist.popleft()

    def at(self, t_us: int) -> Integrals | None:
        """Integrals at ``t_us`` [µs], linearly interpolated; the newest for a time at or after it;
        None for a time before the oldest entry."""
        hist = self._hist
        if not hist or t_us < hist[0][0]:
            return None
        t_new, c_new = hist[-1]
        if t_us >= t_new:
            return c_new
        for i in range(len(hist) - 2, -1, -1):
            t0, c0 = hist[i]
            if t0 <= t_us:
                t1, c1 = hist[i + 1]
                w = (t_us - t0) / (t1 - t0)
                return (
                    c0[0] + w * (c1[0] - c0[0]),
                    c0[1] + w * (c1[1] - c0[1]),
                    c0[2] + w * (c1[2] - c0[2]),
                    c0[3] + w * (c1[3] - c0[3]),
                    c0[4] + w * (c1[4] - c0[4]),
                    c0[5] + w * (c1[5] - c0[5]),
                )
        return None
