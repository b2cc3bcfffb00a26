"""Position and velocity: a linear Kalman filter (filterpy ``KalmanFilter``), loosely coupled.

State (8): position ``p`` [m, ENU], velocity ``v`` [m/s, ENU], accelerometer bias along body z
``b_az`` [m/s²], baro offset ``b_baro`` [m] (baro altitude − true altitude).

Prediction over ``dt`` with the input ``u = R̂ f − g ẑ`` [m/s², ENU] (the accelerometer rotated to
world with the attitude estimate, minus gravity) and ``ẑ_b = R̂ ẑ`` (body z in ENU)::

    v⁺ = v + (u − ẑ_b b_az) dt
    p⁺ = p + v dt + ½ (u − ẑ_b b_az) dt²

The model is linear in the state (``R̂`` is an input), so the transition matrix only changes its
``b_az`` column each step. Process noise: white acceleration (accelerometer density plus a model
term) on p/v, random walks on both biases.

Measurements: GPS position ``p`` and velocity ``v`` (one update, each group gated separately) and
baro altitude ``p_z + b_baro``. The baro offset lets GPS own the absolute height while the baro
smooths it: a baro bias is absorbed by ``b_baro`` rather than fought.
"""

from __future__ import annotations

import math

import numpy as np
from filterpy.kalman import KalmanFilter

from autopilot.estimation._kalman import FloatArray, UpdateResult, gated_update
from autopilot.estimation.config import EstimatorConfig
from autopilot.rotation import Vec3

_N = 8
_IB = 6  # index of b_az
_IO = 7  # index of b_baro


