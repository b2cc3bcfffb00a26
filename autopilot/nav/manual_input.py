"""Stick input: the latest reading from any ground link, its age, and the stick shaping (pure).

The MAVLink edge (:mod:`autopilot.mavlink.manual`) turns MANUAL_CONTROL and RC_CHANNELS_OVERRIDE
into :class:`ManualInput` readings in one stick space, independent of frames: each stick is a number
in ``[-1, 1]`` (throttle ``[0, 1]``) with the sense a pilot means. The modes (:mod:`~autopilot.nav.
modes.manual`) map them into the seed's frames (body FLU, world ENU).

:class:`ManualControl` keeps the most recent reading whatever its source (the most recent source
wins, as PX4's ``ManualControlSelector`` does when sources share a priority), when it came, and the
counts of accepted and rejected messages. Its clock is the ground link's (the commander's
``link_clock``): a ground station sends in wall time, so in lockstep faster than real time its
40 ms period would be many simulated periods.

Shaping as PX4's ``mathlib`` (``expo``, ``deadzone``, ``expo_deadzone``): ``expo(s, e) = (1 − e) s +
e s³`` softens the centre; a dead zone of width ``dz`` maps ``|s| ≤ dz`` to 0 and rescales the rest
to reach ±1 at full stick.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class ManualInput:
    """One stick reading.

    Attributes:
        timestamp_us: when it was received [µs, the ground link's clock].
        pitch: pitch stick, +1 full forward (nose down, fly forward), −1 full back.
        roll: roll stick, +1 full right (right side down), −1 full left.
        yaw: yaw stick, +1 full right (nose turns clockwise seen from above), −1 full left.
        throttle: throttle stick, 0 down … 0.5 centre … 1 up.
        source: the message it came in (``"MANUAL_CONTROL"`` or ``"RC_CHANNELS_OVERRIDE"``).
        channels_us: the RC channels' pulse widths it corresponds to [µs] (what RC_CHANNELS reports).
    """

    timestamp_us: int
    pitch: float
    roll: float
    yaw: float
    throttle: float
    source: str
    channels_us: tuple[int, ...] = ()


CENTRED = (0.0, 0.0, 0.0, 0.5)
"""Sticks at rest (pitch, roll, yaw, throttle): what a mode flies when no fresh reading is there."""


def expo(value: float, e: float) -> float:
    """PX4's ``math::expo``: ``(1 − e) v + e v³`` with ``v`` clamped to [−1, 1] and ``e`` to [0, 1]."""
    v = min(1.0, max(-1.0, value))
    e = min(1.0, max(0.0, e))
    return (1.0 - e) * v + e * v * v * v


def deadzone(value: float, dz: float) -> float:
    """PX4's ``math::deadzone``: 0 within ``±dz``, the rest rescaled to reach ±1 at ±1 (``dz`` < 1)."""
    v = min(1.0, max(-1.0, value))
    dz = min(0.99, max(0.0, dz))
    if abs(v) <= dz:
        return 0.0
    return (v - math.copysign(dz, v)) / (1.0 - dz)


def expo_deadzone(value: float, e: float, dz: float) -> float:
    """PX4's ``math::expo_deadzone``: the dead zone, then the expo."""
    return expo(deadzone(value, dz), e)


class ManualControl:
    """The latest stick reading and the counters (see the module docstring)."""

    __slots__ = ("accepted", "latest", "rejected")

    def __init__(self) -> None:
        self.latest: ManualInput | None = None
        self.accepted = 0
        self.rejected = 0

    @property
    def ever(self) -> bool:
        """Some stick input was received since boot (what arms the loss failsafe)."""
        return self.latest is not None

    def on_input(self, reading: ManualInput) -> None:
        """A valid reading from any link: the newest wins."""
        self.latest = reading
        self.accepted += 1

    def on_rejected(self) -> None:
        """A malformed or out-of-range message was dropped."""
        self.rejected += 1

    def fresh(self, link_now_us: int, loss_s: float) -> ManualInput | None:
        """The latest reading if it is at most ``loss_s`` old at ``link_now_us`` [µs], else None."""
        r = self.latest
        if r is None or link_now_us - r.timestamp_us > loss_s * 1e6:
            return None
        return r

    def lost(self, link_now_us: int, loss_s: float) -> bool:
        """Input was received once and is now older than ``loss_s`` (``COM_RC_LOSS_T``)."""
        return self.latest is not None and self.fresh(link_now_us, loss_s) is None
