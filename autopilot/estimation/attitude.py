"""Attitude: a multiplicative EKF (error-state) with gyro-bias states, on filterpy's ``KalmanFilter``.

The nominal state, the error state and their propagation are in
:mod:`autopilot.estimation.attitude_core` (:class:`~autopilot.estimation.attitude_core.AttitudeCore`);
this module adds the measurement updates and the re-alignments, and the TRIAD alignment.

Measurements, each an innovation ``y`` with Jacobian ``H = ∂y/∂(δθ, δb_g)``:

* gravity direction: ``y = f/|f| − R̂ᵀ ẑ``, ``H = [[R̂ᵀẑ]×, 0]`` (first order in δθ);
* magnetic heading (tilt-compensated): ``y = wrap(ψ_ref − ψ(R̂ m))``. For a world-frame error
  ``e = R̂ δθ`` it moves by ``e_z − (B_z/B_h²)(B_x e_x + B_y e_y)``: the tilt term (twice the tilt at
  64° dip) is why tilt is a *consider* state of this update — it enters the innovation covariance
  and gain, but the gain is restricted to rotation about world vertical (Schmidt update), so the
  magnetometer only ever corrects yaw and yaw-rate bias;
* GPS-velocity tilt aiding: the acceleration residual ``d = (Δv_imu − Δv_gps)/T`` [m/s², ENU] of
  the accelerometer rotated with ``R̂`` against GPS over ``T``: ``d ≈ R̂ [f̄]× δθ``.

After a fused update the error is injected into the nominal state and the error state reset to zero
(the covariance reset Jacobian ``I − ½[δθ]×`` is taken as identity: δθ is small).
"""

from __future__ import annotations

import math

import numpy as np

from autopilot.estimation._kalman import UpdateResult, gated_update
from autopilot.estimation.attitude_core import SMALL_ANGLE_RAD, AttitudeCore
from autopilot.rotation import (
    Mat3,
    Quat,
    Vec3,
    cross,
    mat_mul,
    matrix_to_quat,
    quat_multiply,
    quat_normalize,
    quat_rotate,
    quat_to_matrix,
    wrap_pi,
)

_MIN_ALIGN_NORM = 1e-6
"""TRIAD is degenerate when ``|u × m|`` (unit vectors) falls below this: field along "up"."""


def _unit(v: Vec3) -> Vec3 | None:
    n = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    if not (n > 0.0 and math.isfinite(n)):
        return None
    return (v[0] / n, v[1] / n, v[2] / n)


def align_triad(accel_flu_m_s2: Vec3, mag_flu_gauss: Vec3, mag_ref_enu_gauss: Vec3) -> Quat | None:
    """``q_enu_flu`` from one accelerometer and one magnetometer sample (TRIAD).

    The accelerometer fixes "up" exactly (``R f/|f| = ẑ``, tilt); the magnetometer fixes only the
    heading, by aligning the horizontal part of ``R m`` with that of the reference field.

    Args:
        accel_flu_m_s2: specific force at rest [m/s², FLU].
        mag_flu_gauss: measured field [gauss, FLU].
        mag_ref_enu_gauss: reference field at the place [gauss, ENU].

    Returns:
        The attitude, or None if a vector is zero or the field is (anti)parallel to up.
    """
    t1 = _unit(accel_flu_m_s2)
    m_b = _unit(mag_flu_gauss)
    m_w = _unit(mag_ref_enu_gauss)
    if t1 is None or m_b is None or m_w is None:
        return None
    c_b = cross(t1, m_b)
    c_w: Vec3 = (-m_w[1], m_w[0], 0.0)  # ẑ × m_ref
    if math.hypot(*c_b) < _MIN_ALIGN_NORM or math.hypot(*c_w) < _MIN_ALIGN_NORM:
        return None
    t2 = _unit(c_b)
    w2 = _unit(c_w)
    if t2 is None or w2 is None:
        return None
    t3 = cross(t1, t2)
    w1: Vec3 = (0.0, 0.0, 1.0)
    w3 = cross(w1, w2)
    R: Mat3 = (
        w1[0] * t1[0] + w2[0] * t2[0] + w3[0] * t3[0],
        w1[0] * t1[1] + w2[0] * t2[1] + w3[0] * t3[1],
        w1[0] * t1[2] + w2[0] * t2[2] + w3[0] * t3[2],
        w1[1] * t1[0] + w2[1] * t2[0] + w3[1] * t3[0],
        w1[1] * t1[1] + w2[1] * t2[1] + w3[1] * t3[1],
        w1[1] * t1[2] + w2[1] * t2[2] + w3[1] * t3[2],
        w1[2] * t1[0] + w2[2] * t2[0] + w3[2] * t3[0],
        w1[2] * t1[1] + w2[2] * t2[1] + w3[2] * t3[1],
        w1[2] * t1[2] + w2[2] * t2[2] + w3[2] * t3[2],
    )
    return matrix_to_quat(R)


