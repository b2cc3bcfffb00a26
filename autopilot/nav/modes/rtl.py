"""AUTO.RTL: climb to ``RTL_RETURN_ALT`` above home (or stay higher), fly home, land there.

Phases (:class:`RtlPhase`): CLIMB straight up until within ``NAV_MC_ALT_RAD`` of the return height;
RETURN at that height until within ``NAV_ACC_RAD`` of home horizontally and slower than
``_ARRIVED_SPEED_M_S``; LAND as AUTO.LAND does, above home.
"""

from __future__ import annotations

import enum
import math
from typing import TYPE_CHECKING

from autopilot.messages import TrajectorySetpoint, VehicleState
from autopilot.nav.modes.base import Mode
from autopilot.nav.modes.land import descend
from autopilot.nav.trajectory import SmootherLimits
from autopilot.nav.types import ACCEPTED, FlightMode, LandedState, Outcome, Result

if TYPE_CHECKING:
    from autopilot.nav.navigator import Navigator

_ARRIVED_SPEED_M_S = 0.3  # horizontal speed below which the vehicle counts as arrived over home


class RtlPhase(enum.Enum):
    """Where a return to launch is."""

    CLIMB = "climb"
    RETURN = "return"
    LAND = "land"


class RtlMode(Mode):
    """Return to launch."""

    def __init__(self, nav: Navigator) -> None:
        super().__init__(nav)
        self.phase = RtlPhase.CLIMB
        self._land_xy: tuple[float, float] | None = None

    def enter(self) -> Outcome:
        """Start a return (from the climb)."""
        nav = self.nav
        if not nav.commander.armed or not nav.commander.in_air:
            return Outcome(Result.TEMPORARILY_REJECTED, "RTL denied: not flying")
        if nav.commander.home is None:
            return Outcome(Result.DENIED, "RTL denied: no home position")
        nav.mode = FlightMode.AUTO_RTL
        self.phase = RtlPhase.CLIMB
        nav.events.add("Returning to launch")
        return ACCEPTED

    def setpoint(
        self, now_us: int, state: VehicleState, dt_s: float, limits: SmootherLimits
    ) -> TrajectorySetpoint:
        """The current phase's setpoint; the phase moves on when its end condition holds."""
        nav, g = self.nav, self.nav.guidance
        home = nav.commander.home
        assert home is not None
        hx, hy, hz = home.pos_enu_m
        return_z = max(state.pos_enu_m[2], hz + nav.params.get("RTL_RETURN_ALT"))
        if self.phase is RtlPhase.CLIMB:
            if g.hold is None or g.hold[2] < return_z:
                x, y, _ = g.position(state)
                g.hold = (x, y, return_z)
            sp = g.smooth(g.hold, g.hold_yaw, dt_s, limits)
            if state.pos_enu_m[2] >= g.hold[2] - nav.params.get("NAV_MC_ALT_RAD"):
                self.phase = RtlPhase.RETURN
                g.hold = (hx, hy, g.hold[2])
            return sp
        if self.phase is RtlPhase.RETURN:
            assert g.hold is not None
            sp = g.smooth(g.hold, g.hold_yaw, dt_s, limits)
            near = math.hypot(state.pos_enu_m[0] - hx, state.pos_enu_m[1] - hy) < nav.params.get(
                "NAV_ACC_RAD"
            )
            slow = math.hypot(state.vel_enu_m_s[0], state.vel_enu_m_s[1]) < _ARRIVED_SPEED_M_S
            if near and slow:
                self.phase = RtlPhase.LAND
                self._land_xy = (hx, hy)
                nav.commander.landed = LandedState.LANDING
                nav.events.add("RTL: landing at home")
            return sp
        return descend(nav, state, dt_s, limits, self._land_xy)