class PositionKf:
    """The loosely coupled position/velocity filter (see the module docstring for the model).

    Args:
        config: tuning; noise densities, limits and initial uncertainties are read from it.
    """

    __slots__ = (
        "_B",
        "_F",
        "_H_baro",
        "_H_gps",
        "_Q",
        "_R_baro",
        "_R_gps",
        "_cfg",
        "_dt_cached_s",
        "_kf",
        "_u",
        "_z_baro",
        "_z_gps",
        "initialised",
    )

    def __init__(self, config: EstimatorConfig) -> None:
        self._cfg = config
        self._kf = KalmanFilter(dim_x=_N, dim_z=6)
        self._F: FloatArray = np.eye(_N)
        self._B: FloatArray = np.zeros((_N, 3))
        self._Q: FloatArray = np.zeros((_N, _N))
        self._u: FloatArray = np.zeros((3, 1))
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
        self._dt_cached_s = -1.0
        self.initialised = False

    # --- state ---------------------------------------------------------------------------------------

    def _vec(self, start: int) -> Vec3:
        v = self._kf.x[start : start + 3, 0].tolist()
        return (v[0], v[1], v[2])

    def _std(self, start: int) -> Vec3:
        d = np.sqrt(np.diag(self._kf.P)[start : start + 3]).tolist()
        return (d[0], d[1], d[2])

    @property
    def pos_enu_m(self) -> Vec3:
        """Position estimate [m, ENU]."""
        return self._vec(0)

    @property
    def vel_enu_m_s(self) -> Vec3:
        """Velocity estimate [m/s, ENU]."""
        return self._vec(3)

    @property
    def accel_bias_z_m_s2(self) -> float:
        """Accelerometer bias along body z [m/s²]."""
        return float(self._kf.x[_IB, 0])

    @property
    def baro_offset_m(self) -> float:
        """Baro altitude minus true altitude [m]."""
        return float(self._kf.x[_IO, 0])

    def pos_std_enu_m(self) -> Vec3:
        """√diag of the position covariance [m, ENU]."""
        return self._std(0)

    def vel_std_enu_m_s(self) -> Vec3:
        """√diag of the velocity covariance [m/s, ENU]."""
        return self._std(3)

    def reset(self) -> None:
        """Forget everything (uninitialised)."""
        self._kf.x = np.zeros((_N, 1))
        self._kf.P = np.eye(_N)
        self._dt_cached_s = -1.0
        self.initialised = False

    def initialise(
        self,
        pos_enu_m: Vec3,
        vel_enu_m_s: Vec3,
        baro_offset_m: float,
        pos_std_h_m: float,
        pos_std_v_m: float,
    ) -> None:
        """Align to a GPS fix: position and velocity from it, biases as given with configured σ."""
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

    def reset_to_gps(
        self, pos_enu_m: Vec3, vel_enu_m_s: Vec3, pos_std_h_m: float, pos_std_v_m: float, vel_std_m_s: float
    ) -> None:
        """Jump position and velocity to a GPS fix (a lasting change); their correlations are dropped."""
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

    def set_baro_offset(self, baro_offset_m: float) -> None:
        """Set the baro offset state (first baro sample after a GPS alignment without one)."""
        x = self._kf.x.copy()
        x[_IO, 0] = baro_offset_m
        self._kf.x = x

    # --- propagation ------------------------------------------------------------------------------------

    def _set_dt(self, dt_s: float) -> None:
        c = self._cfg
        F, B, Q = self._F, self._B, self._Q
        half_dt2 = 0.5 * dt_s * dt_s
        for i in range(3):
            F[i, 3 + i] = dt_s
            B[i, i] = half_dt2
            B[3 + i, i] = dt_s
        qa = c.accel_noise_density_m_s2_sqrt_hz**2 + c.vel_process_noise_m_s2_sqrt_hz**2
        for i in range(3):
            Q[i, i] = qa * dt_s**3 / 3.0
            Q[i, 3 + i] = Q[3 + i, i] = qa * dt_s**2 / 2.0
            Q[3 + i, 3 + i] = qa * dt_s
        Q[_IB, _IB] = c.accel_bias_rw_m_s3_sqrt_hz**2 * dt_s
        Q[_IO, _IO] = c.baro_offset_rw_m_s_sqrt_hz**2 * dt_s
        self._dt_cached_s = dt_s

    def predict(self, acc_enu_m_s2: Vec3, body_z_enu: Vec3, dt_s: float) -> None:
        """Propagate over ``dt_s`` [s] with ``u = R̂ f − g ẑ`` [m/s², ENU] and ``ẑ_b = R̂ ẑ`` [ENU]."""
        if dt_s != self._dt_cached_s:
            self._set_dt(dt_s)
        F, u = self._F, self._u
        half_dt2 = 0.5 * dt_s * dt_s
        zx, zy, zz = body_z_enu
        F[0, _IB], F[1, _IB], F[2, _IB] = -half_dt2 * zx, -half_dt2 * zy, -half_dt2 * zz
        F[3, _IB], F[4, _IB], F[5, _IB] = -dt_s * zx, -dt_s * zy, -dt_s * zz
        u[0, 0], u[1, 0], u[2, 0] = acc_enu_m_s2
        self._kf.predict(u=u, B=self._B, F=F, Q=self._Q)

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

        Returns:
            ``(position result, velocity result)``; a group that fails its gate is left out.
        """
        kf = self._kf
        z, R = self._z_gps, self._R_gps
        z[0:3, 0] = pos_enu_m
        z[3:6, 0] = vel_enu_m_s
        R[0, 0] = R[1, 1] = pos_std_h_m * pos_std_h_m
        R[2, 2] = pos_std_v_m * pos_std_v_m
        R[3, 3] = R[4, 4] = R[5, 5] = vel_std_m_s * vel_std_m_s
        x, P = kf.x, kf.P
        y = (z - x[0:6]).ravel().tolist()
        s_diag = (np.diag(P)[0:6] + np.diag(R)).tolist()
        ratios = [abs(yi) / math.sqrt(si) for yi, si in zip(y, s_diag, strict=True)]
        pos_ratio, vel_ratio = max(ratios[0:3]), max(ratios[3:6])
        pos_ok, vel_ok = pos_ratio <= gate_sigma, vel_ratio <= gate_sigma
        if pos_ok and vel_ok:
            kf.update(z, R=R, H=self._H_gps[True, True])
        elif pos_ok:
            kf.update(z[0:3], R=R[0:3, 0:3], H=self._H_gps[True, False])
        elif vel_ok:
            kf.update(z[3:6], R=R[3:6, 3:6], H=self._H_gps[False, True])
        if pos_ok or vel_ok:
            self._clip_bias()
        return (
            UpdateResult(pos_ok, (y[0], y[1], y[2]), pos_ratio),
            UpdateResult(vel_ok, (y[3], y[4], y[5]), vel_ratio),
        )

    def fuse_baro(self, baro_alt_m: float, sigma_m: float, gate_sigma: float) -> UpdateResult:
        """Fuse a baro altitude relative to the origin [m] with 1σ ``sigma_m``."""
        self._z_baro[0, 0] = baro_alt_m
        self._R_baro[0, 0] = sigma_m * sigma_m
        result = gated_update(self._kf, self._z_baro, self._H_baro, self._R_baro, gate_sigma)
        if result.accepted:
            self._clip_bias()
        return result
