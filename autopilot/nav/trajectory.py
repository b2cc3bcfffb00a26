"""Jerk-limited setpoint smoother: turns a position (or velocity) target into a smooth trajectory.

A navigator that jumps its target 100 m away must not hand the position PID a 100 m step: the PID
would saturate, tilt to the limit and overshoot. This module sits between the two and emits, every
position-loop period, a :class:`~autopilot.messages.TrajectorySetpoint` whose position, velocity and
acceleration feed-forward follow a trajectory that respects speed, acceleration and jerk limits and
arrives at the target with zero velocity and acceleration, without overshoot.

The idea is PX4's jerk-limited auto-mode trajectory (``PositionSmoothing`` / ``VelocitySmoothing`` in
``flight_mode_manager``): a time-optimal-ish "S-curve" with piecewise-constant jerk. The code here is
our own and works differently in its details:

**One axis** (state: distance to go ``e`` [m], velocity ``v`` [m/s], acceleration ``a`` [m/s²]; limits
``V``, ``A``, ``J``). Two closed-form building blocks:

* the *velocity law* ``(v, a) → (v_T, 0)``: the time-optimal jerk-limited change of velocity, three
  phases (jerk ``±J`` until the acceleration reaches its peak ``a_p ≤ A``, hold, jerk ``∓J`` back to
  zero acceleration exactly when ``v = v_T``); its direction is decided by the velocity reached if the
  acceleration were ramped to zero now, ``v + a|a|/2J``;
* the *stop peak* ``D(v, a)``: how far forward the velocity law towards ``v_T = 0`` (the hardest
  braking) still carries the vehicle.

Each period the axis first tries the velocity law towards ``+V`` (accelerate or cruise) for one period
``dt`` and keeps it if, from where it would end up, braking still stops at or before the target. If
not, it brakes now when already on the braking boundary (or when the target can no longer be reached
without overshoot, e.g. just after the target jumped backwards), and otherwise finds by regula falsi
the instant ``τ ∈ (0, dt)`` at which braking must begin, accelerating until ``τ`` and braking after.
The states are advanced *exactly* along these piecewise-cubic segments (no Euler integration), so
``|v| ≤ V``, ``|a| ≤ A`` and the average jerk of every period ``≤ J`` hold to rounding, and the
braking ends on the target. From rest this reproduces the time-optimal rest-to-rest S-curve (a ramp,
hold, ramp to cruise, cruise, and the mirror image down to zero).

**Horizontal** motion runs in a frame anchored, whenever the target changes (and whenever the
trajectory is at rest), on the unit vector ``u`` from the smoother's position towards the target:
an along-track axis (the position law above, towards the target) and a cross-track axis (the same
law, towards the line through the target along ``u``). From rest, or moving along ``u``, the
cross-track axis has nothing to do, the motion is a straight line and it gets the full limits as
*vector* norms (not ``√2`` times them as with independent x and y axes). After a sideways target
change the limits are shared: cross-track gets a fraction ``s`` of speed, acceleration and jerk and
along-track ``√(1 − s²)``, so the vector norms still hold exactly. ``s`` is at least what the
cross-track state needs (:func:`_share`), up to ``1/√2`` while cross-track motion remains (so it ends
in finite time), only shrinks otherwise, and only grows if the along-track braking still stops short
of the target. A re-anchoring that no split can accommodate is refused; the old frame still converges
on the target. **Vertical** motion is an independent axis with the climb and descent speeds as its two
velocity limits. **Yaw** turns the short way, wrapped to (−π, π], at most ``MPC_YAWRAUTO_MAX``.

**Velocity targets** (:meth:`SetpointSmoother.update_velocity`) use the velocity law alone, along and
across the direction of the required velocity change, with the same sharing of the limits.

Everything is plain floats (no numpy: the overhead of small arrays would dominate), deterministic and
clock-free: time enters only as ``dt_s``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from autopilot.messages import TrajectorySetpoint
from autopilot.params import ParamStore
from autopilot.rotation import Vec3, wrap_pi

_sqrt = math.sqrt

# Slack of the "already on the braking boundary" test [m] (floating-point rounding only).
_FEASIBLE_TOL_M = 1e-9
# Regula falsi stops when braking from τ ends this close before the target [m].
_ROOT_TOL_M = 1e-10
# Below this distance to the target [m], at rest, the position snaps onto the target exactly.
_SNAP_M = 1e-6
# Velocity / acceleration components across the path smaller than this are rounding noise.
_CROSS_EPS = 1e-9
# Share of the horizontal limits the cross-track axis may take while it corrects a sideways motion.
_CROSS_SHARE = math.sqrt(0.5)


# --- one axis: closed-form pieces -------------------------------------------------------------------

# (j, t1, t2, t3): jerk j [m/s³] for t1 [s], zero jerk for t2 [s], jerk −j for t3 [s]
_Profile = tuple[float, float, float, float]


def _velocity_profile(v: float, a: float, v_target: float, acc_max: float, jerk_max: float) -> _Profile:
    """Time-optimal jerk-limited change from ``(v, a)`` to ``(v_target, 0)``.

    Returns ``(j, t1, t2, t3)``: jerk ``j`` (``±jerk_max``) for ``t1`` [s], zero jerk for ``t2`` [s],
    jerk ``−j`` for ``t3`` [s]; after that the velocity is ``v_target`` and the acceleration zero.
    Assumes ``|a| ≤ acc_max``.
    """
    v_zero = v + a * abs(a) / (2.0 * jerk_max)  # velocity reached if a were ramped to 0 right now
    if v_target > v_zero or (v_target == v_zero and a > 0.0):
        s = 1.0
        dv = v_target - v
    else:
        s = -1.0
        dv = v - v_target
    ap2 = jerk_max * dv + 0.5 * a * a
    ap = _sqrt(ap2) if ap2 > 0.0 else 0.0
    t2 = 0.0
    if ap > acc_max:
        ap = acc_max
        t2 = (dv - (2.0 * acc_max * acc_max - a * a) / (2.0 * jerk_max)) / acc_max
        t2 = t2 if t2 > 0.0 else 0.0
    t1 = (ap - s * a) / jerk_max
    return (s * jerk_max, t1 if t1 > 0.0 else 0.0, t2, ap / jerk_max)


def _advance(
    v: float, a: float, profile: _Profile, v_target: float, duration_s: float
) -> tuple[float, float, float]:
    """Follow ``profile`` (from :func:`_velocity_profile`) for ``duration_s``; then hold ``v_target``.

    Returns ``(displacement [m], velocity [m/s], acceleration [m/s²])``, integrated exactly.
    """
    j, t1, t2, t3 = profile
    x = 0.0
    rem = duration_s
    if t1 > 0.0:
        t = t1 if t1 < rem else rem
        x = t * (v + t * (0.5 * a + t * j / 6.0))
        v += t * (a + 0.5 * j * t)
        a += j * t
        rem -= t
        if rem <= 0.0:
            return x, v, a
    if t2 > 0.0:
        t = t2 if t2 < rem else rem
        x += t * (v + 0.5 * a * t)
        v += a * t
        rem -= t
        if rem <= 0.0:
            return x, v, a
    if t3 > rem:
        t = rem
        x += t * (v + t * (0.5 * a - t * j / 6.0))
        v += t * (a - 0.5 * j * t)
        a -= j * t
        return x, v, a
    if t3 > 0.0:
        x += t3 * (v + t3 * (0.5 * a - t3 * j / 6.0))
        rem -= t3
    # profile complete: exactly at the target velocity with zero acceleration
    return x + v_target * rem, v_target, 0.0


def _stop_peak(v: float, a: float, acc_max: float, jerk_max: float) -> float:
    """Largest forward displacement [m] (≥ 0) while braking as hard as allowed from ``(v, a)`` to rest."""
    prof = _velocity_profile(v, a, 0.0, acc_max, jerk_max)
    if prof[0] < 0.0:
        # braking a forward motion: the velocity ends at 0 from above, so the peak is the end point
        x = _advance(v, a, prof, 0.0, prof[1] + prof[2] + prof[3])[0]
        return x if x > 0.0 else 0.0
    if v <= 0.0:
        return 0.0
    # v > 0 but the acceleration is so negative that the velocity crosses zero while it is ramped
    # up (jerk +J): the peak is at that crossing
    disc = a * a - 2.0 * jerk_max * v
    tc = (-a - _sqrt(disc if disc > 0.0 else 0.0)) / jerk_max
    return tc * (v + tc * (0.5 * a + tc * jerk_max / 6.0))


def _stop_bound(v: float, a: float, acc_max: float, jerk_max: float) -> float:
    """A cheap upper bound of :func:`_stop_peak` [m], to skip the exact test far from the target."""
    ap = a if a > 0.0 else 0.0
    vp = (v if v > 0.0 else 0.0) + ap * ap / (2.0 * jerk_max)
    return vp * ((ap + 2.0 * acc_max) / jerk_max + vp / acc_max)


def _approach(
    e: float, v: float, a: float, v_max: float, acc_max: float, jerk_max: float, dt: float
) -> tuple[float, float, float]:
    """One period of the position law on one axis with the target ``e ≥ 0`` ahead.

    Returns ``(displacement, velocity, acceleration)`` after ``dt``.
    """
    if a == 0.0 and v == v_max:  # cruising
        prof = (jerk_max, 0.0, 0.0, 0.0)
        x1, v1, a1 = v * dt, v, 0.0
    else:
        prof = _velocity_profile(v, a, v_max, acc_max, jerk_max)
        x1, v1, a1 = _advance(v, a, prof, v_max, dt)
    room = e - x1
    if room >= 0.0:  # (no slack here: a marginal acceleration would only delay the arrival)
        if (v1 <= 0.0 and a1 <= 0.0) or _stop_bound(v1, a1, acc_max, jerk_max) <= room:
            return x1, v1, a1
        peak1 = _stop_peak(v1, a1, acc_max, jerk_max)
        if peak1 <= room:
            return x1, v1, a1
    else:
        peak1 = _stop_peak(v1, a1, acc_max, jerk_max)
    # Accelerating for a whole period would overshoot.
    g_lo = _stop_peak(v, a, acc_max, jerk_max) - e
    if g_lo >= -_FEASIBLE_TOL_M:
        # on the braking boundary already (or the target is unreachable without overshoot): brake
        return _advance(v, a, _velocity_profile(v, a, 0.0, acc_max, jerk_max), 0.0, dt)
    # Braking must begin inside this period: find τ with g(τ) = x(τ) + D(v(τ), a(τ)) − e = 0.
    g_hi = x1 + peak1 - e
    lo, hi = 0.0, dt
    side = 0
    for _ in range(60):
        tau = hi - g_hi * (hi - lo) / (g_hi - g_lo)
        if not lo < tau < hi:
            tau = 0.5 * (lo + hi)
        xt, vt, at = _advance(v, a, prof, v_max, tau)
        g = xt + _stop_peak(vt, at, acc_max, jerk_max) - e
        if g > 0.0:
            hi, g_hi = tau, g
            if side == 1:
                g_lo *= 0.5  # Illinois modification: keeps regula falsi superlinear
            side = 1
        else:
            lo, g_lo = tau, g
            if g >= -_ROOT_TOL_M:
                break
            if side == -1:
                g_hi *= 0.5
            side = -1
        if hi - lo < 1e-13:
            break
    xt, vt, at = _advance(v, a, prof, v_max, lo)
    x2, v2, a2 = _advance(vt, at, _velocity_profile(vt, at, 0.0, acc_max, jerk_max), 0.0, dt - lo)
    return xt + x2, v2, a2


def _axis_position_step(
    e: float, v: float, a: float, v_fwd: float, v_back: float, acc_max: float, jerk_max: float, dt: float
) -> tuple[float, float, float]:
    """One period of the position law for a signed distance ``e``; speed limits by direction."""
    if e < 0.0:
        x, v1, a1 = _approach(-e, -v, -a, v_back, acc_max, jerk_max, dt)
        return -x, -v1, -a1
    return _approach(e, v, a, v_fwd, acc_max, jerk_max, dt)


def _share(v: float, a: float, vel_max: float, acc_max: float, jerk_max: float) -> float:
    """Smallest fraction ``k`` of the limits within which one axis' state ``(v, a)`` is consistent.

    Consistent means ``|a| ≤ k A``, ``|v| ≤ k V`` and ``|v + a|a| / (2 k J)| ≤ k V`` (the velocity reached
    when the acceleration is ramped to zero with jerk ``k J`` is within the speed limit too), which is
    what the one-axis laws need to keep all three bounds exactly. The last condition is the pair of
    quadratics ``V k² ∓ (v k + a|a|/2J) ≥ 0``; taking their larger roots is sufficient, and never above 1
    for a state that is consistent with the full limits.
    """
    k = abs(a) / acc_max
    kv = abs(v) / vel_max
    k = kv if kv > k else k
    if a != 0.0:
        q = a * abs(a) / (2.0 * jerk_max)
        vq = 4.0 * vel_max * q
        disc = v * v + vq
        if disc > 0.0:
            r = (v + _sqrt(disc)) / (2.0 * vel_max)
            k = r if r > k else k
        disc = v * v - vq
        if disc > 0.0:
            r = (_sqrt(disc) - v) / (2.0 * vel_max)
            k = r if r > k else k
    return k


# --- public API ---------------------------------------------------------------------------------------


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


class SetpointSmoother:
    """Jerk-limited trajectory towards a moving target (see the module docstring for the method).

    Call :meth:`reset` with the vehicle's state first (and again whenever control is handed over,
    e.g. on a mode change), then :meth:`update` (position target) or :meth:`update_velocity`
    (velocity target) once per position-loop period.
    """

    __slots__ = ("_a", "_cross_share", "_limits", "_p", "_ready", "_target_xy", "_u", "_v", "_yaw")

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

    def _anchor(self, nx: float, ny: float, vel_max: float, distance: float) -> None:
        """Re-anchor the horizontal frame on the direction ``(nx, ny)`` to the target, if possible.

        Refused, keeping the current frame (in which both axes still converge on the target's
        coordinates), when no split of the limits fits the state or when the along-track braking
        towards the target ``distance`` [m] away would no longer stop short of it.
        """
        lim = self._limits
        v, a = self._v, self._a
        v_cr, a_cr = v[1] * nx - v[0] * ny, a[1] * nx - a[0] * ny
        if abs(v_cr) < _CROSS_EPS and abs(a_cr) < _CROSS_EPS:
            self._u = (nx, ny)  # straight at the target (the rounding noise across is dropped)
            self._cross_share = 0.0
            return
        acc, jerk = lim.acc_xy_m_s2, lim.jerk_m_s3
        v_al, a_al = v[0] * nx + v[1] * ny, a[0] * nx + a[1] * ny
        s_min = _share(v_cr, a_cr, vel_max, acc, jerk)
        c_min = _share(v_al, a_al, vel_max, acc, jerk)
        if s_min * s_min + c_min * c_min > 1.0 + 1e-12:
            return
        c = _sqrt(max(0.0, 1.0 - s_min * s_min))
        if c == 0.0 or _stop_peak(v_al, a_al, acc * c, jerk * c) <= distance + _FEASIBLE_TOL_M:
            self._u = (nx, ny)
            self._cross_share = s_min  # the split just checked; _split may widen it (checking again)

    def _split(
        self, e_al: float, v_al: float, a_al: float, v_cr: float, a_cr: float, vel_max: float
    ) -> float:
        """Cross-track share ``s`` of the horizontal limits for this period (along gets ``√(1 − s²)``).

        At least what the cross-track state needs, and up to ``_CROSS_SHARE`` so that it converges
        briskly, as long as the along-track state fits the rest and (when the share grows) its
        braking still stops short of the target.
        """
        lim = self._limits
        acc, jerk = lim.acc_xy_m_s2, lim.jerk_m_s3
        s_min = _share(v_cr, a_cr, vel_max, acc, jerk)
        c_min = _share(v_al, a_al, vel_max, acc, jerk)
        norm2 = s_min * s_min + c_min * c_min
        if norm2 > 1.0:
            # beyond the vector limits (a reset from a fast vehicle, a lowered speed limit): share in
            # proportion, so that both axes decelerate back within their parts
            return s_min / _sqrt(norm2)
        s = max(s_min, min(_CROSS_SHARE, _sqrt(1.0 - c_min * c_min)))
        s_prev = self._cross_share
        if s > s_prev:
            c = _sqrt(max(0.0, 1.0 - s * s))
            if e_al < 0.0:
                e_al, v_al, a_al = -e_al, -v_al, -a_al
            if c > 0.0 and _stop_peak(v_al, a_al, acc * c, jerk * c) > e_al + _FEASIBLE_TOL_M:
                s = max(s_min, s_prev)
        return s

    def _anchor_velocity(self, nx: float, ny: float, vel_max: float, t_al: float, t_cr: float) -> None:
        """Velocity mode: re-anchor on the direction ``(nx, ny)`` of the velocity change if a split fits.

        ``t_al``, ``t_cr`` are the target velocity's components in the new frame [m/s].
        """
        lim = self._limits
        v, a = self._v, self._a
        acc, jerk = lim.acc_xy_m_s2, lim.jerk_m_s3
        v_cr, a_cr = v[1] * nx - v[0] * ny, a[1] * nx - a[0] * ny
        v_al, a_al = v[0] * nx + v[1] * ny, a[0] * nx + a[1] * ny
        s_min = max(_share(v_cr, a_cr, vel_max, acc, jerk), abs(t_cr) / vel_max)
        c_min = max(_share(v_al, a_al, vel_max, acc, jerk), abs(t_al) / vel_max)
        if s_min * s_min + c_min * c_min > 1.0 + 1e-12:
            return
        self._u = (nx, ny)
        if s_min == 0.0 and a_cr == 0.0:
            self._cross_share = 0.0
        else:
            self._cross_share = max(s_min, min(_CROSS_SHARE, _sqrt(max(0.0, 1.0 - c_min * c_min))))

    def _advance_xy(
        self, along: tuple[float, float, float], cross: tuple[float, float, float], ux: float, uy: float
    ) -> None:
        ds, v_al, a_al = along
        dc, v_cr, a_cr = cross
        wx, wy = -uy, ux
        p, v, a = self._p, self._v, self._a
        p[0] += ds * ux + dc * wx
        p[1] += ds * uy + dc * wy
        v[0], v[1] = v_al * ux + v_cr * wx, v_al * uy + v_cr * wy
        a[0], a[1] = a_al * ux + a_cr * wx, a_al * uy + a_cr * wy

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
        if abs(v_cr) < _CROSS_EPS and abs(a_cr) < _CROSS_EPS and abs(e_cr) < _SNAP_M:
            s, c = 0.0, 1.0
            cross = (0.0, 0.0, 0.0)  # on the line: no cross-track motion (rounding noise dropped)
        else:
            s = self._split(e_al, v_al, a_al, v_cr, a_cr, vel_max)
            c = _sqrt(max(0.0, 1.0 - s * s))
            if s > 0.0:
                vs = vel_max * s
                cross = _axis_position_step(e_cr, v_cr, a_cr, vs, vs, acc * s, jerk * s, dt_s)
            else:
                cross = (0.0, v_cr, a_cr)
        self._cross_share = s
        if c > 0.0 and (e_al != 0.0 or v_al != 0.0 or a_al != 0.0):
            vc = vel_max * c
            along = _axis_position_step(e_al, v_al, a_al, vc, vc, acc * c, jerk * c, dt_s)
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
            dz, v[2], a[2] = _axis_position_step(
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
    ) -> TrajectorySetpoint:
        """Advance by ``dt_s`` towards a velocity target: an acceleration- and jerk-limited ramp.

        The target is first limited (horizontal norm to the speed limit, vertical to the climb and
        descent speeds). Horizontally the velocity law runs along the direction of the velocity
        change, with the same split of the vector limits as :meth:`update`.

        Returns:
            A velocity-only setpoint (``pos_enu_m`` None, so the position loop tracks velocity) with
            the acceleration feed-forward. The internal position keeps integrating, so call
            :meth:`reset` from the vehicle's state before switching back to :meth:`update`.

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
            c_min = _share(v_al, a_al, vel_max, acc, jerk)
            s = min(1.0, max(_share(v_cr, a_cr, vel_max, acc, jerk), min(s, _sqrt(max(0.0, 1.0 - c_min**2)))))
            self._cross_share = s
        c = _sqrt(max(0.0, 1.0 - s * s))
        vc, vs = vel_max * c, vel_max * s
        t_al = min(vc, max(-vc, tvx * ux + tvy * uy))
        t_cr = min(vs, max(-vs, tvy * ux - tvx * uy))
        if c > 0.0:
            along = _advance(v_al, a_al, _velocity_profile(v_al, a_al, t_al, acc * c, jerk * c), t_al, dt_s)
        else:
            along = (0.0, v_al, a_al)
        if s > 0.0:
            cross = _advance(v_cr, a_cr, _velocity_profile(v_cr, a_cr, t_cr, acc * s, jerk * s), t_cr, dt_s)
        else:
            cross = (0.0, 0.0, 0.0)
        self._advance_xy(along, cross, ux, uy)

        prof_z = _velocity_profile(v[2], a[2], tvz, lim.acc_z_m_s2, jerk)
        dz, v[2], a[2] = _advance(v[2], a[2], prof_z, tvz, dt_s)
        p[2] += dz

        yaw_rate = self._yaw_step(target_yaw_rad, dt_s)
        return self._setpoint(timestamp_us, yaw_rate, with_position=False)
