"""AUTO.LAND: descend where the landing was commanded until the commander sees the touchdown.

The descent runs at ``MPC_Z_V_AUTO_DN``, then at ``MPC_LAND_SPEED`` in the last ``SLOW_ALT_M`` above
home; it aims far below home, so the descent rate, not the target, ends it: the land detector does
(and the commander disarms, PX4's ``COM_DISARM_LAND``).
"""

from __future__ import annotations

from dataclasses import replace
from typing import TYPE_CHECKING

from autopilot.messages import TrajectorySetpoint, VehicleState
from autopilot.nav.modes.base import Mode
from autopilot.nav.trajectory import SmootherLimits
from autopilot.nav.types import ACCEPTED, FlightMode, LandedState, Outcome, Result

if TYPE_CHECKING:
    from autopilot.nav.navigator import Navigator

SLOW_ALT_M = 3.0  # below this height above home the descent slows to MPC_LAND_SPEED
_LAND_BELOW_M = 100.0  # the descent aims this far below home


def descend(
    nav: Navigator, state: VehicleState, dt_s: float, limits: SmootherLimits, xy: tuple[float, float] | None
) -> TrajectorySetpoint:
    """The landing descent above ``xy`` [m, ENU] (None: where the vehicle is)."""
    x, y = xy if xy is not None else state.pos_enu_m[:2]
    home_z = nav.commander.home_z()
    height = state.pos_enu_m[2] - home_z
    down = limits.vel_down_m_s if height > SLOW_ALT_M else nav.params.get("MPC_LAND_SPEED")
    target = (x, y, home_z - _LAND_BELOW_M)
    return nav.guidance.smooth(target, nav.guidance.hold_yaw, dt_s, replace(limits, vel_down_m_s=down))


class LandMode(Mode):
    """Land where the landing began."""

    def __init__(self, nav: Navigator) -> None:
        super().__init__(nav)
        self.xy: tuple[float, float] | None = None  # where to land [m, ENU]

    def enter(self, state: VehicleState | None) -> Outcome:
        """Start landing below the trajectory's position."""
        nav = self.nav
        if not nav.commander.armed or not nav.commander.in_air:
            return Outcome(Result.TEMPORARILY_REJECTED, "Land denied: not flying")
        sm = nav.guidance.smoother
        pos = sm.pos_enu_m if sm is not None else (state.pos_enu_m if state is not None else (0.0, 0.0, 0.0))
        self.xy = (pos[0], pos[1])
        nav.mode = FlightMode.AUTO_LAND
        nav.commander.landed = LandedState.LANDING
        nav.events.add("Landing")
        return ACCEPTED

    def setpoint(
        self, now_us: int, state: VehicleState, dt_s: float, limits: SmootherLimits
    ) -> TrajectorySetpoint:
        """The descent."""
        return descend(self.nav, state, dt_s, limits, self.xy)
