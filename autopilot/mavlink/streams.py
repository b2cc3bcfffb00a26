"""The telemetry streams of one link: which message is due when (PX4 has per-link rates).

Rates start at :data:`~autopilot.mavlink.telemetry.DEFAULT_STREAMS_HZ`; SET_MESSAGE_INTERVAL changes
one (:meth:`StreamSchedule.set_interval`). Times are the link's wall clock: ground software counts
rates in wall time, even when the simulation runs faster or slower than real time.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(slots=True)
class _Stream:
    interval_us: int
    next_us: int = 0


_STAGGER_US = 7_919  # first due times spread, so streams of equal rate do not all fall in one poll


class StreamSchedule:
    """Interval and next due time of each stream of a link.

    Args:
        defaults_hz: every message the vehicle can stream → its default rate [Hz].
        rates_hz: the rates to start with (None: the defaults; 0 or missing: off).
    """

    __slots__ = ("_defaults", "_streams")

    def __init__(self, defaults_hz: dict[int, float], rates_hz: dict[int, float] | None = None) -> None:
        self._defaults = {mid: round(1e6 / hz) if hz > 0 else 1_000_000 for mid, hz in defaults_hz.items()}
        start = {
            mid: round(1e6 / hz)
            for mid, hz in (defaults_hz if rates_hz is None else rates_hz).items()
            if hz > 0
        }
        self._streams = {mid: _Stream(us, i * _STAGGER_US) for i, (mid, us) in enumerate(start.items())}

    def streamable(self, msg_id: int) -> bool:
        """The vehicle can stream ``msg_id`` (at its default rate or another)."""
        return msg_id in self._defaults

    def interval_us(self, msg_id: int) -> int | None:
        """The stream's interval [µs], None when it is off."""
        stream = self._streams.get(msg_id)
        return None if stream is None else stream.interval_us

    def set_interval(self, msg_id: int, interval_us: float, now_us: int) -> None:
        """SET_MESSAGE_INTERVAL's interval: 0 the default, < 0 off, else that many µs (the caller has
        refused rates above 1 kHz); the stream is due at once."""
        if interval_us == 0.0:
            us = self._defaults[msg_id]
        elif interval_us < 0.0:
            us = 0
        else:
            us = round(interval_us)
        if us == 0:
            self._streams.pop(msg_id, None)
        else:
            self._streams[msg_id] = _Stream(us, now_us)

    def due(self, now_us: int) -> list[int]:
        """The streams due at ``now_us`` [µs], each moved to its next time (a clock jump of more than
        two intervals back makes a stream due at once rather than silent until the clock catches up)."""
        out = []
        for mid, stream in self._streams.items():
            if now_us < stream.next_us and now_us + 2 * stream.interval_us > stream.next_us:
                continue
            stream.next_us = max(stream.next_us + stream.interval_us, now_us)
            out.append(mid)
        return out
