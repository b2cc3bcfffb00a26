"""AUTO.TAKEOFF: climb to ``MIS_TAKEOFF_ALT`` above home (or the commanded height), then hold.

The climb ends, and AUTO.LOITER begins, once the vehicle is within ``NAV_MC_ALT_RAD`` of the takeoff
height and the trajectory has arrived there.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from autopilot.messages import TrajectorySetpoint, VehicleState
from autopilot.nav.commander import yaw_of
from autopilot.nav.modes.base import Mode
from autopilot.nav.trajectory import SmootherLimits
from autopilot.nav.types import ACCEPTED, FlightMode, LandedState, Outcome, Result

if TYPE_CHECKING:
    from autopilot.nav.navigator import Navigator

_ARRIVED_M = 0.05  # the trajectory is at the takeoff point within this distance


class TakeoffMode(Mode):
    """Climb straight up from where the takeoff was commanded."""

    def __init__(self, nav: Navigator) -> None:
        super().__init__(nav)
        self.target_z: float | None = None  # takeoff height [m, ENU]

    def enter(self, state: VehicleState | None, altitude_above_home_m: float | None) -> Outcome:
        """Start a takeoff to ``altitude_above_home_m`` (None or NaN: ``MIS_TAKEOFF_ALT``)."""
        nav = self.nav
        commander = nav.commander
        if not commander.armed:
            return Outcome(Result.TEMPORARILY_REJECTED, "Takeoff denied: arm first")
        if state is None or commander.home is None:
            return Outcome(Result.TEMPORARILY_REJECTED, "Takeoff denied: no position estimate")
        alt = altitude_above_home_m
        if alt is None or not math.isfinite(alt):
            alt = nav.params.get("MIS_TAKEOFF_ALT")
        if not 0.5 <= alt <= 1000.0:
            return Outcome(Result.DENIED, f"Takeoff denied: altitude {alt:g} m out of range")
        self.target_z = commander.home.pos_enu_m[2] + alt
        x, y, _ = nav.guidance.position(state)
        nav.guidance.hold = (x, y, self.target_z)
        nav.guidance.hold_yaw = yaw_of(state)
        nav.mode = FlightMode.AUTO_TAKEOFF
        commander.landed = LandedState.TAKEOFF
        nav.events.add(f"Takeoff to {alt:.1f} m")
        return ACCEPTED

    def progress(self) -> int:
        """Climb progress in percent (for COMMAND_ACK IN_PROGRESS)."""
        home, sm = self.nav.commander.home, self.nav.guidance.smoother
        if self.target_z is None or home is None or sm is None:
            return 0
        climb = self.target_z - home.pos_enu_m[2]
        done = sm.pos_enu_m[2] - home.pos_enu_m[2]
        return max(0, min(99, round(100.0 * done / climb))) if climb > 0 else 0

    def setpoint(
        self, now_us: int, state: VehicleState, dt_s: float, limits: SmootherLimits
    ) -> TrajectorySetpoint:
        """The climb; on arrival the mode hands over to AUTO.LOITER (from the next period)."""
        nav = self.nav
        hold = nav.guidance.hold
        assert hold is not None
        sp = nav.guidance.smooth(hold, nav.guidance.hold_yaw, dt_s, limits)
        if abs(state.pos_enu_m[2] - hold[2]) < nav.params.get("NAV_MC_ALT_RAD") and (
            math.dist(sp.pos_enu_m or hold, hold) < _ARRIVED_M
        ):
            nav.mode = FlightMode.AUTO_LOITER
            nav.commander.landed = LandedState.IN_AIR
            nav.events.add("Takeoff complete: holding")
        return sp
