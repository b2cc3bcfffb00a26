"""Position and velocity: a linear Kalman filter (filterpy ``KalmanFilter``), loosely coupled.

State (8): position ``p`` [m, ENU], velocity ``v`` [m/s, ENU], accelerometer bias along body z
``b_az`` [m/s²], baro offset ``b_baro`` [m] (baro altitude − true altitude).

Prediction over ``dt`` with the input ``u = R̂ f − g ẑ`` [m/s², ENU] (the accelerometer rotated to
world with the attitude estimate, minus gravity) and ``ẑ_b = R̂ ẑ`` (body z in ENU)::

    v⁺ = v + (u − ẑ_b b_az) dt
    p⁺ = p + v dt + ½ (u − ẑ_b b_az) dt²

It runs at two rates, like PX4 EKF2's output predictor
(``src/modules/ekf2/EKF/output_predictor/output_predictor.cpp``, ``calculateOutputStates``) in front of
its down-sampled filter (``EKF2_PREDICT_US``):

* output, every IMU sample (:meth:`PositionKf.propagate`, plain floats): ``p``, ``v`` stepped by the
  model above from the filter state of the last filter update (with that state's ``b_az``);
* filter, once per interval ``T`` (:meth:`PositionKf.flush`, filterpy ``predict``): the per-sample
  steps composed over the interval, again linear in the state: ``F`` has ``T I`` in its p/v block and
  ``(−P_z, −V_z)`` in its ``b_az`` column, ``V_z = Σ ẑ_b dt``, ``P_z = Σ ẑ_b (½dt² + dt (T − t_k))``;
  ``B u = (Δp_u, Δv_u)`` the accumulated input. ``Δp_u``, ``Δv_u`` are taken from the output's own
  increments, so the state filterpy predicts *is* the per-sample output (to rounding) and the output
  does not jump at a filter update. ``V_z`` and ``P_z`` only enter the covariance coupling of
  ``b_az``; they are taken from body z at the start and the end of the interval, ``V_z = T z̄``,
  ``P_z = ½ T² z̄`` with ``z̄`` their mean (exact for a constant body z, off by a fraction ~(ωT)² of
  that coupling while turning at ω), so that the hot path does not carry them. Process noise
  over ``T``: white acceleration ``q [T³/3, T²/2; T²/2, T]``, exactly the composition of the
  per-sample terms, and the two bias random walks ``σ² T`` (their leak into p/v within one interval,
  of order ``σ² T²``, is left out).

Each filter update also records the interval's delta-velocity integrals in :attr:`PositionKf.history`
(GPS alignment, tilt aiding). Every fusion and reset first brings the filter up to the latest sample.

Measurements: GPS position ``p`` and velocity ``v`` (one update, each group gated separately) and
baro altitude ``p_z + b_baro``. The baro offset lets GPS own the absolute height while the baro
smooths it: a baro bias is absorbed by ``b_baro`` rather than fought.
"""

from __future__ import annotations

import math

import numpy as np
from filterpy.kalman import KalmanFilter

from autopilot.airframe import STANDARD_GRAVITY_M_S2
from autopilot.estimation._history import DeltaVelocityHistory
from autopilot.estimation._kalman import FloatArray, UpdateResult, gated_update, innovation_ratio, small_inv
from autopilot.estimation.config import EstimatorConfig, filter_update_due_s
from autopilot.rotation import QUAT_IDENTITY, Quat, Vec3

_N = 8
_IB = 6  # index of b_az
_IO = 7  # index of b_baro
_G = STANDARD_GRAVITY_M_S2
_ZERO3: Vec3 = (0.0, 0.0, 0.0)
_Q_CACHE_SIZE = 32


