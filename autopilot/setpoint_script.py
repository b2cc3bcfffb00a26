"""A scripted setpoint sequence (``autopilot --script``): offboard position setpoints by simulated time.

The flight core feeds the item in force to the navigator as an offboard setpoint each navigator
period, switching to OFFBOARD and arming at the first item: a way to fly without a ground station
(benchmarks, closed-loop checks).

Script syntax (``--script``): items ``T:E,N,U[,YAW]`` separated by ``;``, where ``T`` is the simulated
time [s] from which the item holds, ``E, N, U`` the position in metres east, north and up of the local
origin, and ``YAW`` the heading in degrees in the ENU convention (0 = nose east, 90 = nose north;
default 90). The vehicle is armed from the first item's time on; before it, it is disarmed.

Example: ``0:0,0,10;20:0,10,10;40:0,10,10,180`` (climb to 10 m, go 10 m north, turn to face west).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import Protocol

from autopilot.messages import TrajectorySetpoint, VehicleState
from autopilot.nav.navigator import Navigator
from autopilot.nav.types import FlightMode, OffboardTarget

log = logging.getLogger("autopilot")


class ScriptError(ValueError):
    """A script that cannot be parsed; the message says which item and why."""


@dataclass(frozen=True, slots=True)
class ScriptItem:
    """One script item.

    Attributes:
        t_s: time from which it holds [s, simulated].
        pos_enu_m: position [m, ENU].
        yaw_rad: heading [rad, ENU].
    """

    t_s: float
    pos_enu_m: tuple[float, float, float]
    yaw_rad: float


def parse_script(text: str) -> tuple[ScriptItem, ...]:
    """Parse ``T:E,N,U[,YAW];…``; times must increase; every number finite."""
    items: list[ScriptItem] = []
    for index, raw in enumerate(part.strip() for part in text.split(";")):
        if not raw:
            continue
        where = f"script item {index + 1} {raw!r}"
        if ":" not in raw:
            raise ScriptError(f"{where}: expected T:E,N,U[,YAW]")
        t_text, rest = raw.split(":", 1)
        try:
            t_s = float(t_text)
            values = [float(v) for v in rest.split(",")]
        except ValueError as exc:
            raise ScriptError(f"{where}: {exc}") from None
        if len(values) not in (3, 4):
            raise ScriptError(f"{where}: expected 3 or 4 numbers after ':'")
        if not all(math.isfinite(v) for v in (t_s, *values)):
            raise ScriptError(f"{where}: numbers must be finite")
        if t_s < 0.0 or (items and t_s <= items[-1].t_s):
            raise ScriptError(f"{where}: times must be >= 0 and increasing")
        yaw_deg = values[3] if len(values) == 4 else 90.0
        items.append(ScriptItem(t_s, (values[0], values[1], values[2]), math.radians(yaw_deg)))
    if not items:
        raise ScriptError("empty script")
    return tuple(items)


class SetpointScript:
    """Setpoints from a parsed script, as a function of simulated time."""

    __slots__ = ("_items",)

    def __init__(self, items: tuple[ScriptItem, ...]) -> None:
        self._items = items

    def armed(self, t_s: float) -> bool:
        """Armed from the first item's time on."""
        return bool(self._items) and t_s >= self._items[0].t_s

    def setpoint(self, t_s: float, timestamp_us: int) -> TrajectorySetpoint | None:
        """The item in force at ``t_s`` (None before the first)."""
        current = None
        for item in self._items:
            if item.t_s <= t_s:
                current = item
            else:
                break
        if current is None:
            return None
        return TrajectorySetpoint(timestamp_us, pos_enu_m=current.pos_enu_m, yaw_rad=current.yaw_rad)


class SetpointSource(Protocol):
    """Setpoints by time since the first sample (``autopilot --script``, in-process schedules)."""

    def armed(self, t_s: float) -> bool:
        """Whether the vehicle is to be armed at ``t_s`` [s]."""

    def setpoint(self, t_s: float, timestamp_us: int) -> TrajectorySetpoint | None:
        """The setpoint in force at ``t_s`` [s] (None: none yet), stamped ``timestamp_us``."""


class ScriptFeeder:
    """Feeds a script to a navigator as offboard setpoints, switching to OFFBOARD and arming at the
    first item; an arming refusal is logged once per reason (the feeder tries again every period, so
    the vehicle arms as soon as its checks pass)."""

    __slots__ = ("_refusal", "script")

    def __init__(self, script: SetpointSource) -> None:
        self.script = script
        self._refusal: str | None = None

    def feed(self, nav: Navigator, t0_us: int | None, now_us: int, state: VehicleState | None) -> None:
        """Feed the item in force at ``now_us`` [µs] (``t0_us``: the timeline's first sample)."""
        if state is None:
            return
        t_s = (now_us - (t0_us if t0_us is not None else now_us)) / 1e6
        sp = self.script.setpoint(t_s, now_us)
        if sp is None or not self.script.armed(t_s):
            return
        nav.offboard_setpoint(
            OffboardTarget(
                now_us, sp.pos_enu_m, sp.vel_enu_m_s, sp.acc_enu_m_s2, sp.yaw_rad, sp.yaw_rate_rad_s
            )
        )
        if nav.mode is not FlightMode.OFFBOARD:
            nav.set_mode(FlightMode.OFFBOARD, now_us, state)
        if not nav.armed:
            outcome = nav.commander.arm(now_us, state)
            refusal = None if outcome.ok else outcome.reason
            if refusal is not None and refusal != self._refusal:
                log.warning("script: %s (trying again every period)", refusal)
            self._refusal = refusal
