"""Jerk-limited setpoint smoother: turns a position (or velocity) target into a smooth trajectory.

A navigator that jumps its target 100 m away must not hand the position PID a 100 m step: the PID
would saturate, tilt to the limit and overshoot. This module sits between the two and emits, every
position-loop period, a :class:`~autopilot.messages.TrajectorySetpoint` whose position, velocity and
acceleration feed-forward follow a trajectory that respects speed, acceleration and jerk limits and
arrives at the target with zero velocity and acceleration, without overshoot.

The idea is PX4's jerk-limited auto-mode trajectory (``PositionSmoothing`` / ``VelocitySmoothing`` in
``flight_mode_manager``): a time-optimal-ish "S-curve" with piecewise-constant jerk. The code here is
our own and works differently in its details:

**One axis** (:mod:`~autopilot.nav.jerk_axis`): a closed-form velocity law and stop distance; each
period the axis accelerates, cruises or brakes, advanced exactly along piecewise-cubic segments, so
the speed, acceleration and jerk limits hold to rounding and the braking ends on the target.
**Horizontal** motion (:mod:`~autopilot.nav.track_frame`) runs in an along-track / cross-track frame
anchored on the direction to the target, the two axes sharing the horizontal vector limits.
**Vertical** motion is an independent axis with the climb and descent speeds as its two velocity
limits. **Yaw** turns the short way, wrapped to (−π, π], at most ``MPC_YAWRAUTO_MAX``.

**Velocity targets** (:meth:`SetpointSmoother.update_velocity`) use the velocity law alone, along and
across the direction of the required velocity change, with the same sharing of the limits.

Everything is plain floats (no numpy: the overhead of small arrays would dominate), deterministic and
clock-free: time enters only as ``dt_s``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from autopilot.messages import TrajectorySetpoint
from autopilot.nav.jerk_axis import advance_profile, axis_position_step, velocity_profile
from autopilot.nav.track_frame import CROSS_EPS, TrackFrame, share
from autopilot.params import ParamStore
from autopilot.rotation import Vec3, wrap_pi

_sqrt = math.sqrt

# Below this distance to the target [m], at rest, the position snaps onto the target exactly.
_SNAP_M = 1e-6


def _positive(name: str, value: float) -> None:
    if not (math.isfinite(value) and value > 0.0):
        raise ValueError(f"{name} must be finite and > 0, got {value!r}")


@dataclass(frozen=True, slots=True)
class SmootherLimits:
    """Limits of the smoothed trajectory (SI units).

    Attributes:
        vel_xy_m_s: horizontal speed, a vector norm [m/s] (``MPC_XY_CRUISE``).
        vel_up_m_s: climb speed [m/s] (``MPC_Z_V_AUTO_UP``).
        vel_down_m_s: descent speed, positive [m/s] (``MPC_Z_V_AUTO_DN``).
        acc_xy_m_s2: horizontal acceleration, a vector norm [m/s²] (``MPC_ACC_HOR``).
        acc_z_m_s2: vertical acceleration, either sign [m/s²] (``MPC_ACC_VERT``).
        jerk_m_s3: jerk, horizontal vector norm and vertical [m/s³] (``MPC_JERK_AUTO``).
        yaw_rate_rad_s: yaw rate [rad/s] (``MPC_YAWRAUTO_MAX``).
    """

    vel_xy_m_s: float
    vel_up_m_s: float
    vel_down_m_s: float
    acc_xy_m_s2: float
    acc_z_m_s2: float
    jerk_m_s3: float
    yaw_rate_rad_s: float

    def __post_init__(self) -> None:
        for name in self.__slots__:
            _positive(name, getattr(self, name))

    @classmethod
    def from_params(cls, params: ParamStore) -> SmootherLimits:
        """Read ``MPC_XY_CRUISE``, ``MPC_Z_V_AUTO_UP/DN``, ``MPC_ACC_HOR/VERT``, ``MPC_JERK_AUTO`` and
        ``MPC_YAWRAUTO_MAX`` (deg/s, converted to rad/s)."""
        return cls(
            vel_xy_m_s=params.get("MPC_XY_CRUISE"),
            vel_up_m_s=params.get("MPC_Z_V_AUTO_UP"),
            vel_down_m_s=params.get("MPC_Z_V_AUTO_DN"),
            acc_xy_m_s2=params.get("MPC_ACC_HOR"),
            acc_z_m_s2=params.get("MPC_ACC_VERT"),
            jerk_m_s3=params.get("MPC_JERK_AUTO"),
            yaw_rate_rad_s=math.radians(params.get("MPC_YAWRAUTO_MAX")),
        )


def _finite3(v: Vec3) -> bool:
    s = v[0] + v[1] + v[2]
    return s - s == 0.0  # NaN for any NaN or ±Inf component


class SetpointSmoother(TrackFrame):
    """Jerk-limited trajectory towards a moving target (see the module docstring for the method).

    Call :meth:`reset` with the vehicle's state first (and again whenever control is handed over,
    e.g. on a mode change), then :meth:`update` (position target) or :meth:`update_velocity`
    (velocity target) once per position-loop period.
    """

    __slots__ = ("_a", "_limits", "_p", "_ready", "_target_xy", "_v", "_yaw")

    def __init__(self, limits: SmootherLimits) -> None:
        self._limits = limits
        self._p: list[float] = [0.0, 0.0, 0.0]
        self._v: list[float] = [0.0, 0.0, 0.0]
        self._a: list[float] = [0.0, 0.0, 0.0]
        self._yaw = 0.0
        self._u = (1.0, 0.0)  # horizontal frame: along-track unit vector (cross-track is u turned +90°)
        self._cross_share = 0.0  # fraction of the horizontal limits given to the cross-track axis
        self._target_xy = (math.nan, math.nan)  # horizontal target of the previous update
        self._ready = False

    @property
    def limits(self) -> SmootherLimits:
        """The limits in use."""
        return self._limits

    @limits.setter
    def limits(self, limits: SmootherLimits) -> None:
        """Use new limits from the next update on (e.g. after a PARAM_SET); the state is kept."""
        self._limits = limits

    @property
    def pos_enu_m(self) -> Vec3:
        """Position of the smoothed trajectory [m, ENU]."""
        return (self._p[0], self._p[1], self._p[2])

    @property
    def vel_enu_m_s(self) -> Vec3:
        """Velocity of the smoothed trajectory [m/s, ENU]."""
        return (self._v[0], self._v[1], self._v[2])

    @property
    def acc_enu_m_s2(self) -> Vec3:
        """Acceleration of the smoothed trajectory [m/s², ENU]."""
        return (self._a[0], self._a[1], self._a[2])

    @property
    def yaw_rad(self) -> float:
        """Yaw of the smoothed trajectory [rad], in (−π, π]."""
        return self._yaw

    @property
    def at_rest(self) -> bool:
        """True when the trajectory has zero velocity and acceleration (it arrived, or never left)."""
        v, a = self._v, self._a
        return v[0] == v[1] == v[2] == 0.0 and a[0] == a[1] == a[2] == 0.0

    def reset(
        self,
        pos_enu_m: Vec3,
        vel_enu_m_s: Vec3 = (0.0, 0.0, 0.0),
        yaw_rad: float = 0.0,
        acc_enu_m_s2: Vec3 = (0.0, 0.0, 0.0),
    ) -> None:
        """Start the trajectory from a state, normally the vehicle's current estimate.

        A velocity or acceleration beyond the limits is accepted and brought within them with the
        acceleration and jerk limits (the bounds hold from then on).

        Args:
            pos_enu_m: position [m, ENU].
            vel_enu_m_s: velocity [m/s, ENU].
            yaw_rad: heading [rad] (ENU: 0 = nose east).
            acc_enu_m_s2: acceleration [m/s², ENU]; clipped to the acceleration limits.

        Raises:
            ValueError: a non-finite value.
        """
        if not (
            _finite3(pos_enu_m)
            and _finite3(vel_enu_m_s)
            and _finite3(acc_enu_m_s2)
            and math.isfinite(yaw_rad)
        ):
            raise ValueError("SetpointSmoother.reset: state must be finite")
        lim = self._limits
        ax, ay, az = acc_enu_m_s2
        a_xy = math.hypot(ax, ay)
        if a_xy > lim.acc_xy_m_s2:
            ax, ay = ax * lim.acc_xy_m_s2 / a_xy, ay * lim.acc_xy_m_s2 / a_xy
        az = min(lim.acc_z_m_s2, max(-lim.acc_z_m_s2, az))
        self._p = [float(c) for c in pos_enu_m]
        self._v = [float(c) for c in vel_enu_m_s]
        self._a = [float(ax), float(ay), float(az)]
        self._yaw = wrap_pi(yaw_rad)
        # start in the frame of the horizontal velocity, so a pure along-track state has no cross part
        speed = math.hypot(self._v[0], self._v[1])
        self._u = (self._v[0] / speed, self._v[1] / speed) if speed > 0.0 else (1.0, 0.0)
        self._cross_share = 0.0
        self._target_xy = (math.nan, math.nan)
        self._ready = True

    def _check(self, dt_s: float, vel_limit_xy_m_s: float | None) -> float:
        if not self._ready:
            raise RuntimeError("SetpointSmoother: call reset() with the vehicle state first")
        _positive("dt_s", dt_s)
        if vel_limit_xy_m_s is None:
            return self._limits.vel_xy_m_s
        _positive("vel_limit_xy_m_s", vel_limit_xy_m_s)
        return vel_limit_xy_m_s

    def _yaw_step(self, target_yaw_rad: float, dt: float) -> float:
        """Rate-limited yaw, the short way; returns the yaw rate of this period [rad/s]."""
        err = wrap_pi(target_yaw_rad - self._yaw)
        max_step = self._limits.yaw_rate_rad_s * dt
        step = max_step if err > max_step else -max_step if err < -max_step else err
        self._yaw = wrap_pi(self._yaw + step)
        return step / dt

    def _setpoint(self, timestamp_us: int, yaw_rate: float, *, with_position: bool) -> TrajectorySetpoint:
        p, v, a = self._p, self._v, self._a
        return TrajectorySetpoint(
            timestamp_us=timestamp_us,
            pos_enu_m=(p[0], p[1], p[2]) if with_position else None,
            vel_enu_m_s=(v[0], v[1], v[2]),
            acc_enu_m_s2=(a[0], a[1], a[2]),
            yaw_rad=self._yaw,
            yaw_rate_rad_s=yaw_rate,
        )

    def update(
        self,
        target_pos_enu_m: Vec3,
        target_yaw_rad: float,
        dt_s: float,
        *,
        vel_limit_xy_m_s: float | None = None,
        timestamp_us: int = 0,
    ) -> TrajectorySetpoint:
        """Advance the trajectory by ``dt_s`` towards a position target and return its setpoint.

        Args:
            target_pos_enu_m: where to go [m, ENU]; may change at any time.
            target_yaw_rad: heading to turn to [rad].
            dt_s: time since the previous update [s] (normally ``1 / LOOP_POS_HZ``).
            vel_limit_xy_m_s: horizontal speed limit for this update [m/s] instead of
                ``limits.vel_xy_m_s`` (e.g. a mission item's speed). Lowering it below the current
                speed decelerates within the acceleration and jerk limits.
            timestamp_us: stamp of the returned setpoint [µs].

        Returns:
            Position, velocity and acceleration feed-forward, yaw and yaw-rate feed-forward.

        Raises:
            ValueError: a non-finite target, a non-positive or non-finite ``dt_s`` or speed limit
                (the state is left unchanged).
            RuntimeError: :meth:`reset` was never called.
        """
        if not (_finite3(target_pos_enu_m) and math.isfinite(target_yaw_rad)):
            raise ValueError(f"non-finite target {target_pos_enu_m}, yaw {target_yaw_rad}")
        vel_max = self._check(dt_s, vel_limit_xy_m_s)
        lim = self._limits
        p, v, a = self._p, self._v, self._a
        tx, ty, tz = target_pos_enu_m

        # --- horizontal: along the line to the target (+ cross-track while turning) -------------------
        dx, dy = tx - p[0], ty - p[1]
        e = math.hypot(dx, dy)
        ux, uy = self._u
        if e > 1e-12:
            changed = tx != self._target_xy[0] or ty != self._target_xy[1]
            resting = v[0] == 0.0 and v[1] == 0.0 and a[0] == 0.0 and a[1] == 0.0
            if changed or (resting and (dx != e * ux or dy != e * uy)):
                self._anchor(dx / e, dy / e, vel_max, e)
                ux, uy = self._u
        self._target_xy = (tx, ty)
        v_al, a_al = v[0] * ux + v[1] * uy, a[0] * ux + a[1] * uy
        v_cr, a_cr = v[1] * ux - v[0] * uy, a[1] * ux - a[0] * uy
        e_al, e_cr = dx * ux + dy * uy, dy * ux - dx * uy
        acc, jerk = lim.acc_xy_m_s2, lim.jerk_m_s3
        if abs(v_cr) < CROSS_EPS and abs(a_cr) < CROSS_EPS and abs(e_cr) < _SNAP_M:
            s, c = 0.0, 1.0
            cross = (0.0, 0.0, 0.0)  # on the line: no cross-track motion (rounding noise dropped)
        else:
            s = self._split(e_al, v_al, a_al, v_cr, a_cr, vel_max)
            c = _sqrt(max(0.0, 1.0 - s * s))
            if s > 0.0:
                vs = vel_max * s
                cross = axis_position_step(e_cr, v_cr, a_cr, vs, vs, acc * s, jerk * s, dt_s)
            else:
                cross = (0.0, v_cr, a_cr)
        self._cross_share = s
        if c > 0.0 and (e_al != 0.0 or v_al != 0.0 or a_al != 0.0):
            vc = vel_max * c
            along = axis_position_step(e_al, v_al, a_al, vc, vc, acc * c, jerk * c, dt_s)
        else:  # no share (the along-track state is at rest then)
            along = (dt_s * (v_al + 0.5 * a_al * dt_s), v_al + a_al * dt_s, a_al)
        self._advance_xy(along, cross, ux, uy)
        if (
            v[0] == 0.0
            and v[1] == 0.0
            and a[0] == 0.0
            and a[1] == 0.0
            and abs(tx - p[0]) < _SNAP_M
            and abs(ty - p[1]) < _SNAP_M
        ):
            p[0], p[1] = tx, ty

        # --- vertical: its own axis, climb and descent speeds -------------------------------------------
        ez = tz - p[2]
        if ez != 0.0 or v[2] != 0.0 or a[2] != 0.0:
            dz, v[2], a[2] = axis_position_step(
                ez, v[2], a[2], lim.vel_up_m_s, lim.vel_down_m_s, lim.acc_z_m_s2, jerk, dt_s
            )
            p[2] += dz
            if v[2] == 0.0 and a[2] == 0.0 and abs(tz - p[2]) < _SNAP_M:
                p[2] = tz

        yaw_rate = self._yaw_step(target_yaw_rad, dt_s)
        return self._setpoint(timestamp_us, yaw_rate, with_position=True)

    def update_velocity(
        self,
        target_vel_enu_m_s: Vec3,
        target_yaw_rad: float,
        dt_s: float,
        *,
        vel_limit_xy_m_s: float | None = None,
        timestamp_us: int = 0,
        with_position: bool = False,
    ) -> TrajectorySetpoint:
        """Advance by ``dt_s`` towards a velocity target: an acceleration- and jerk-limited ramp.

        The target is first limited (horizontal norm to the speed limit, vertical to the climb and
        descent speeds). Horizontally the velocity law runs along the direction of the velocity
        change, with the same split of the vector limits as :meth:`update`.

        Returns:
            A velocity-only setpoint (``pos_enu_m`` None, so the position loop tracks velocity) with
            the acceleration feed-forward. The internal position keeps integrating, so call
            :meth:`reset` from the vehicle's state before switching back to :meth:`update`. With
            ``with_position`` the setpoint carries that integrated position too: the position loop
            then follows the ramp's own path (POSCTL's sticks: drag cannot leave a speed deficit, and
            a stop holds where the ramp stopped).

        Raises:
            ValueError: as :meth:`update`.
            RuntimeError: :meth:`reset` was never called.
        """
        if not (_finite3(target_vel_enu_m_s) and math.isfinite(target_yaw_rad)):
            raise ValueError(f"non-finite target velocity {target_vel_enu_m_s}, yaw {target_yaw_rad}")
        vel_max = self._check(dt_s, vel_limit_xy_m_s)
        lim = self._limits
        p, v, a = self._p, self._v, self._a
        tvx, tvy, tvz = target_vel_enu_m_s
        n = math.hypot(tvx, tvy)
        if n > vel_max:
            tvx, tvy = tvx * vel_max / n, tvy * vel_max / n
        tvz = min(lim.vel_up_m_s, max(-lim.vel_down_m_s, tvz))

        dvx, dvy = tvx - v[0], tvy - v[1]
        dv = math.hypot(dvx, dvy)
        if dv > 1e-12:
            nx, ny = dvx / dv, dvy / dv
            self._anchor_velocity(nx, ny, vel_max, tvx * nx + tvy * ny, tvy * nx - tvx * ny)
        self._target_xy = (math.nan, math.nan)  # the next position update re-anchors
        ux, uy = self._u
        acc, jerk = lim.acc_xy_m_s2, lim.jerk_m_s3
        v_al, a_al = v[0] * ux + v[1] * uy, a[0] * ux + a[1] * uy
        v_cr, a_cr = v[1] * ux - v[0] * uy, a[1] * ux - a[0] * uy
        s = self._cross_share
        if s > 0.0:
            c_min = share(v_al, a_al, vel_max, acc, jerk)
            s = min(1.0, max(share(v_cr, a_cr, vel_max, acc, jerk), min(s, _sqrt(max(0.0, 1.0 - c_min**2)))))
            self._cross_share = s
        c = _sqrt(max(0.0, 1.0 - s * s))
        vc, vs = vel_max * c, vel_max * s
        t_al = min(vc, max(-vc, tvx * ux + tvy * uy))
        t_cr = min(vs, max(-vs, tvy * ux - tvx * uy))
        if c > 0.0:
            along = advance_profile(
                v_al, a_al, velocity_profile(v_al, a_al, t_al, acc * c, jerk * c), t_al, dt_s
            )
        else:
            along = (0.0, v_al, a_al)
        if s > 0.0:
            cross = advance_profile(
                v_cr, a_cr, velocity_profile(v_cr, a_cr, t_cr, acc * s, jerk * s), t_cr, dt_s
            )
        else:
            cross = (0.0, 0.0, 0.0)
        self._advance_xy(along, cross, ux, uy)

        prof_z = velocity_profile(v[2], a[2], tvz, lim.acc_z_m_s2, jerk)
        dz, v[2], a[2] = advance_profile(v[2], a[2], prof_z, tvz, dt_s)
        p[2] += dz

        yaw_rate = self._yaw_step(target_yaw_rad, dt_s)
        return self._setpoint(timestamp_us, yaw_rate, with_position=with_position)

    def place_xy(self, pos_xy_m: tuple[float, float], vel_xy_m_s: tuple[float, float]) -> None:
        """Put the horizontal trajectory on a point moving at a velocity (ENU), zero horizontal
        acceleration; the vertical axis and yaw keep their state (ALTCTL: the sticks tilt the vehicle
        and the trajectory follows it, so the next mode starts from where the vehicle is)."""
        if not (_finite3((*pos_xy_m, 0.0)) and _finite3((*vel_xy_m_s, 0.0))):
            raise ValueError("SetpointSmoother.place_xy: state must be finite")
        p, v, a = self._p, self._v, self._a
        p[0], p[1] = float(pos_xy_m[0]), float(pos_xy_m[1])
        v[0], v[1] = float(vel_xy_m_s[0]), float(vel_xy_m_s[1])
        a[0] = a[1] = 0.0
        speed = math.hypot(v[0], v[1])
        self._u = (v[0] / speed, v[1] / speed) if speed > 0.0 else self._u
        self._cross_share = 0.0
        self._target_xy = (math.nan, math.nan)
