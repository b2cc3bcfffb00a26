"""Faults of the simulator link itself: lost, duplicated and late sensor datagrams, non-finite fields.

The failures of :mod:`sitl.faults` act in a sensor or a motor; these act on the wire between plant
and autopilot, to test how the autopilot's simulator link copes with a bad transport
(``safety-and-security.md`` E3, E4). Scheduled in simulated time with the same ``--fault`` option,
as ``link_KIND@T``:

* ``link_loss`` — 1 % of the sensor datagrams are not sent (seeded). In lockstep the plant sends a
  step's datagram again when its answer does not come (:attr:`PlantConfig.resend_s
  <sitl.plant_config.PlantConfig.resend_s>`), as a lossy link's sender would;
* ``link_duplicate`` — every sensor datagram is sent twice;
* ``link_late`` — every 10th step, the previous step's datagram follows the current one (a frame that
  arrives late: the sensor time goes backwards);
* ``link_nan`` — non-finite readings: NaN in the accelerometer of every 10th HIL_SENSOR and +Inf in the
  gyroscope of every 10th (five steps later), NaN in every magnetometer reading and −Inf in every
  barometer reading;
* ``link_ok`` — clears them all.

A field that is missing altogether (a group's ``fields_updated`` bits cleared) is the ``off`` failure
of :mod:`sitl.faults` (``mag_off@T``).
"""

from __future__ import annotations

import enum
import math
import random
from dataclasses import dataclass

from autopilot.mavlink.hil import Values

LOSS_FRACTION = 0.01
LATE_EVERY = 10
NAN_EVERY = 10


class LinkKind(enum.Enum):
    """What a link fault does (see the module docstring)."""

    OK = "ok"
    LOSS = "loss"
    DUPLICATE = "duplicate"
    LATE = "late"
    NAN = "nan"


@dataclass(frozen=True, slots=True)
class LinkFault:
    """One link fault from ``at_us`` [µs of simulated time]."""

    kind: LinkKind
    at_us: int = 0


def is_link_fault(text: str) -> bool:
    """Whether a ``--fault`` text names a link fault (``link_…``)."""
    return text.startswith("link_")


def parse_link_fault(text: str) -> LinkFault:
    """``link_KIND@T`` (T in simulated seconds).

    Raises:
        ValueError: unknown kind or a bad time; the message says which.
    """
    what, sep, when = text.partition("@")
    kinds = ", ".join(f"link_{k.value}" for k in LinkKind)
    try:
        kind = LinkKind(what.removeprefix("link_"))
    except ValueError:
        raise ValueError(f"fault {text!r}: unknown link fault (one of {kinds})") from None
    try:
        at_s = float(when) if sep else math.nan
    except ValueError:
        at_s = math.nan
    if not at_s >= 0.0:
        raise ValueError(f"fault {text!r}: expected {what}@SECONDS with SECONDS >= 0")
    return LinkFault(kind, round(at_s * 1e6))


class LinkFaults:
    """The link faults in force in one plant, and the scheduled ones.

    Args:
        scheduled: link faults by simulated time.
        seed: seed of the losses.
    """

    def __init__(self, scheduled: tuple[LinkFault, ...] = (), seed: int = 0) -> None:
        self._pending = sorted(scheduled, key=lambda f: f.at_us)
        self._active: set[LinkKind] = set()
        self._rng = random.Random(seed ^ 0x5EED)
        self._previous: bytes | None = None
        self._steps = 0
        self.any = False  # a link fault is in force (the fast path skips everything otherwise)
        self.counts = {k.value: 0 for k in LinkKind if k is not LinkKind.OK}  # datagrams affected

    def update(self, time_us: int) -> None:
        """Apply the link faults due at ``time_us`` [µs]."""
        while self._pending and self._pending[0].at_us <= time_us:
            kind = self._pending.pop(0).kind
            if kind is LinkKind.OK:
                self._active.clear()
            else:
                self._active.add(kind)
            self.any = bool(self._active) or self._previous is not None

    def sensor_values(self, wire: Values) -> Values:
        """HIL_SENSOR wire values with ``link_nan`` applied (time, accel ×3, gyro ×3, mag ×3, baro …)."""
        self._steps += 1
        if LinkKind.NAN not in self._active:
            return wire
        out = list(wire)
        if self._steps % NAN_EVERY == 0:
            out[1] = math.nan
        if self._steps % NAN_EVERY == NAN_EVERY // 2:
            out[4] = math.inf
        out[7:10] = [math.nan] * 3
        out[10] = -math.inf
        self.counts["nan"] += 1
        return tuple(out)

    def datagrams(self, data: bytes) -> list[bytes]:
        """The datagrams that go on the wire for one step's sensor datagram ``data``."""
        active, previous = self._active, self._previous
        self._previous = data if LinkKind.LATE in active else None
        self.any = bool(active) or self._previous is not None
        if LinkKind.LOSS in active and self._rng.random() < LOSS_FRACTION:
            self.counts["loss"] += 1
            return []
        out = [data]
        if LinkKind.DUPLICATE in active:
            self.counts["duplicate"] += 1
            out.append(data)
        if LinkKind.LATE in active and previous is not None and self._steps % LATE_EVERY == 0:
            self.counts["late"] += 1
            out.append(previous)
        return out
