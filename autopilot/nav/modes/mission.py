"""AUTO.MISSION: fly the uploaded mission, item by item, through a :class:`MissionRunner`.

The runner (:class:`~autopilot.nav.mission_executor.MissionExecutor`) says what to fly; a landing or
a return item hands over to AUTO.LAND or AUTO.RTL in the same period, and the end of the mission to
holding.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from autopilot.messages import TrajectorySetpoint, VehicleState
from autopilot.nav.modes.base import Mode
from autopilot.nav.trajectory import SmootherLimits
from autopilot.nav.types import FlightMode, MissionGoto, MissionLand, MissionRtl, MissionRunner

if TYPE_CHECKING:
    from autopilot.nav.navigator import Navigator


class MissionMode(Mode):
    """Run the attached mission."""

    def __init__(self, nav: Navigator) -> None:
        super().__init__(nav)
        self.runner: MissionRunner | None = None

    def available(self) -> bool:
        """A mission is attached and loaded."""
        return self.runner is not None and self.runner.has_mission()

    def setpoint(
        self, now_us: int, state: VehicleState, dt_s: float, limits: SmootherLimits
    ) -> TrajectorySetpoint | None:
        """The current item's setpoint; None (holding) once the mission has finished."""
        nav = self.nav
        home = nav.commander.home
        if self.runner is None or home is None:
            return None  # nothing to run: hold
        step = self.runner.target(now_us, state, home)
        if isinstance(step, MissionGoto):
            return nav.guidance.smooth(step.pos_enu_m, step.yaw_rad, dt_s, limits, step.speed_m_s)
        if isinstance(step, MissionLand):
            nav.land(now_us, state)
            return nav.land_mode.setpoint(now_us, state, dt_s, limits)
        if isinstance(step, MissionRtl):
            nav.rtl(now_us, state)
            return nav.rtl_mode.setpoint(now_us, state, dt_s, limits)
        nav.events.add("Mission finished: holding")
        nav.guidance.hold_here(state)
        nav.mode = FlightMode.AUTO_LOITER
        return None