class PositionKf:
    """The loosely coupled position/velocity filter (see the module docstring for the model).

    Args:
        config: tuning; noise densities, limits and initial uncertainties are read from it.

    Attributes:
        history: the IMU's delta-velocity integrals at every filter update since the last
            :meth:`initialise` (bias-corrected with the filter's ``b_az``).
    """

    __slots__ = (
        "_B",
        "_F",
        "_H_baro",
        "_H_gps",
        "_Q",
        "_R_baro",
        "_R_gps",
        "_b_az",
        "_cfg",
        "_df",
        "_due_s",
        "_kf",
        "_p",
        "_p_f",
        "_pending_s",
        "_q_cache",
        "_q_last",
        "_q_t_s",
        "_t_us",
        "_u",
        "_v",
        "_v_f",
        "_z_baro",
        "_z_gps",
        "_z_start",
        "history",
        "initialised",
    )

    def __init__(self, config: EstimatorConfig) -> None:
        self._cfg = config
        self._kf = KalmanFilter(dim_x=_N, dim_z=6)
        self._kf.inv = small_inv
        self._F: FloatArray = np.eye(_N)
        self._B: FloatArray = np.zeros((_N, 6))
        self._B[0:6, 0:6] = np.eye(6)
        self._Q: FloatArray = np.zeros((_N, _N))
        self._u: FloatArray = np.zeros((6, 1))
        h_gps = np.zeros((6, _N))
        h_gps[0:6, 0:6] = np.eye(6)
        self._H_gps: dict[tuple[bool, bool], FloatArray] = {
            (True, True): h_gps,
            (True, False): h_gps[0:3].copy(),
            (False, True): h_gps[3:6].copy(),
        }
        self._R_gps: FloatArray = np.zeros((6, 6))
        self._z_gps: FloatArray = np.zeros((6, 1))
        self._H_baro: FloatArray = np.zeros((1, _N))
        self._H_baro[0, 2] = 1.0
        self._H_baro[0, _IO] = 1.0
        self._R_baro: FloatArray = np.zeros((1, 1))
        self._z_baro: FloatArray = np.zeros((1, 1))
        self._q_cache: dict[float, FloatArray] = {}
        self._q_t_s = -1.0
        self.history = DeltaVelocityHistory(round(config.gps_latency_max_s * 1e6))
        self._t_us = 0
        self._due_s = filter_update_due_s(config)
        self._q_last: Quat = QUAT_IDENTITY
        self._z_start: Vec3 | None = None
        self.initialised = False
        self._load()

    # --- state ---------------------------------------------------------------------------------------

    def _load(self) -> None:
        """Output := filter state (after an update, a reset or a filter update); new interval."""
        x: list[float] = self._kf.x[:, 0].tolist()
        self._p = self._p_f = (x[0], x[1], x[2])
        self._v = self._v_f = (x[3], x[4], x[5])
        self._b_az = x[_IB]
        self._pending_s = 0.0
        self._df = _ZERO3

    def _std(self, start: int) -> Vec3:
        d = np.sqrt(np.diag(self._kf.P)[start : start + 3]).tolist()
        return (d[0], d[1], d[2])

    @property
    def pos_enu_m(self) -> Vec3:
        """Position estimate at the latest IMU sample [m, ENU]."""
        return self._p

    @property
    def vel_enu_m_s(self) -> Vec3:
        """Velocity estimate at the latest IMU sample [m/s, ENU]."""
        return self._v

    @property
    def accel_bias_z_m_s2(self) -> float:
        """Accelerometer bias along body z [m/s²]."""
        return self._b_az

    @property
    def baro_offset_m(self) -> float:
        """Baro altitude minus true altitude [m]."""
        return float(self._kf.x[_IO, 0])

    @property
    def pending_s(self) -> float:
        """IMU time propagated since the last filter update [s]."""
        return self._pending_s

    def pos_std_enu_m(self) -> Vec3:
        """√diag of the position covariance [m, ENU], as of the last filter update or fusion."""
        return self._std(0)

    def vel_std_enu_m_s(self) -> Vec3:
        """√diag of the velocity covariance [m/s, ENU], as of the last filter update or fusion."""
        return self._std(3)

    def reset(self) -> None:
        """Forget everything (uninitialised)."""
        self._kf.x = np.zeros((_N, 1))
        self._kf.P = np.eye(_N)
        self.initialised = False
        self._z_start = None
        self._load()

    def initialise(
        self,
        t_us: int,
        pos_enu_m: Vec3,
        vel_enu_m_s: Vec3,
        baro_offset_m: float,
        pos_std_h_m: float,
        pos_std_v_m: float,
    ) -> None:
        """Align to a GPS fix at filter time ``t_us`` [µs]: position and velocity from it, biases as
        given with configured σ; the delta-velocity history restarts there."""
        c = self._cfg
        self._kf.x = np.array([[*pos_enu_m, *vel_enu_m_s, 0.0, baro_offset_m]]).T
        self._kf.P = np.diag(
            [
                pos_std_h_m**2,
                pos_std_h_m**2,
                pos_std_v_m**2,
                c.init_vel_std_m_s**2,
                c.init_vel_std_m_s**2,
                c.init_vel_std_m_s**2,
                c.init_accel_bias_std_m_s2**2,
                c.init_baro_offset_std_m**2,
            ]
        )
        self.initialised = True
        self._t_us = t_us
        self._z_start = None
        self.history.clear(t_us)
        self._load()

    def reset_to_gps(
        self, pos_enu_m: Vec3, vel_enu_m_s: Vec3, pos_std_h_m: float, pos_std_v_m: float, vel_std_m_s: float
    ) -> None:
        """Jump position and velocity to a GPS fix (a lasting change); their correlations are dropped."""
        self.flush()
        kf = self._kf
        P = kf.P.copy()
        P[0:6, :] = 0.0
        P[:, 0:6] = 0.0
        P[0, 0] = P[1, 1] = pos_std_h_m**2
        P[2, 2] = pos_std_v_m**2
        P[3, 3] = P[4, 4] = P[5, 5] = vel_std_m_s**2
        kf.P = P
        x = kf.x.copy()
        x[0:3, 0] = pos_enu_m
        x[3:6, 0] = vel_enu_m_s
        kf.x = x
        self._load()

    def set_baro_offset(self, baro_offset_m: float) -> None:
        """Set the baro offset state (first baro sample after a GPS alignment without one)."""
        self.flush()
        x = self._kf.x.copy()
        x[_IO, 0] = baro_offset_m
        self._kf.x = x
        self._load()

    # --- propagation ------------------------------------------------------------------------------------

    def propagate(self, t_us: int, accel_flu_m_s2: Vec3, q_enu_flu: Quat, dt_s: float) -> bool:
        """Step the output over one IMU sample: specific force [m/s², FLU] less the body-z bias,
        rotated to ENU with the attitude ``q_enu_flu`` (body FLU → world ENU), minus gravity, over
        ``dt_s`` [s] ending at ``t_us`` [µs]. Plain floats; filterpy waits for :meth:`flush`.

        Returns:
            True when ``filter_update_interval_us`` of IMU time is pending: time to :meth:`flush`.
        """
        qw, qx, qy, qz = q_enu_flu
        ax, ay, az = accel_flu_m_s2
        az -= self._b_az
        # u = R̂ f_c − g ẑ with the rotation written out: t = 2 q_v × f_c, R̂ f_c = f_c + w t + q_v × t
        tx = 2.0 * (qy * az - qz * ay)
        ty = 2.0 * (qz * ax - qx * az)
        tz = 2.0 * (qx * ay - qy * ax)
        ex = ax + qw * tx + (qy * tz - qz * ty)
        ey = ay + qw * ty + (qz * tx - qx * tz)
        ez = az + qw * tz + (qx * ty - qy * tx) - _G
        h = 0.5 * dt_s * dt_s
        px, py, pz = self._p
        vx, vy, vz = self._v
        self._p = (px + vx * dt_s + h * ex, py + vy * dt_s + h * ey, pz + vz * dt_s + h * ez)
        self._v = (vx + ex * dt_s, vy + ey * dt_s, vz + ez * dt_s)
        fx, fy, fz = self._df
        self._df = (fx + ax * dt_s, fy + ay * dt_s, fz + az * dt_s)
        self._q_last = q_enu_flu
        self._t_us = t_us
        self._pending_s += dt_s
        return self._pending_s >= self._due_s

    def _set_interval(self, t_s: float) -> None:
        """``F``'s p/v block and ``Q`` for an interval of ``t_s`` [s]; the few interval lengths that
        occur (whole IMU periods up to the filter interval) keep their ``Q`` in a cache."""
        F = self._F
        F[0, 3] = F[1, 4] = F[2, 5] = t_s
        Q = self._q_cache.get(t_s)
        if Q is None:
            c = self._cfg
            Q = np.zeros((_N, _N))
            qa = c.accel_noise_density_m_s2_sqrt_hz**2 + c.vel_process_noise_m_s2_sqrt_hz**2
            for i in range(3):
                Q[i, i] = qa * t_s**3 / 3.0
                Q[i, 3 + i] = Q[3 + i, i] = qa * t_s**2 / 2.0
                Q[3 + i, 3 + i] = qa * t_s
            Q[_IB, _IB] = c.accel_bias_rw_m_s3_sqrt_hz**2 * t_s
            Q[_IO, _IO] = c.baro_offset_rw_m_s_sqrt_hz**2 * t_s
            if len(self._q_cache) >= _Q_CACHE_SIZE:
                self._q_cache.clear()
            self._q_cache[t_s] = Q
        self._Q = Q
        self._q_t_s = t_s

    def flush(self) -> None:
        """Filter update: filterpy ``predict`` over everything propagated since the last one (see
        the module docstring), and a history entry at the latest sample; no-op if nothing was."""
        t_s = self._pending_s
        if t_s == 0.0:
            return
        if t_s != self._q_t_s:
            self._set_interval(t_s)
        b = self._b_az
        px, py, pz = self._p
        vx, vy, vz = self._v
        pfx, pfy, pfz = self._p_f
        vfx, vfy, vfz = self._v_f
        qw, qx, qy, qz = self._q_last
        z_end = (2.0 * (qx * qz + qw * qy), 2.0 * (qy * qz - qw * qx), 1.0 - 2.0 * (qx * qx + qy * qy))
        z0 = self._z_start or z_end
        self._z_start = z_end
        half_t = 0.5 * t_s
        sx, sy, sz = half_t * (z0[0] + z_end[0]), half_t * (z0[1] + z_end[1]), half_t * (z0[2] + z_end[2])
        F, u = self._F, self._u
        F[0, _IB], F[1, _IB], F[2, _IB] = -half_t * sx, -half_t * sy, -half_t * sz
        F[3, _IB], F[4, _IB], F[5, _IB] = -sx, -sy, -sz
        dvx, dvy, dvz = vx - vfx, vy - vfy, vz - vfz  # Σ (u − ẑ_b b_az) dt, exact
        # B u = (Δp_u, Δv_u) such that F x_f + B u is the output (p, v)
        u[0, 0] = px - pfx - vfx * t_s + half_t * sx * b
        u[1, 0] = py - pfy - vfy * t_s + half_t * sy * b
        u[2, 0] = pz - pfz - vfz * t_s + half_t * sz * b
        u[3, 0] = dvx + sx * b
        u[4, 0] = dvy + sy * b
        u[5, 0] = dvz + sz * b
        self._kf.predict(u=u, B=self._B, F=F, Q=self._Q)
        self.history.add(self._t_us, (dvx, dvy, dvz), self._df)
        self._load()

    # --- measurement updates ------------------------------------------------------------------------------

    def _clip_bias(self) -> None:
        lim = self._cfg.accel_bias_limit_m_s2
        x = self._kf.x
        b = float(x[_IB, 0])
        if abs(b) > lim:
            x[_IB, 0] = math.copysign(lim, b)

    def fuse_gps(
        self,
        pos_enu_m: Vec3,
        vel_enu_m_s: Vec3,
        pos_std_h_m: float,
        pos_std_v_m: float,
        vel_std_m_s: float,
        gate_sigma: float,
    ) -> tuple[UpdateResult, UpdateResult]:
        """Fuse a GPS fix: position and velocity gated as two groups, fused in one update.

        The full 6-axis update is made first and its innovation covariance (filterpy's ``S``)
        gates both groups; should a group fail, the update is rolled back and the other group alone
        is fused.

        Returns:
            ``(position result, velocity result)``; a group that fails its gate is left out.
        """
        self.flush()
        kf = self._kf
        z, R = self._z_gps, self._R_gps
        z[0:3, 0] = pos_enu_m
        z[3:6, 0] = vel_enu_m_s
        R[0, 0] = R[1, 1] = pos_std_h_m * pos_std_h_m
        R[2, 2] = pos_std_v_m * pos_std_v_m
        R[3, 3] = R[4, 4] = R[5, 5] = vel_std_m_s * vel_std_m_s
        x0, P0 = kf.x, kf.P
        kf.update(z, R=R, H=self._H_gps[True, True])
        y = kf.y[:, 0].tolist()
        s_diag = kf.S.diagonal().tolist()
        pos_ratio = innovation_ratio(y[0:3], s_diag[0:3])
        vel_ratio = innovation_ratio(y[3:6], s_diag[3:6])
        pos_ok, vel_ok = pos_ratio <= gate_sigma, vel_ratio <= gate_sigma
        if not (pos_ok and vel_ok):
            kf.x, kf.P = x0, P0
            if pos_ok:
                kf.update(z[0:3], R=R[0:3, 0:3], H=self._H_gps[True, False])
            elif vel_ok:
                kf.update(z[3:6], R=R[3:6, 3:6], H=self._H_gps[False, True])
        if pos_ok or vel_ok:
            self._clip_bias()
        self._load()
        return (
            UpdateResult(pos_ok, (y[0], y[1], y[2]), pos_ratio),
            UpdateResult(vel_ok, (y[3], y[4], y[5]), vel_ratio),
        )

    def fuse_baro(self, baro_alt_m: float, sigma_m: float, gate_sigma: float) -> UpdateResult:
        """Fuse a baro altitude relative to the origin [m] with 1σ ``sigma_m``."""
        self.flush()
        self._z_baro[0, 0] = baro_alt_m
        self._R_baro[0, 0] = sigma_m * sigma_m
        result = gated_update(self._kf, self._z_baro, self._H_baro, self._R_baro, gate_sigma)
        if result.accepted:
            self._clip_bias()
            self._load()
        return result
