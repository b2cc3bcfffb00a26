"""The horizontal frame of :class:`~autopilot.nav.trajectory.SetpointSmoother`: along-track and
cross-track axes, and the sharing of the horizontal vector limits between them.

Horizontal motion runs in a frame anchored, whenever the target changes (and whenever the
trajectory is at rest), on the unit vector ``u`` from the smoother's position towards the target:
an along-track axis (the position law of :mod:`~autopilot.nav.jerk_axis`, towards the target) and a
cross-track axis (the same law, towards the line through the target along ``u``). From rest, or
moving along ``u``, the cross-track axis has nothing to do, the motion is a straight line and it gets
the full limits as *vector* norms (not ``√2`` times them as with independent x and y axes). After a
sideways target change the limits are shared: cross-track gets a fraction ``s`` of speed,
acceleration and jerk and along-track ``√(1 − s²)``, so the vector norms still hold exactly. ``s`` is
at least what the cross-track state needs (:func:`share`), up to ``1/√2`` while cross-track motion
remains (so it ends in finite time), only shrinks otherwise, and only grows if the along-track
braking still stops short of the target. A re-anchoring that no split can accommodate is refused;
the old frame still converges on the target.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from autopilot.nav.jerk_axis import FEASIBLE_TOL_M, stop_peak

if TYPE_CHECKING:  # the smoother's module imports this one
    from autopilot.nav.trajectory import SmootherLimits

_sqrt = math.sqrt

# Velocity / acceleration components across the path smaller than this are rounding noise.
CROSS_EPS = 1e-9
# Share of the horizontal limits the cross-track axis may take while it corrects a sideways motion.
_CROSS_SHARE = math.sqrt(0.5)


def share(v: float, a: float, vel_max: float, acc_max: float, jerk_max: float) -> float:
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


class TrackFrame:
    """The smoother's horizontal frame (unit vector ``u`` along track) and the cross-track share.

    The base of :class:`~autopilot.nav.trajectory.SetpointSmoother`, which owns the limits and the
    trajectory state (annotated below, read and moved here).
    """

    __slots__ = ("_cross_share", "_u")

    _limits: SmootherLimits
    _p: list[float]
    _v: list[float]
    _a: list[float]
    _u: tuple[float, float]
    _cross_share: float

    def _anchor(self, nx: float, ny: float, vel_max: float, distance: float) -> None:
        """Re-anchor the horizontal frame on the direction ``(nx, ny)`` to the target, if possible.

        Refused, keeping the current frame (in which both axes still converge on the target's
        coordinates), when no split of the limits fits the state or when the along-track braking
        towards the target ``distance`` [m] away would no longer stop short of it.
        """
        lim = self._limits
        v, a = self._v, self._a
        v_cr, a_cr = v[1] * nx - v[0] * ny, a[1] * nx - a[0] * ny
        if abs(v_cr) < CROSS_EPS and abs(a_cr) < CROSS_EPS:
            self._u = (nx, ny)  # straight at the target (the rounding noise across is dropped)
            self._cross_share = 0.0
            return
        acc, jerk = lim.acc_xy_m_s2, lim.jerk_m_s3
        v_al, a_al = v[0] * nx + v[1] * ny, a[0] * nx + a[1] * ny
        s_min = share(v_cr, a_cr, vel_max, acc, jerk)
        c_min = share(v_al, a_al, vel_max, acc, jerk)
        if s_min * s_min + c_min * c_min > 1.0 + 1e-12:
            return
        c = _sqrt(max(0.0, 1.0 - s_min * s_min))
        if c == 0.0 or stop_peak(v_al, a_al, acc * c, jerk * c) <= distance + FEASIBLE_TOL_M:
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
        s_min = share(v_cr, a_cr, vel_max, acc, jerk)
        c_min = share(v_al, a_al, vel_max, acc, jerk)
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
            if c > 0.0 and stop_peak(v_al, a_al, acc * c, jerk * c) > e_al + FEASIBLE_TOL_M:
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
        s_min = max(share(v_cr, a_cr, vel_max, acc, jerk), abs(t_cr) / vel_max)
        c_min = max(share(v_al, a_al, vel_max, acc, jerk), abs(t_al) / vel_max)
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