class AttitudeMekf(AttitudeCore):
    """Multiplicative EKF for attitude and gyro bias (the model: :mod:`~autopilot.estimation.attitude_core`
    for the state and its propagation, the module docstring for the measurements).

    The nominal attitude moves with every :meth:`propagate`; the error covariance is predicted by
    :meth:`flush`, which the caller runs once per filter interval, and which every update and reset
    here runs first (a no-op when nothing was propagated since the last one).

    Args:
        config: tuning; the noise densities, limits and initial uncertainties are read from it.
    """

    __slots__ = ()

    # --- re-alignment ---------------------------------------------------------------------------------

    def realign_tilt(self, accel_flu_m_s2: Vec3) -> bool:
        """Reset roll/pitch so that "up" is along ``accel_flu_m_s2`` (the smallest rotation), and
        widen the tilt covariance to ``init_tilt_std_rad``. Returns False for a zero vector."""
        f = _unit(accel_flu_m_s2)
        if f is None:
            return False
        self.flush()
        h = self._up_in_body()
        axis = cross(f, h)  # Exp(δ) turns f onto h, so that the new R̂ᵀẑ = Exp(−δ) h = f
        s = math.sqrt(axis[0] ** 2 + axis[1] ** 2 + axis[2] ** 2)
        c = f[0] * h[0] + f[1] * h[1] + f[2] * h[2]
        angle = math.atan2(s, c)
        if s > SMALL_ANGLE_RAD:
            k = math.sin(0.5 * angle) / s
            self._set_q(
                quat_normalize(
                    quat_multiply(self._q, (math.cos(0.5 * angle), axis[0] * k, axis[1] * k, axis[2] * k))
                )
            )
        self._widen(self._cfg.init_tilt_std_rad, vertical=False)
        return True

    def widen_tilt(self) -> None:
        """Add ``init_tilt_std_rad²`` of roll/pitch variance (a gate kept rejecting tilt updates)."""
        self.flush()
        self._widen(self._cfg.init_tilt_std_rad, vertical=False)

    def realign_heading(self, heading_error_rad: float) -> None:
        """Turn the estimate by ``heading_error_rad`` about world z and widen the yaw covariance to
        ``init_yaw_std_rad`` (magnetometer re-alignment)."""
        self.rotate_about_world_z(heading_error_rad)
        self._widen(self._cfg.init_yaw_std_rad, vertical=True)

    def _widen(self, std_rad: float, *, vertical: bool) -> None:
        """Add ``std_rad²`` of attitude variance about world z (``vertical``) or about the two
        horizontal axes, expressed in the body frame with ``u = R̂ᵀẑ``: ``u uᵀ`` or ``I − u uᵀ``."""
        u = self._up_in_body_array()
        block = np.outer(u, u)
        if not vertical:
            block = np.eye(3) - block
        P = self._kf.P.copy()
        P[0:3, 0:3] += std_rad * std_rad * block
        self._kf.P = P

    def rotate_about_world_z(self, angle_rad: float) -> None:
        """Turn the estimate by ``angle_rad`` about world z (a change of magnetic reference)."""
        self.flush()
        half = 0.5 * angle_rad
        self._set_q(quat_normalize(quat_multiply((math.cos(half), 0.0, 0.0, math.sin(half)), self._q)))

    # --- measurement updates ------------------------------------------------------------------------------

    def fuse_gravity(self, accel_flu_m_s2: Vec3, sigma_rad: float, gate_sigma: float) -> UpdateResult | None:
        """Fuse the specific-force direction as "up" with 1σ ``sigma_rad`` per axis.

        Returns None (nothing attempted) if the specific force is zero.
        """
        f = _unit(accel_flu_m_s2)
        if f is None:
            return None
        self.flush()
        h1, h2, h3 = self._up_in_body()
        z, H, R = self._z3, self._H3, self._R3
        z[0, 0], z[1, 0], z[2, 0] = f[0] - h1, f[1] - h2, f[2] - h3
        H[0, 1], H[0, 2] = -h3, h2
        H[1, 0], H[1, 2] = h3, -h1
        H[2, 0], H[2, 1] = -h2, h1
        R[0, 0] = R[1, 1] = R[2, 2] = sigma_rad * sigma_rad
        result = gated_update(self._kf, z, H, R, gate_sigma)
        if result.accepted:
            self._inject_filter_state()
        return result

    def fuse_heading(
        self, mag_flu_gauss: Vec3, ref_heading_rad: float, gate_sigma: float
    ) -> UpdateResult | None:
        """Fuse the tilt-compensated magnetic heading against the reference field's heading.

        A Schmidt ("consider") update: the innovation covariance and gain use the full Jacobian,
        tilt coupling included, but the gain is restricted to rotation about world vertical, for
        the attitude and the gyro bias alike, so the magnetometer corrects yaw and yaw-rate bias
        only and never tilts the attitude. (filterpy's ``update`` always applies the optimal gain,
        so this one update is written out on the filter's ``P``.) The covariance update is the
        Joseph form, valid for any gain ``K``, rearranged for a scalar measurement:
        ``(I − K h)P(I − K h)ᵀ + r K Kᵀ = (P − c cᵀ/s) + s (K − c/s)(K − c/s)ᵀ`` with ``c = P hᵀ``
        and ``s = h c + r`` (expand both sides): the optimal update plus the cost of the
        sub-optimal gain, two outer products instead of three 6×6 products.

        Args:
            mag_flu_gauss: measured field [gauss, FLU].
            ref_heading_rad: ``atan2(B_north, B_east)`` of the reference field [rad, ENU].
            gate_sigma: innovation gate [σ].

        Returns:
            None if the measured field has no horizontal component in the current estimate.
        """
        c = self._cfg
        self.flush()
        m_w = quat_rotate(self._q, mag_flu_gauss)
        h_sq = m_w[0] * m_w[0] + m_w[1] * m_w[1]
        if not h_sq > 0.0:
            return None
        sigma = max(c.mag_noise_gauss / math.sqrt(h_sq), c.mag_heading_noise_min_rad)
        r_var = sigma * sigma
        y = wrap_pi(ref_heading_rad - math.atan2(m_w[1], m_w[0]))
        # world-frame Jacobian of the heading: (−B_z B_x/B_h², −B_z B_y/B_h², 1); body: times R̂
        R = quat_to_matrix(self._q)
        a, b = -m_w[2] * m_w[0] / h_sq, -m_w[2] * m_w[1] / h_sq
        H = self._H1
        H[0, 0] = a * R[0] + b * R[3] + R[6]
        H[0, 1] = a * R[1] + b * R[4] + R[7]
        H[0, 2] = a * R[2] + b * R[5] + R[8]
        kf = self._kf
        P = kf.P
        cv = P @ H[0]  # c = P hᵀ
        s_var = float(H[0] @ cv) + r_var
        ratio = abs(y) / math.sqrt(s_var)
        if not ratio <= gate_sigma:
            return UpdateResult(False, (y,), ratio)
        inv_s = 1.0 / s_var
        k = (cv * inv_s).tolist()  # the optimal gain, then its projection on world vertical
        u0, u1, u2 = self._up_in_body()
        ka = u0 * k[0] + u1 * k[1] + u2 * k[2]
        kb = u0 * k[3] + u1 * k[4] + u2 * k[5]
        gain = [u0 * ka, u1 * ka, u2 * ka, u0 * kb, u1 * kb, u2 * kb]
        d = [gi - ki for gi, ki in zip(gain, k, strict=True)]
        # P − c cᵀ/s + s d dᵀ as one product: Mᵀ W M with M = [c; d], W = diag(−1/s, s)
        M = np.array([cv.tolist(), d])
        W = self._w2
        W[0, 0], W[1, 0] = -inv_s, s_var
        kf.P = P + M.T @ (W * M)
        self._inject([g * y for g in gain])
        return UpdateResult(True, (y,), ratio)

    def fuse_tilt_aid(
        self, residual_enu_m_s2: Vec3, mean_accel_flu_m_s2: Vec3, sigma_m_s2: float, gate_sigma: float
    ) -> UpdateResult:
        """Fuse the IMU−GPS delta-velocity residual ``d ≈ R̂ [f̄]× δθ``.

        Args:
            residual_enu_m_s2: ``(Δv_imu − Δv_gps)/T`` [m/s², ENU], Δv_imu from ``R̂ f − g ẑ``.
            mean_accel_flu_m_s2: mean specific force over the window ``f̄`` [m/s², FLU].
            sigma_m_s2: 1σ of the residual per axis [m/s²].
            gate_sigma: innovation gate [σ].
        """
        self.flush()
        f1, f2, f3 = mean_accel_flu_m_s2
        skew: Mat3 = (0.0, -f3, f2, f3, 0.0, -f1, -f2, f1, 0.0)
        Hs = mat_mul(quat_to_matrix(self._q), skew)
        H = self._H3t
        H[0, 0], H[0, 1], H[0, 2] = Hs[0], Hs[1], Hs[2]
        H[1, 0], H[1, 1], H[1, 2] = Hs[3], Hs[4], Hs[5]
        H[2, 0], H[2, 1], H[2, 2] = Hs[6], Hs[7], Hs[8]
        z = self._z3
        z[0, 0], z[1, 0], z[2, 0] = residual_enu_m_s2
        R = self._R3
        R[0, 0] = R[1, 1] = R[2, 2] = sigma_m_s2 * sigma_m_s2
        result = gated_update(self._kf, z, H, R, gate_sigma)
        if result.accepted:
            self._inject_filter_state()
        return result
