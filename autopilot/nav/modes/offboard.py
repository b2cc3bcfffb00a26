"""OFFBOARD: follow external setpoints (MAVSDK's offboard plugin, ``autopilot --script``).

Entering needs a setpoint younger than ``COM_OF_LOSS_T``; losing them (none newer than that) falls
back to holding in AUTO.LOITER. A position, velocity or acceleration setpoint goes to the position
loop unsmoothed; an attitude setpoint (SET_ATTITUDE_TARGET) bypasses it (:meth:`OffboardMode.attitude`).
While offboard flies, the shared smoother follows the vehicle, so leaving offboard is continuous.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from autopilot.messages import TrajectorySetpoint, VehicleState
from autopilot.nav.modes.base import Mode
from autopilot.nav.trajectory import SmootherLimits
from autopilot.nav.types import FlightMode, OffboardTarget
from autopilot.rotation import Quat

if TYPE_CHECKING:
    from autopilot.nav.navigator import Navigator


class OffboardMode(Mode):
    """Fly the latest external setpoint."""

    def __init__(self, nav: Navigator) -> None:
        super().__init__(nav)
        self.target: OffboardTarget | None = None

    def fresh(self, now_us: int) -> bool:
        """The latest setpoint is younger than ``COM_OF_LOSS_T``."""
        sp = self.target
        return sp is not None and now_us - sp.timestamp_us <= self.nav.params.get("COM_OF_LOSS_T") * 1e6

    def attitude(self, now_us: int, state: VehicleState) -> tuple[Quat, float] | None:
        """The attitude target (q body → ENU, collective thrust fraction) while a fresh one is in
        force, else None."""
        off = self.target
        if off is None or off.q_enu_flu is None or not self.fresh(now_us):
            return None
        self.nav.guidance.follow(state, state.vel_enu_m_s)
        return off.q_enu_flu, off.thrust_norm if off.thrust_norm is not None else 0.0

    def setpoint(
        self, now_us: int, state: VehicleState, dt_s: float, limits: SmootherLimits
    ) -> TrajectorySetpoint | None:
        """The external setpoint; None (holding in AUTO.LOITER) once the setpoints are lost."""
        nav, g = self.nav, self.nav.guidance
        if not self.fresh(now_us):
            nav.events.add("Offboard setpoints lost: holding position")
            g.hold_here(state)
            nav.mode = FlightMode.AUTO_LOITER
            return None
        sp = self.target
        assert sp is not None
        yaw = sp.yaw_rad if sp.yaw_rad is not None else g.hold_yaw
        if sp.yaw_rad is not None:
            g.hold_yaw = sp.yaw_rad
        pos = sp.pos_enu_m
        if pos is None and sp.vel_enu_m_s is None and sp.acc_enu_m_s2 is None:
            pos = g.hold or state.pos_enu_m
        g.follow(state, state.vel_enu_m_s)
        return TrajectorySetpoint(
            now_us,
            pos_enu_m=pos,
            vel_enu_m_s=sp.vel_enu_m_s,
            acc_enu_m_s2=sp.acc_enu_m_s2,
            yaw_rad=yaw,
            yaw_rate_rad_s=sp.yaw_rate_rad_s or 0.0,
        )
