"""The attitude MEKF's state and time update: nominal attitude and gyro bias, the filterpy error
covariance and its prediction, and the injection of a fused error (:class:`AttitudeCore`).

The measurement updates and re-alignments are in :mod:`autopilot.estimation.attitude`.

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

After a fused update the error is injected into the nominal state and the error state reset to zero
(the covariance reset Jacobian ``I − ½[δθ]×`` is taken as identity: δθ is small).
"""

from __future__ import annotations

import math

import numpy as np
from filterpy.kalman import KalmanFilter

from autopilot.estimation._kalman import FloatArray, small_inv
from autopilot.estimation.config import EstimatorConfig, filter_update_due_s
from autopilot.rotation import QUAT_IDENTITY, Quat, Vec3, quat_normalize, quat_to_matrix

_ZERO3: Vec3 = (0.0, 0.0, 0.0)
SMALL_ANGLE_RAD = 1e-9  # below this a rotation is taken as its first-order (small-angle) form
_SMALL_ANGLE_SQ = SMALL_ANGLE_RAD * SMALL_ANGLE_RAD


class AttitudeCore:
    """The state and time update of the attitude MEKF (:class:`~autopilot.estimation.attitude.AttitudeMekf`).

    The nominal attitude moves with every :meth:`propagate`; the error covariance is predicted by
    :meth:`flush`, which the caller runs once per filter interval. :meth:`_inject` moves a fused
    error into the nominal state.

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

    # --- injection of a fused error -------------------------------------------------------------------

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
