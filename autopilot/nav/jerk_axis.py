"""Jerk-limited motion on one axis in closed form: the building blocks of
:class:`~autopilot.nav.trajectory.SetpointSmoother`.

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

Plain floats and pure functions: the smoother calls them once or a few times per axis and period.
"""

from __future__ import annotations

import math

_sqrt = math.sqrt

# Slack of the "already on the braking boundary" test [m] (floating-point rounding only).
FEASIBLE_TOL_M = 1e-9
# Regula falsi stops when braking from τ ends this close before the target [m].
_ROOT_TOL_M = 1e-10

# (j, t1, t2, t3): jerk j [m/s³] for t1 [s], zero jerk for t2 [s], jerk −j for t3 [s]
Profile = tuple[float, float, float, float]


def velocity_profile(v: float, a: float, v_target: float, acc_max: float, jerk_max: float) -> Profile:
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


def advance_profile(
    v: float, a: float, profile: Profile, v_target: float, duration_s: float
) -> tuple[float, float, float]:
    """Follow ``profile`` (from :func:`velocity_profile`) for ``duration_s``; then hold ``v_target``.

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


def stop_peak(v: float, a: float, acc_max: float, jerk_max: float) -> float:
    """Largest forward displacement [m] (≥ 0) while braking as hard as allowed from ``(v, a)`` to rest."""
    prof = velocity_profile(v, a, 0.0, acc_max, jerk_max)
    if prof[0] < 0.0:
        # braking a forward motion: the velocity ends at 0 from above, so the peak is the end point
        x = advance_profile(v, a, prof, 0.0, prof[1] + prof[2] + prof[3])[0]
        return x if x > 0.0 else 0.0
    if v <= 0.0:
        return 0.0
    # v > 0 but the acceleration is so negative that the velocity crosses zero while it is ramped
    # up (jerk +J): the peak is at that crossing
    disc = a * a - 2.0 * jerk_max * v
    tc = (-a - _sqrt(disc if disc > 0.0 else 0.0)) / jerk_max
    return tc * (v + tc * (0.5 * a + tc * jerk_max / 6.0))


def _stop_bound(v: float, a: float, acc_max: float, jerk_max: float) -> float:
    """A cheap upper bound of :func:`stop_peak` [m], to skip the exact test far from the target."""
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
        prof = velocity_profile(v, a, v_max, acc_max, jerk_max)
        x1, v1, a1 = advance_profile(v, a, prof, v_max, dt)
    room = e - x1
    if room >= 0.0:  # (no slack here: a marginal acceleration would only delay the arrival)
        if (v1 <= 0.0 and a1 <= 0.0) or _stop_bound(v1, a1, acc_max, jerk_max) <= room:
            return x1, v1, a1
        peak1 = stop_peak(v1, a1, acc_max, jerk_max)
        if peak1 <= room:
            return x1, v1, a1
    else:
        peak1 = stop_peak(v1, a1, acc_max, jerk_max)
    # Accelerating for a whole period would overshoot.
    g_lo = stop_peak(v, a, acc_max, jerk_max) - e
    if g_lo >= -FEASIBLE_TOL_M:
        # on the braking boundary already (or the target is unreachable without overshoot): brake
        return advance_profile(v, a, velocity_profile(v, a, 0.0, acc_max, jerk_max), 0.0, dt)
    # Braking must begin inside this period: find τ with g(τ) = x(τ) + D(v(τ), a(τ)) − e = 0.
    g_hi = x1 + peak1 - e
    lo, hi = 0.0, dt
    side = 0
    for _ in range(60):
        tau = hi - g_hi * (hi - lo) / (g_hi - g_lo)
        if not lo < tau < hi:
            tau = 0.5 * (lo + hi)
        xt, vt, at = advance_profile(v, a, prof, v_max, tau)
        g = xt + stop_peak(vt, at, acc_max, jerk_max) - e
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
    xt, vt, at = advance_profile(v, a, prof, v_max, lo)
    x2, v2, a2 = advance_profile(vt, at, velocity_profile(vt, at, 0.0, acc_max, jerk_max), 0.0, dt - lo)
    return xt + x2, v2, a2


def axis_position_step(
    e: float, v: float, a: float, v_fwd: float, v_back: float, acc_max: float, jerk_max: float, dt: float
) -> tuple[float, float, float]:
    """One period of the position law for a signed distance ``e``; speed limits by direction."""
    if e < 0.0:
        x, v1, a1 = _approach(-e, -v, -a, v_back, acc_max, jerk_max, dt)
        return -x, -v1, -a1
    return _approach(e, v, a, v_fwd, acc_max, jerk_max, dt)
