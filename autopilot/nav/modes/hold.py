"""POSCTL and AUTO.LOITER: hold a point (without an RC link PX4's POSCTL is a position hold too).

The point is where the mode was entered (the trajectory's position then); DO_REPOSITION moves it.
"""

from __future__ import annotations

from autopilot.messages import TrajectorySetpoint, VehicleState
from autopilot.nav.modes.base import Mode
from autopilot.nav.trajectory import SmootherLimits


class HoldMode(Mode):
    """Fly to the hold point and stay there."""

    def setpoint(
        self, now_us: int, state: VehicleState, dt_s: float, limits: SmootherLimits
    ) -> TrajectorySetpoint:
        """The smoothed way to the hold point (held here if there is none yet)."""
        g = self.nav.guidance
        if g.hold is None:
            g.hold_here(state)
        assert g.hold is not None
        return g.smooth(g.hold, g.hold_yaw, dt_s, limits)
