"""Outer loop: position PID with velocity and acceleration feed-forward (seed step 11, eq. 20–22).

    ẍ_c = ẍ_d + K_d (ẋ_d − ẋ) + K_p (x_d − x) + K_i ∫(x_d − x) dt            (eq. 21)

Two practical additions, both inactive for small errors so the law *is* eq. 21 near the setpoint:

* **Speed limit on the position term.** Writing ``K_p e + K_d(ẋ_d − ẋ) = K_d (K_d⁻¹K_p e + ẋ_d − ẋ)``
  shows the position term acts as a velocity request ``K_d⁻¹K_p e``. It is limited to the ``MPC_*_VEL_MAX``
  speeds, so a 50 m error asks for cruise speed rather than for a flip (PX4's P-position → velocity
  cascade has the same effect).
* **Acceleration limits with anti-windup.** The vertical command is limited to
  ``[−MPC_ACC_DOWN_MAX, MPC_ACC_UP_MAX]`` (keeping the specific thrust ``z̈_c + g`` positive for eq. 27),
  and the horizontal command to what the tilt clamp of the selected tilt law lets through,
  ``r (z̈_c + g)`` with ``r = tilt_max`` for eq. (27) and ``tan(tilt_max)`` for the geometric law
  (:func:`~autopilot.control.tilt.horizontal_limit_ratio`, the definition the clamp itself uses). An
  axis whose output is limited does not integrate an error that would push it further into the
  limit (conditional integration), and each integral contribution is bounded.
* **Integration band.** An axis integrates only while its error is within ``PC_I_BAND`` and its
  velocity feed-forward is below 0.2 m/s: the integrator exists to remove the small steady offset of
  an unknown mass or kf (seed step 11); integrating the large error of a step transient, or the drag
  lag of a smoothed cruise, is what makes a PID overshoot when the motion stops.
"""

from __future__ import annotations

import math

from autopilot.control.gains import PositionGains
from autopilot.control.tilt import horizontal_limit_ratio, limit_horizontal, specific_thrust
from autopilot.messages import AccelerationSetpoint, TrajectorySetpoint, VehicleState
from autopilot.rotation import Vec3, wrap_pi

_MOVING_M_S = 0.2  # |velocity feed-forward| above which an axis counts as being moved


