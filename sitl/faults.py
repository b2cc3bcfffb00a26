"""Failure injection in the plant: sensor and motor failures where a real one would act.

PX4 SITL users test failsafes with ``MAV_CMD_INJECT_FAILURE`` (MAVSDK's Failure plugin, ``failure gps
off`` in the PX4 shell): the failure acts in the simulated sensor or motor, so the estimator and the
controller meet it as they would a real one. Here the autopilot forwards the command to the plant over
the simulator link (:meth:`Faults.inject`), and ``sitl plant --fault KIND@T`` schedules the same
failures in simulated time (:func:`parse_fault`).

Units (``FAILURE_UNIT``): GPS, baro, mag, accel, gyro, and the motors (instance 1…4 in seed
numbering, 0 all). Types (``FAILURE_TYPE``):

* ``ok`` — clears the unit's failure;
* ``off`` — no output: no HIL_GPS; the group's bits cleared in HIL_SENSOR (the autopilot ignores an
  incomplete group, as PX4 does); a motor stops;
* ``stuck`` — the last good output repeats;
* ``garbage`` — seeded uniform noise in place of the readings;
* ``wrong`` — a plausible but wrong output: GNSS 50 m north, barometer 50 hPa off, accelerometer and
  gyroscope and magnetometer scaled by −1 on x; a motor at half speed;
* ``intermittent`` — ``off`` every other second.

``slow`` and ``delayed`` are not modelled (refused as unsupported by the autopilot).
"""

from __future__ import annotations

import enum
import random
from dataclasses import dataclass, replace

from pymavlink.dialects.v20 import common as mavlink2

from autopilot.mavlink.hil import ACCEL_BITS, BARO_BITS, GYRO_BITS, MAG_BITS, Values
from autopilot.messages import GpsSample


class Unit(enum.IntEnum):
    """Failure units the plant models (MAVLink ``FAILURE_UNIT`` numbers)."""

    GYRO = mavlink2.FAILURE_UNIT_SENSOR_GYRO
    ACCEL = mavlink2.FAILURE_UNIT_SENSOR_ACCEL
    MAG = mavlink2.FAILURE_UNIT_SENSOR_MAG
    BARO = mavlink2.FAILURE_UNIT_SENSOR_BARO
    GPS = mavlink2.FAILURE_UNIT_SENSOR_GPS
    MOTOR = mavlink2.FAILURE_UNIT_SYSTEM_MOTOR


class Kind(enum.IntEnum):
    """Failure types the plant models (MAVLink ``FAILURE_TYPE`` numbers)."""

    OK = mavlink2.FAILURE_TYPE_OK
    OFF = mavlink2.FAILURE_TYPE_OFF
    STUCK = mavlink2.FAILURE_TYPE_STUCK
    GARBAGE = mavlink2.FAILURE_TYPE_GARBAGE
    WRONG = mavlink2.FAILURE_TYPE_WRONG
    INTERMITTENT = mavlink2.FAILURE_TYPE_INTERMITTENT


PLANT_UNITS = frozenset(int(u) for u in Unit)
PLANT_KINDS = frozenset(int(k) for k in Kind)

# HIL_SENSOR wire values: time, accel ×3, gyro ×3, mag ×3, abs pressure, diff pressure, alt, temp, bits, id
_GROUPS = {Unit.ACCEL: (ACCEL_BITS, 1, 4), Unit.GYRO: (GYRO_BITS, 4, 7), Unit.MAG: (MAG_BITS, 7, 10)}
_BARO_SLICE = (10, 14)
_BITS = 14
_WRONG_HPA = 50.0
_WRONG_NORTH_DEG = 50.0 / 111_320.0  # 50 m of latitude


class FaultError(ValueError):
    """A ``--fault`` that cannot be parsed; the message says why."""


@dataclass(frozen=True, slots=True)
class Fault:
    """One failure: ``kind`` of ``unit`` (instance; 0 all) from ``at_us`` [µs of simulated time]."""

    unit: Unit
    kind: Kind
    instance: int = 0
    at_us: int = 0


def parse_fault(text: str) -> Fault:
    """``UNIT[N]_KIND@T``: ``gps_off@30``, ``motor2_off@12.5``, ``baro_ok@60`` (T in simulated seconds).

    Raises:
        FaultError: unknown unit or kind, a bad time, or an instance on a sensor.
    """
    what, sep, when = text.partition("@")
    unit_text, _, kind_text = what.rpartition("_")
    if not sep or not unit_text:
        raise FaultError(f"fault {text!r}: expected UNIT_KIND@SECONDS, e.g. gps_off@30 or motor2_off@12")
    instance = 0
    if unit_text.startswith("motor") and unit_text[5:].isdigit():
        unit_text, instance = "motor", int(unit_text[5:])
        if not 1 <= instance <= 4:
            raise FaultError(f"fault {text!r}: motors are 1 to 4 (seed numbering)")
    try:
        unit = Unit[unit_text.upper()]
    except KeyError:
        names = ", ".join(u.name.lower() for u in Unit)
        raise FaultError(f"fault {text!r}: unknown unit {unit_text!r} (one of {names}; motorN)") from None
    try:
        kind = Kind[kind_text.upper()]
    except KeyError:
        names = ", ".join(k.name.lower() for k in Kind)
        raise FaultError(f"fault {text!r}: unknown kind {kind_text!r} (one of {names})") from None
    try:
        at_s = float(when)
    except ValueError:
        raise FaultError(f"fault {text!r}: {when!r} is not a time in seconds") from None
    if not at_s >= 0.0:
        raise FaultError(f"fault {text!r}: the time must be >= 0")
    return Fault(unit, kind, instance, round(at_s * 1e6))


