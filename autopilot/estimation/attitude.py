"""Attitude: a multiplicative EKF (error-state) with gyro-bias states, on filterpy's ``KalmanFilter``.

Nominal state (plain floats): attitude ``q_enu_flu`` (Hamilton, body FLU → world ENU) and gyro bias
``b_g`` [rad/s, FLU]. Error state (the filterpy filter, 6 states, always zero between steps):

* ``δθ`` [rad, FLU]: body-frame small rotation, ``q_true = q ⊗ Exp(δθ)``;
* ``δb_g`` [rad/s, FLU]: gyro-bias error, ``b_true = b_g + δb_g``.

Propagation runs at two rates, as in PX4 EKF2 (IMU down-sampling to the ``EKF2_PREDICT_US`` filter
period, ``src/modules/ekf2/EKF/imu_down_sampler/imu_down_sampler.cpp``, with the output at IMU rate,
``output_predictor/output_predictor.cpp``) and in the error-state filter of Solà, *Quaternion
kinematics for the error-state Kalman filter* (2017), §5 and §7:

* nominal state, every gyro sample (:meth:`AttitudeMekf.propagate`, plain floats): with the
  bias-corrected gyro ``ω̂ = ω_m − b_g`` over ``dt``, ``q ← q ⊗ Exp(ω̂ dt)``. This is the output;
* error covariance, once per filter interval ``T`` (:meth:`AttitudeMekf.flush`, filterpy
  ``predict``): the per-sample model ``δθ⁺ = Exp(ω̂ dt)ᵀ δθ − dt δb_g``, ``δb_g⁺ = δb_g`` composed
  over the interval. ``Φ_θθ = ΔRᵀ`` with ``ΔR`` the rotation of the accumulated delta quaternion
  ``Δq = q_start⁻¹ ⊗ q`` (exact: the product of the per-sample ``Exp(ω̂ dt)ᵀ``), and
  ``Φ_θb = −T (I − ½[Δθ]×)`` with ``Δθ`` the rotation vector of ``Δq`` (first order in ``Δθ``; for a
  constant rate the exact value is ``−∫₀ᵀ Exp(−ω̂ s) ds``). Process noise ``σ_g² T`` (angle random
  walk) and ``σ_bg² T`` (bias random walk); the bias noise's leak into δθ within one interval is of
  order ``σ_bg² T³`` and left out.

Every fusion (and every change of the nominal attitude other than propagation) first brings the
covariance up to the latest sample, so updates always see the covariance of the time they fuse at.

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
from filterpy.kalman import KalmanFilter

from autopilot.estimation._kalman import FloatArray, UpdateResult, gated_update, small_inv
from autopilot.estimation.config import EstimatorConfig, filter_update_due_s
from autopilot.rotation import (
    QUAT_IDENTITY,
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

_ZERO3: Vec3 = (0.0, 0.0, 0.0)
_SMALL_ANGLE_RAD = 1e-9
_SMALL_ANGLE_SQ = _SMALL_ANGLE_RAD * _SMALL_ANGLE_RAD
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


class AttitudeMekf:
    """Multiplicative EKF for attitude and gyro bias (see the module docstring for the model).

    The nominal attitude moves with every :meth:`propagate`; the error covariance is predicted by
    :meth:`flush`, which the caller runs once per filter interval, and which every update and reset
    here runs first (a no-op when nothing was propagated since the last one).

    Args:
        config: tuning; the noise densities, limits and initial uncertainties are read from it.
    """

    __slots__ = (
        "_F",
        "_H1",
        "_H3",
        "_H3t",
        "_Q",
        "_R3",
        "_bias",
        "_cfg",
        "_due_s",
        "_kf",
        "_pending_s",
        "_q",
        "_q_start",
        "_q_t_s",
        "_rate",
        "_w2",
        "_z3",
        "initialised",
    )

    def __init__(self, config: EstimatorConfig) -> None:
        self._cfg = config
        self._kf = KalmanFilter(dim_x=6, dim_z=3)
        self._kf.inv = small_inv
        self._F: FloatArray = np.eye(6)
        self._Q: FloatArray = np.zeros((6, 6))
        self._H3: FloatArray = np.zeros((3, 6))
        self._H3t: FloatArray = np.zeros((3, 6))
        self._H1: FloatArray = np.zeros((1, 6))
        self._R3: FloatArray = np.zeros((3, 3))
        self._z3: FloatArray = np.zeros((3, 1))
        self._w2: FloatArray = np.zeros((2, 1))
        self._q_t_s = -1.0
        self._q: Quat = QUAT_IDENTITY
        self._q_start: Quat = QUAT_IDENTITY
        self._pending_s = 0.0
        self._due_s = filter_update_due_s(config)
        self._bias: Vec3 = _ZERO3
        self._rate: Vec3 = _ZERO3
        self.initialised = False

    # --- state ---------------------------------------------------------------------------------------

    @property
    def q_enu_flu(self) -> Quat:
        """Attitude estimate at the latest gyro sample, body FLU → world ENU."""
        return self._q

    @property
    def rate_flu_rad_s(self) -> Vec3:
        """Last gyro sample minus the bias estimate [rad/s, FLU]."""
        return self._rate

    @property
    def gyro_bias_flu_rad_s(self) -> Vec3:
        """Gyro bias estimate [rad/s, FLU]."""
        return self._bias

    @property
    def pending_s(self) -> float:
        """Gyro time propagated since the covariance was last predicted [s]."""
        return self._pending_s

    def attitude_std_rad(self) -> Vec3:
        """√diag of the δθ covariance [rad, FLU], as of the last covariance prediction or update."""
        d = np.sqrt(np.diag(self._kf.P)[0:3]).tolist()
        return (d[0], d[1], d[2])

    def gyro_bias_std_rad_s(self) -> Vec3:
        """√diag of the gyro-bias covariance [rad/s, FLU], as of the last prediction or update."""
        d = np.sqrt(np.diag(self._kf.P)[3:6]).tolist()
        return (d[0], d[1], d[2])

    def reset(self) -> None:
        """Forget everything: uninitialised, identity attitude, zero bias."""
        self._kf.x = np.zeros((6, 1))
        self._kf.P = np.eye(6)
        self._set_q(QUAT_IDENTITY)
        self._bias = _ZERO3
        self._rate = _ZERO3
        self.initialised = False

    def initialise(self, q_enu_flu: Quat) -> None:
        """Start from ``q_enu_flu`` with the configured initial uncertainties and zero bias."""
        c = self._cfg
        self._set_q(quat_normalize(q_enu_flu))
        self._bias = _ZERO3
        self._rate = _ZERO3
        self._kf.x = np.zeros((6, 1))
        self._kf.P = np.diag(
            [
                c.init_tilt_std_rad**2,
                c.init_tilt_std_rad**2,
                c.init_yaw_std_rad**2,
                c.init_gyro_bias_std_rad_s**2,
                c.init_gyro_bias_std_rad_s**2,
                c.init_gyro_bias_std_rad_s**2,
            ]
        )
        self.initialised = True

    def _set_q(self, q: Quat) -> None:
        """Replace the nominal attitude (not by propagation): restarts the covariance interval, so
        only call it right after :meth:`flush` (or when the covariance is being reset)."""
        self._q = q
        self._q_start = q
        self._pending_s = 0.0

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
        if s > _SMALL_ANGLE_RAD:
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

    # --- propagation ------------------------------------------------------------------------------------

    def propagate(self, gyro_flu_rad_s: Vec3, dt_s: float) -> bool:
        """Integrate one gyro sample [rad/s, FLU] over ``dt_s`` [s] into the nominal attitude.

        Plain float arithmetic, every IMU sample; the covariance waits for :meth:`flush`. The
        quaternion is renormalised there (a product of unit quaternions drifts from unit norm only
        by rounding, ~1e-16 per sample).

        Returns:
            True when ``filter_update_interval_us`` of gyro time is pending: time to :meth:`flush`.
        """
        bx, by, bz = self._bias
        wx, wy, wz = gyro_flu_rad_s[0] - bx, gyro_flu_rad_s[1] - by, gyro_flu_rad_s[2] - bz
        self._rate = (wx, wy, wz)
        tx, ty, tz = wx * dt_s, wy * dt_s, wz * dt_s
        angle_sq = tx * tx + ty * ty + tz * tz
        if angle_sq > _SMALL_ANGLE_SQ:
            angle = math.sqrt(angle_sq)
            dw = math.cos(0.5 * angle)
            s = math.sin(0.5 * angle) / angle
        else:
            dw, s = 1.0, 0.5
        dx, dy, dz = tx * s, ty * s, tz * s
        qw, qx, qy, qz = self._q
        self._q = (
            qw * dw - qx * dx - qy * dy - qz * dz,
            qw * dx + qx * dw + qy * dz - qz * dy,
            qw * dy - qx * dz + qy * dw + qz * dx,
            qw * dz + qx * dy - qy * dx + qz * dw,
        )
        self._pending_s += dt_s
        return self._pending_s >= self._due_s

    def _set_noise(self, t_s: float) -> None:
        c = self._cfg
        Q = self._Q
        Q[0, 0] = Q[1, 1] = Q[2, 2] = c.gyro_noise_density_rad_s_sqrt_hz**2 * t_s
        Q[3, 3] = Q[4, 4] = Q[5, 5] = c.gyro_bias_rw_rad_s2_sqrt_hz**2 * t_s
        self._q_t_s = t_s

    def flush(self) -> None:
        """Predict the error covariance over everything propagated since the last call (filterpy
        ``predict`` with the interval's transition, see the module docstring); no-op if nothing was."""
        t_s = self._pending_s
        if t_s == 0.0:
            return
        qw, qx, qy, qz = self._q
        n = 1.0 / math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
        qw, qx, qy, qz = qw * n, qx * n, qy * n, qz * n
        sw, sx, sy, sz = self._q_start
        # Δq = q_start⁻¹ ⊗ q, sign chosen so that w ≥ 0 (the short way round)
        dw = sw * qw + sx * qx + sy * qy + sz * qz
        dx = sw * qx - sx * qw - sy * qz + sz * qy
        dy = sw * qy + sx * qz - sy * qw - sz * qx
        dz = sw * qz - sx * qy + sy * qx - sz * qw
        if dw < 0.0:
            dw, dx, dy, dz = -dw, -dx, -dy, -dz
        self._set_q((qw, qx, qy, qz))
        r = quat_to_matrix((dw, dx, dy, dz))
        hx, hy, hz = t_s * dx, t_s * dy, t_s * dz  # ½ T Δθ, with Δθ ≈ 2 vec(Δq)
        F = self._F
        # Φ_θθ = ΔRᵀ
        F[0, 0], F[0, 1], F[0, 2] = r[0], r[3], r[6]
        F[1, 0], F[1, 1], F[1, 2] = r[1], r[4], r[7]
        F[2, 0], F[2, 1], F[2, 2] = r[2], r[5], r[8]
        # Φ_θb = −T I + ½ T [Δθ]×
        F[0, 3], F[0, 4], F[0, 5] = -t_s, -hz, hy
        F[1, 3], F[1, 4], F[1, 5] = hz, -t_s, -hx
        F[2, 3], F[2, 4], F[2, 5] = -hy, hx, -t_s
        if t_s != self._q_t_s:
            self._set_noise(t_s)
        self._kf.predict(F=F, Q=self._Q)

    # --- measurement updates ------------------------------------------------------------------------------

    def _inject(self, dx: list[float]) -> None:
        """Move a fused error ``(δθ, δb_g)`` into the nominal state (the error state stays zero)."""
        qw, qx, qy, qz = self._q
        ex, ey, ez = 0.5 * dx[0], 0.5 * dx[1], 0.5 * dx[2]  # q ⊗ (1, ½δθ), then normalised
        w = qw - qx * ex - qy * ey - qz * ez
        x = qw * ex + qx + qy * ez - qz * ey
        y = qw * ey - qx * ez + qy + qz * ex
        z = qw * ez + qx * ey - qy * ex + qz
        n = 1.0 / math.sqrt(w * w + x * x + y * y + z * z)
        self._set_q((w * n, x * n, y * n, z * n))
        lim = self._cfg.gyro_bias_limit_rad_s
        b0, b1, b2 = self._bias[0] + dx[3], self._bias[1] + dx[4], self._bias[2] + dx[5]
        if not (-lim <= b0 <= lim and -lim <= b1 <= lim and -lim <= b2 <= lim):
            b0, b1, b2 = min(lim, max(-lim, b0)), min(lim, max(-lim, b1)), min(lim, max(-lim, b2))
        self._bias = (b0, b1, b2)

    def _inject_filter_state(self) -> None:
        """Inject the filterpy filter's ``x`` after an update and zero it again."""
        kf = self._kf
        self._inject(kf.x[:, 0].tolist())
        kf.x.fill(0.0)

    def _up_in_body(self) -> Vec3:
        """``R̂ᵀ ẑ``: world up in body coordinates (the third row of R̂)."""
        w, x, y, z = self._q
        return (2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y))

    def _up_in_body_array(self) -> FloatArray:
        """:meth:`_up_in_body` as a numpy vector."""
        return np.array(self._up_in_body())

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
