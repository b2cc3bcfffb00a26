"""Gusts: a seeded, time-correlated wind about the mean (``sitl plant --gust``, scenario ``gust_m_s``).

Each ENU axis is a first-order Gauss-Markov process (the low-altitude Dryden spectrum's
velocity component reduced to its first-order shape), discretised exactly over whatever interval
passes between two queries, so its statistics do not depend on how often it is asked (the plant asks
once per step; the same seed and step give the same gusts bit for bit):

    g(t + Δt) = a g(t) + σ √(1 − a²) n,    a = exp(−Δt / τ),    n ~ N(0, 1)

with standard deviation ``σ`` horizontally and ``σ / 2`` vertically (vertical gusts near the ground
are weaker) and correlation time ``τ``. A pure model: state in, wind out, no clock of its own.
"""

from __future__ import annotations

import math

import numpy as np

from autopilot.rotation import Vec3

DEFAULT_TAU_S = 2.0
"""Correlation time of the gusts [s] (a few seconds: what a hovering multicopter meets near the ground)."""


class GustModel:
    """Mean wind plus gusts of 1-sigma ``sigma_m_s`` [m/s], correlation time ``tau_s`` [s], seeded.

    Raises:
        ValueError: a negative or non-finite sigma, a non-positive tau, a non-finite mean.
    """

    __slots__ = ("_g", "_rng", "_scale", "_t_us", "mean_enu_m_s", "sigma_m_s", "tau_s")

    def __init__(
        self, mean_enu_m_s: Vec3, sigma_m_s: float, *, tau_s: float = DEFAULT_TAU_S, seed: int = 0
    ) -> None:
        if not (sigma_m_s >= 0.0 and math.isfinite(sigma_m_s)):
            raise ValueError(f"gust sigma must be a finite number >= 0, got {sigma_m_s}")
        if not (tau_s > 0.0 and math.isfinite(tau_s)):
            raise ValueError(f"gust correlation time must be > 0, got {tau_s}")
        if not all(math.isfinite(v) for v in mean_enu_m_s):
            raise ValueError(f"mean wind must be finite, got {mean_enu_m_s}")
        self.mean_enu_m_s = mean_enu_m_s
        self.sigma_m_s = sigma_m_s
        self.tau_s = tau_s
        self._scale = (sigma_m_s, sigma_m_s, 0.5 * sigma_m_s)
        # a stream of its own, apart from the sensors' (seed + a fixed offset: same seed, new stream)
        self._rng = np.random.default_rng([seed, 0x6057])
        self._g = [s * float(self._rng.standard_normal()) for s in self._scale]  # stationary start
        self._t_us: int | None = None

    def wind_enu_m_s(self, time_us: int) -> Vec3:
        """The wind at simulated ``time_us`` [µs] (queries in non-decreasing time)."""
        last = self._t_us
        if last is not None and time_us > last:
            a = math.exp(-(time_us - last) / 1e6 / self.tau_s)
            b = math.sqrt(1.0 - a * a)
            n = self._rng.standard_normal(3)
            self._g = [a * g + b * s * float(k) for g, s, k in zip(self._g, self._scale, n, strict=True)]
        if last is None or time_us > last:
            self._t_us = time_us
        m, g = self.mean_enu_m_s, self._g
        return (m[0] + g[0], m[1] + g[1], m[2] + g[2])
