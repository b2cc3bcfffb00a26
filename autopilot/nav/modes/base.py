"""The interface of a flight mode and what it may reach of the navigator."""

from __future__ import annotations

from typing import TYPE_CHECKING

from autopilot.messages import TrajectorySetpoint, VehicleState
from autopilot.nav.trajectory import SmootherLimits

if TYPE_CHECKING:  # the navigator holds the modes; they reach back through it
    from autopilot.nav.navigator import Navigator


class Mode:
    """One flight mode of ``nav``."""

    def __init__(self, nav: Navigator) -> None:
        self.nav = nav

    def setpoint(
        self, now_us: int, state: VehicleState, dt_s: float, limits: SmootherLimits
    ) -> TrajectorySetpoint | None:
        """This period's setpoint, or None when the mode ended and the vehicle now holds.

        Args:
            now_us: time [µs].
            state: the estimate.
            dt_s: time since the previous position-loop period [s].
            limits: the smoother's limits of this period.
        """
        raise NotImplementedError  # pragma: no cover - interface
