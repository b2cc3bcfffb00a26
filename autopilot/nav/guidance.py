"""What every flight mode steers with: the setpoint smoother, the hold point and the speed limit.

The smoother (:class:`~autopilot.nav.trajectory.SetpointSmoother`) is shared by all modes so that a
mode change continues the trajectory where the last mode left it; the hold point and heading are
where a holding mode stays (set on entering it, moved by DO_REPOSITION); DO_CHANGE_SPEED replaces the
cruise speed ``MPC_XY_CRUISE`` until reset.
"""

from __future__ import annotations

from dataclasses import replace

from autopilot.messages import TrajectorySetpoint, VehicleState
from autopilot.nav.commander import yaw_of
from autopilot.nav.trajectory import SetpointSmoother, SmootherLimits
from autopilot.params import ParamStore
from autopilot.rotation import Vec3

_ZERO3: Vec3 = (0.0, 0.0, 0.0)


class Guidance:
    """The steering state the modes share (see the module docstring)."""

    __slots__ = ("_params", "hold", "hold_yaw", "smoother", "speed_override")

    def __init__(self, params: ParamStore) -> None:
        self._params = params
        self.smoother: SetpointSmoother | None = None
        self.hold: Vec3 | None = None  # the point a holding mode stays at [m, ENU]
        self.hold_yaw = 0.0  # its heading [rad, ENU]
        self.speed_override: float | None = None  # DO_CHANGE_SPEED [m/s] (None: MPC_XY_CRUISE)

    def limits(self) -> SmootherLimits:
        """The smoother's limits from the parameters, with the commanded speed."""
        limits = SmootherLimits.from_params(self._params)
        if self.speed_override is not None:
            limits = replace(limits, vel_xy_m_s=self.speed_override)
        return limits

    def position(self, state: VehicleState) -> Vec3:
        """Where the trajectory is: the smoother's position, else the vehicle's [m, ENU]."""
        sm = self.smoother
        return sm.pos_enu_m if sm is not None else state.pos_enu_m

    def hold_here(self, state: VehicleState) -> None:
        """Hold where the trajectory is, with the vehicle's heading."""
        self.hold = self.position(state)
        self.hold_yaw = yaw_of(state)

    def start(self, state: VehicleState) -> None:
        """A fresh smoother at the vehicle, at rest (arming), and hold there."""
        self.smoother = SetpointSmoother(self.limits())
        self.smoother.reset(state.pos_enu_m, _ZERO3, yaw_of(state))
        self.hold_here(state)

    def follow(self, state: VehicleState, vel_enu_m_s: Vec3) -> None:
        """Put the smoother on the vehicle (while something else flies it, so that leaving is smooth)."""
        sm = self.smoother
        if sm is not None:
            sm.reset(state.pos_enu_m, vel_enu_m_s, yaw_of(state))

    def smooth(
        self,
        target: Vec3,
        yaw: float,
        dt_s: float,
        limits: SmootherLimits,
        vel_limit_xy: float | None = None,
    ) -> TrajectorySetpoint:
        """One smoother step towards ``target`` [m, ENU] and ``yaw`` [rad] over ``dt_s`` [s]."""
        sm = self.smoother
        if sm is None:
            sm = self.smoother = SetpointSmoother(limits)
            sm.reset(target, _ZERO3, yaw)
        sm.limits = limits
        return sm.update(target, yaw, dt_s, vel_limit_xy_m_s=vel_limit_xy)

    def steer(self, vel_enu_m_s: Vec3, yaw: float, dt_s: float, limits: SmootherLimits) -> TrajectorySetpoint:
        """One smoother step towards a velocity [m/s, ENU] and ``yaw`` [rad], with the ramp's own
        position (the stick modes; see :meth:`SetpointSmoother.update_velocity`)."""
        sm = self.smoother
        if sm is None:  # (armed, a smoother exists: this is for a navigator driven without arming)
            sm = self.smoother = SetpointSmoother(limits)
            sm.reset(self.hold if self.hold is not None else _ZERO3, _ZERO3, yaw)
        sm.limits = limits
        return sm.update_velocity(
            vel_enu_m_s, yaw, dt_s, vel_limit_xy_m_s=limits.vel_xy_m_s, with_position=True
        )