class PositionPid:
    """The seed's position PID (eq. 22) with per-axis gains and a z integrator.

    Holds only the integrator state; gains are replaced with :meth:`set_gains`.
    """

    __slots__ = ("_gains", "_int_x", "_int_y", "_int_z", "_xy_ratio")

    def __init__(self, gains: PositionGains) -> None:
        self._gains = gains
        self._xy_ratio = horizontal_limit_ratio(gains.tilt_max_rad, geometric=gains.geometric)
        self._int_x = 0.0
        self._int_y = 0.0
        self._int_z = 0.0

    def set_gains(self, gains: PositionGains) -> None:
        """Use new gains from the next update on (integrator kept, re-bounded)."""
        self._gains = gains
        self._xy_ratio = horizontal_limit_ratio(gains.tilt_max_rad, geometric=gains.geometric)
        self._clamp_integrators()

    def reset(self) -> None:
        """Zero the integrators (on arming, on a mode change that jumps the setpoint)."""
        self._int_x = self._int_y = self._int_z = 0.0

    @property
    def integrator_enu_m_s2(self) -> Vec3:
        """Current integral contribution ``K_i ∫e dt`` [m/s², ENU]."""
        return (self._int_x, self._int_y, self._int_z)

    def _clamp_integrators(self) -> None:
        g = self._gains
        lim_xy, lim_z = g.int_lim_xy_m_s2, g.int_lim_z_m_s2
        self._int_x = min(lim_xy, max(-lim_xy, self._int_x))
        self._int_y = min(lim_xy, max(-lim_xy, self._int_y))
        self._int_z = min(lim_z, max(-lim_z, self._int_z))

    def update(self, sp: TrajectorySetpoint, state: VehicleState, dt_s: float) -> AccelerationSetpoint:
        """One step of eq. (22).

        Args:
            sp: trajectory setpoint (finite; the cascade validates it).
            state: current position and velocity estimate.
            dt_s: time since the previous update [s], used by the integrator.

        Returns:
            The limited commanded acceleration ẍ_c [m/s², ENU] with the setpoint's heading.
        """
        g = self._gains
        kpx, kpy, kpz = g.kp
        kdx, kdy, kdz = g.kd
        x, y, z = state.pos_enu_m
        vx, vy, vz = state.vel_enu_m_s
        vdx, vdy, vdz = sp.vel_enu_m_s if sp.vel_enu_m_s is not None else (0.0, 0.0, 0.0)
        adx, ady, adz = sp.acc_enu_m_s2 if sp.acc_enu_m_s2 is not None else (0.0, 0.0, 0.0)

        if sp.pos_enu_m is not None:
            ex, ey, ez = sp.pos_enu_m[0] - x, sp.pos_enu_m[1] - y, sp.pos_enu_m[2] - z
            px, py, pz = kpx * ex, kpy * ey, kpz * ez
            # Velocity requested by the position term, K_d⁻¹ K_p e, limited to the speed limits.
            if kdx > 0.0 and kdy > 0.0:
                wx, wy = px / kdx, py / kdy
                speed = math.hypot(wx, wy)
                if speed > g.vel_max_xy_m_s:
                    scale = g.vel_max_xy_m_s / speed
                    px, py = kdx * wx * scale, kdy * wy * scale
            if kdz > 0.0:
                wz = min(g.vel_max_up_m_s, max(-g.vel_max_down_m_s, pz / kdz))
                pz = kdz * wz
        else:
            ex = ey = ez = px = py = pz = 0.0

        # eq. (22) with the previous integral contribution
        if sp.xy_open_loop:  # the sticks' tilt (ALTCTL): eq. (22)'s feed-forward term only
            ax, ay = adx, ady
            ex = ey = 0.0  # nothing to integrate horizontally: the integrators keep their value
        else:
            ax = adx + kdx * (vdx - vx) + px + self._int_x
            ay = ady + kdy * (vdy - vy) + py + self._int_y
        az_unsat = adz + kdz * (vdz - vz) + pz + self._int_z

        az = min(g.acc_up_max_m_s2, max(-g.acc_down_max_m_s2, az_unsat))
        saturated_z = az != az_unsat
        # Limit to what the selected law's tilt clamp lets through at this specific thrust, with the
        # ratio, specific thrust and limiting the clamp in tilt.py uses (seed eq. 27 inverted, or its
        # geometric form): saturated_xy, and with it the integrator freeze below, is then set exactly
        # while the applied tilt is clamped. A formula of its own here would leave a band of commands
        # that are clamped but not flagged, in which the integrator winds up.
        ax_unsat, ay_unsat = ax, ay
        ax, ay, saturated_xy = limit_horizontal(ax, ay, specific_thrust(az) * self._xy_ratio)

        if sp.pos_enu_m is not None and dt_s > 0.0:
            kix, kiy, kiz = g.ki
            band = g.int_band_m
            # Conditional integration: a limited axis keeps integrating only errors that pull it out,
            # and an axis that is being moved (velocity feed-forward) does not integrate its tracking
            # lag: the integrator is for the steady offset at a standstill, not for lag in motion.
            moving = _MOVING_M_S
            if abs(ex) <= band and abs(vdx) < moving and not (saturated_xy and ex * ax_unsat > 0.0):
                self._int_x += kix * ex * dt_s
            if abs(ey) <= band and abs(vdy) < moving and not (saturated_xy and ey * ay_unsat > 0.0):
                self._int_y += kiy * ey * dt_s
            if abs(ez) <= band and abs(vdz) < moving and not (saturated_z and ez * az_unsat > 0.0):
                self._int_z += kiz * ez * dt_s
            self._clamp_integrators()

        return AccelerationSetpoint(
            timestamp_us=state.timestamp_us,
            acc_enu_m_s2=(ax, ay, az),
            yaw_rad=wrap_pi(sp.yaw_rad),
            yaw_rate_rad_s=sp.yaw_rate_rad_s,
            saturated_xy=saturated_xy,
            saturated_z=saturated_z,
        )
