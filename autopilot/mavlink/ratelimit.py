"""A token bucket on an injected clock, for the STATUSTEXT limits (``safety-and-security.md`` A7)."""

from __future__ import annotations


class TokenBucket:
    """At most ``rate_per_s`` events a second sustained, after a burst of ``burst``.

    Args:
        rate_per_s: refill rate [1/s].
        burst: bucket size (the burst allowed after a quiet spell); starts full.
    """

    __slots__ = ("_burst", "_last_s", "_rate", "_tokens")

    def __init__(self, rate_per_s: float, burst: int) -> None:
        if rate_per_s <= 0.0 or burst < 1:
            raise ValueError(f"need rate_per_s > 0 and burst >= 1: {rate_per_s}, {burst}")
        self._rate = rate_per_s
        self._burst = float(burst)
        self._tokens = float(burst)
        self._last_s: float | None = None

    def allow(self, now_s: float) -> bool:
        """Take one token at ``now_s`` [s, any monotonic clock]; False when the bucket is empty."""
        last = self._last_s
        if last is not None:
            self._tokens = min(self._burst, self._tokens + max(0.0, now_s - last) * self._rate)
        self._last_s = now_s if last is None else max(last, now_s)  # a clock going back refills nothing
        if self._tokens < 1.0:
            return False
        self._tokens -= 1.0
        return True