class Faults:
    """The failures in force in one plant, and the scheduled ones still to come.

    Args:
        scheduled: failures by simulated time (``--fault``).
        seed: seed of the garbage readings.
    """

    def __init__(self, scheduled: tuple[Fault, ...] = (), seed: int = 0) -> None:
        self._pending = sorted(scheduled, key=lambda f: f.at_us)
        self._active: dict[tuple[Unit, int], Kind] = {}
        self._rng = random.Random(seed)
        self._held_sensor: Values | None = None
        self._held_gps: GpsSample | None = None
        self._held_motors = [0.0, 0.0, 0.0, 0.0]
        self.any = False  # a failure is in force (the fast path skips everything otherwise)
        self.injected: list[Fault] = []  # what was applied, in order (the summary reports it)

    def inject(self, unit: int, kind: int, instance: int, at_us: int = 0) -> bool:
        """Apply a failure now (``MAV_CMD_INJECT_FAILURE``); False when the plant does not model it."""
        if unit not in PLANT_UNITS or kind not in PLANT_KINDS:
            return False
        u, k = Unit(unit), Kind(kind)
        key = (u, instance if u is Unit.MOTOR else 0)
        if k is Kind.OK:
            for other in [x for x in self._active if x[0] is u and (key[1] == 0 or x == key)]:
                del self._active[other]
        else:
            self._active[key] = k
        self.any = bool(self._active)
        self.injected.append(Fault(u, k, key[1], at_us))
        return True

    def update(self, time_us: int) -> None:
        """Apply the scheduled failures due at ``time_us`` [µs]."""
        while self._pending and self._pending[0].at_us <= time_us:
            f = self._pending.pop(0)
            self.inject(f.unit, f.kind, f.instance, time_us)

    def _kind(self, unit: Unit, time_us: int, instance: int = 0) -> Kind | None:
        kind = self._active.get((unit, instance)) or (self._active.get((unit, 0)) if instance else None)
        if kind is Kind.INTERMITTENT:
            return Kind.OFF if (time_us // 1_000_000) % 2 == 0 else None
        return kind

    def sensor(self, wire: Values, time_us: int) -> Values:
        """HIL_SENSOR wire values with the sensor failures in force applied."""
        out = list(wire)
        held = self._held_sensor
        for unit, (bits, lo, hi) in ((u, g) for u, g in _GROUPS.items()):
            self._apply(out, held, self._kind(unit, time_us), bits, lo, hi)
        self._apply(out, held, self._kind(Unit.BARO, time_us), BARO_BITS, *_BARO_SLICE, baro=True)
        result = tuple(out)
        if held is None or not any(self._kind(u, time_us) is Kind.STUCK for u in (*_GROUPS, Unit.BARO)):
            self._held_sensor = wire
        return result

    def _apply(
        self,
        out: list[object],
        held: Values | None,
        kind: Kind | None,
        bits: int,
        lo: int,
        hi: int,
        *,
        baro: bool = False,
    ) -> None:
        if kind is None:
            return
        if kind is Kind.OFF:
            out[_BITS] = int(out[_BITS]) & ~bits  # type: ignore[call-overload]
        elif kind is Kind.STUCK and held is not None:
            out[lo:hi] = held[lo:hi]
        elif kind is Kind.GARBAGE:
            out[lo:hi] = [
                self._rng.uniform(900.0, 1100.0) if baro else self._rng.uniform(-50.0, 50.0)
                for _ in range(lo, hi)
            ]
        elif kind is Kind.WRONG:
            if baro:
                out[lo] = float(out[lo]) - _WRONG_HPA  # type: ignore[arg-type]
            else:
                out[lo] = -float(out[lo])  # type: ignore[arg-type]

    def gps(self, fix: GpsSample, time_us: int) -> GpsSample | None:
        """The GNSS fix with the failure in force applied (None: no HIL_GPS this time)."""
        kind = self._kind(Unit.GPS, time_us)
        if kind is None:
            self._held_gps = fix
            return fix
        if kind is Kind.OFF:
            return None
        if kind is Kind.STUCK:
            held = self._held_gps or fix
            return replace(held, timestamp_us=fix.timestamp_us)
        if kind is Kind.WRONG:
            return replace(fix, lat_deg=fix.lat_deg + _WRONG_NORTH_DEG)
        r = self._rng  # garbage
        return replace(
            fix,
            lat_deg=r.uniform(-90.0, 90.0),
            lon_deg=r.uniform(-180.0, 180.0),
            alt_amsl_m=r.uniform(-100.0, 9000.0),
        )

    def motors(
        self, speeds: tuple[float, float, float, float], time_us: int
    ) -> tuple[float, float, float, float]:
        """Rotor speed commands [rad/s] with the motor failures in force applied."""
        out = list(speeds)
        for i in range(4):
            kind = self._kind(Unit.MOTOR, time_us, i + 1)
            if kind in (Kind.OFF, Kind.GARBAGE):
                out[i] = 0.0
            elif kind is Kind.WRONG:
                out[i] *= 0.5
            elif kind is Kind.STUCK:
                out[i] = self._held_motors[i]  # a stuck ESC keeps its last command
            if kind is not Kind.STUCK:
                self._held_motors[i] = speeds[i]
        return (out[0], out[1], out[2], out[3])
