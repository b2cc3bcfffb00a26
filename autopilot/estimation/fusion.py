"""The estimator's measurement updates: each sensor's gate, its record and its way out of the gate.

:class:`SensorFusion` is the part of :class:`~autopilot.estimation.estimator.Estimator` that fuses a
checked sample into the filters; the estimator validates and times the samples, owns the filters and
the origin, and calls these methods. The wiring (each arrow is a filterpy update):

* accelerometer: every ``accel_fusion_interval_us`` a gravity-direction update of the MEKF,
  down-weighted by the estimated manoeuvre acceleration and skipped above ``accel_gate_m_s2``.
* Magnetometer: every ``mag_fusion_interval_us`` a heading update against the tilted-dipole field at
  the origin (:func:`autopilot.environment.earth_field_enu_gauss`), the same model the plant uses.
* Barometer: ``isa_altitude_m(p̄) − origin altitude`` with ``p̄`` the pressure averaged over
  ``baro_fusion_interval_us`` (carried from the samples' mean time to the fusion time with the
  vertical velocity), fused as ``p_z + b_baro``.
* GPS: position and velocity updates of the position KF, the fix carried from its timestamp to the
  filter time with the IMU's delta-velocity history; and every ``tilt_aid_window_s`` the
  IMU-vs-GPS delta-velocity residual as a tilt measurement of the MEKF (what makes tilt observable
  while manoeuvring).

Every gate has a way out: a sensor rejected for longer than its timeout re-aligns its part of the
state (tilt to the accelerometer, yaw to the magnetometer, position/velocity to GPS, or a widened
tilt covariance for the tilt aiding), so an error the gate let grow cannot lock itself in.
"""

from __future__ import annotations

import math

from autopilot.airframe import STANDARD_GRAVITY_M_S2
from autopilot.environment import isa_altitude_m
from autopilot.estimation._history import Integrals
from autopilot.estimation._kalman import UpdateResult
from autopilot.estimation.attitude import AttitudeMekf
from autopilot.estimation.config import EstimatorConfig
from autopilot.estimation.position import PositionKf
from autopilot.estimation.status import ZERO3, StatusBook
from autopilot.rotation import Vec3

_G = STANDARD_GRAVITY_M_S2

_PendingFix = tuple[int, Vec3, Vec3, float, float]
"""A GPS fix waiting for the next filter update: ``(timestamp [µs], position [m, ENU], velocity
[m/s, ENU], horizontal σ [m], vertical σ [m])``."""


class SensorFusion:
    """Gated updates of the estimator's filters, with the state each sensor's fusion keeps.

    The filters, the tuning, the status book, the filter time and the magnetic reference belong to
    the :class:`~autopilot.estimation.estimator.Estimator` (annotated below, read here).
    """

    __slots__ = (
        "_a_kin_h_m_s2",
        "_a_kin_t_us",
        "_accel_reject_since_us",
        "_aid_c0",
        "_aid_reject_since_us",
        "_aid_t0_us",
        "_aid_v0_enu",
        "_baro_last_fusion_us",
        "_baro_n",
        "_baro_sum_hpa",
        "_baro_sum_t_us",
        "_gps_last_valid_us",
        "_gps_pending",
        "_gps_pos_reject_since_us",
        "_gps_vel_reject_since_us",
        "_last_mag_fusion_us",
        "_mag_reject_since_us",
    )

    _cfg: EstimatorConfig
    _att: AttitudeMekf
    _pos: PositionKf
    _book: StatusBook
    _t_us: int | None
    _mag_ref_heading_rad: float
    _mag_ref_strength_gauss: float

    def _clear_fusion(self) -> None:
        """The fusion state back to its initial values (the filters untouched)."""
        self._last_mag_fusion_us: int | None = None
        self._baro_last_fusion_us: int | None = None
        self._baro_sum_hpa = 0.0
        self._baro_sum_t_us = 0
        self._baro_n = 0
        self._gps_pos_reject_since_us: int | None = None
        self._gps_last_valid_us: int | None = None
        self._gps_pending: _PendingFix | None = None
        self._gps_vel_reject_since_us: int | None = None
        self._accel_reject_since_us: int | None = None
        self._mag_reject_since_us: int | None = None
        self._a_kin_h_m_s2 = 0.0
        self._a_kin_t_us: int | None = None
        self._aid_t0_us: int | None = None
        self._aid_reject_since_us: int | None = None
        self._aid_c0: Integrals | None = None
        self._aid_v0_enu: Vec3 = ZERO3

    def _fuse_gravity(self, accel_flu: Vec3, t_us: int) -> None:
        """Gravity-direction update, weighted by the manoeuvre estimate (see ``accel_gate_m_s2``)."""
        cfg, book = self._cfg, self._book
        norm = math.sqrt(accel_flu[0] ** 2 + accel_flu[1] ** 2 + accel_flu[2] ** 2)
        manoeuvre = abs(norm - _G)
        t_kin = self._a_kin_t_us
        if t_kin is not None and (t_us - t_kin) * 1e-6 <= cfg.tilt_aid_max_span_s:
            manoeuvre = max(manoeuvre, self._a_kin_h_m_s2)
            base = cfg.accel_dir_noise_rad
        else:
            base = cfg.accel_dir_noise_unaided_rad
        if manoeuvre > cfg.accel_gate_m_s2:
            book.accel_skipped_manoeuvre += 1
            return
        sigma = base + cfg.accel_manoeuvre_noise_gain * manoeuvre / _G
        result = self._att.fuse_gravity(accel_flu, sigma, cfg.innovation_gate_sigma)
        if result is None:
            return
        i = result.innovation
        book.accel_innovation_flu = (i[0], i[1], i[2])
        book.accel_test_ratio = result.test_ratio
        if result.accepted:
            book.accel_fused += 1
            self._accel_reject_since_us = None
            return
        book.accel_rejected += 1
        since = self._accel_reject_since_us
        if since is None:
            self._accel_reject_since_us = t_us
        elif t_us - since >= cfg.accel_reset_timeout_us and self._att.realign_tilt(accel_flu):
            book.accel_resets += 1
            self._accel_reject_since_us = None

    def _fuse_mag(self, t_us: int, mag: Vec3) -> None:
        """Heading update of an aligned attitude with a valid sample ``mag`` [gauss, FLU] of time
        ``t_us`` [µs]: once per ``mag_fusion_interval_us``, skipped when ``|B|`` is implausible."""
        att, book, cfg = self._att, self._book, self._cfg
        last = self._last_mag_fusion_us
        if last is not None and t_us - last < cfg.mag_fusion_interval_us:
            return
        self._last_mag_fusion_us = t_us
        strength = math.sqrt(mag[0] ** 2 + mag[1] ** 2 + mag[2] ** 2)
        ref = self._mag_ref_strength_gauss
        if abs(strength - ref) > cfg.mag_strength_gate_frac * ref:
            book.mag_skipped_disturbed += 1
            return
        result = att.fuse_heading(mag, self._mag_ref_heading_rad, cfg.innovation_gate_sigma)
        if result is None:
            return
        book.mag_innovation_rad = result.innovation[0]
        book.mag_test_ratio = result.test_ratio
        if result.accepted:
            book.mag_fused += 1
            self._mag_reject_since_us = None
            return
        book.mag_rejected += 1
        since = self._mag_reject_since_us
        if since is None:
            self._mag_reject_since_us = t_us
        elif t_us - since >= cfg.mag_reset_timeout_us:
            att.realign_heading(result.innovation[0])
            book.mag_resets += 1
            self._mag_reject_since_us = None

    def _fuse_baro(self, t_us: int, p: float, origin: tuple[float, float, float]) -> None:
        """Average the pressure ``p`` [hPa] of time ``t_us`` [µs]; once per ``baro_fusion_interval_us``,
        fuse the mean's altitude above the ``origin`` (lat [deg], lon [deg], alt [m AMSL])."""
        pos, book = self._pos, self._book
        self._baro_sum_hpa += p
        self._baro_sum_t_us += t_us
        self._baro_n += 1
        last = self._baro_last_fusion_us
        if last is None:
            self._baro_last_fusion_us = t_us
            last = t_us
        cfg = self._cfg
        if t_us - last < cfg.baro_fusion_interval_us:
            return
        n = self._baro_n
        # the mean is the altitude at the samples' mean time: carry it to now with the vertical velocity
        lag_s = (t_us - self._baro_sum_t_us / n) * 1e-6
        mean = isa_altitude_m(self._baro_sum_hpa / n) - origin[2] + pos.vel_enu_m_s[2] * lag_s
        self._baro_sum_hpa, self._baro_sum_t_us, self._baro_n = 0.0, 0, 0
        self._baro_last_fusion_us = t_us
        if self._gps_pending is not None:  # this filter update fuses the waiting fix first
            pos.flush()
            self._fuse_pending_gps()
        result = pos.fuse_baro(mean, cfg.baro_noise_m / math.sqrt(n), cfg.innovation_gate_sigma)
        book.baro_innovation_m = result.innovation[0]
        book.baro_test_ratio = result.test_ratio
        if result.accepted:
            book.baro_fused += 1
        else:
            book.baro_rejected += 1

    def _fuse_pending_gps(self) -> None:
        """Fuse the fix waiting for a filter update; the position filter has just been predicted to
        the latest IMU sample (its delta-velocity history included)."""
        pending = self._gps_pending
        if pending is None:
            return
        self._gps_pending = None
        t_gps, gps_pos_enu, gps_vel_enu, std_h, std_v = pending
        book, cfg, pos = self._book, self._cfg, self._pos
        t_now = self._t_us
        assert t_now is not None
        lag_s = max(0, t_now - t_gps) * 1e-6
        hist = pos.history
        c_gps = hist.at(t_gps)
        if lag_s > cfg.gps_latency_max_s or c_gps is None:
            book.gps_stale += 1
            return
        last_valid = self._gps_last_valid_us
        self._gps_last_valid_us = t_gps
        after_outage = last_valid is not None and (t_gps - last_valid) * 1e-6 > cfg.gps_outage_reset_s
        # propagate the fix from its timestamp to the filter time with the IMU's delta-velocity
        c_now = hist.latest
        dvx, dvy, dvz = c_now[0] - c_gps[0], c_now[1] - c_gps[1], c_now[2] - c_gps[2]
        vel_enu = (gps_vel_enu[0] + dvx, gps_vel_enu[1] + dvy, gps_vel_enu[2] + dvz)
        pos_enu = (
            gps_pos_enu[0] + (gps_vel_enu[0] + 0.5 * dvx) * lag_s,
            gps_pos_enu[1] + (gps_vel_enu[1] + 0.5 * dvy) * lag_s,
            gps_pos_enu[2] + (gps_vel_enu[2] + 0.5 * dvz) * lag_s,
        )
        res_pos, res_vel = pos.fuse_gps(
            pos_enu, vel_enu, std_h, std_v, cfg.gps_vel_noise_m_s, cfg.innovation_gate_sigma
        )
        self._record_gps(res_pos, res_vel)
        if res_pos.accepted:
            self._gps_pos_reject_since_us = None
        elif self._gps_pos_reject_since_us is None:
            self._gps_pos_reject_since_us = t_gps
        if res_vel.accepted:
            self._gps_vel_reject_since_us = None
        elif self._gps_vel_reject_since_us is None:
            self._gps_vel_reject_since_us = t_gps
        timeout = cfg.gps_reset_timeout_us
        pos_since, vel_since = self._gps_pos_reject_since_us, self._gps_vel_reject_since_us
        rejected = not (res_pos.accepted and res_vel.accepted)
        if (
            (pos_since is not None and t_gps - pos_since >= timeout)
            or (vel_since is not None and t_gps - vel_since >= timeout)
            or (after_outage and rejected)
        ):
            pos.reset_to_gps(pos_enu, vel_enu, std_h, std_v, cfg.gps_vel_noise_m_s)
            book.gps_resets += 1
            self._gps_pos_reject_since_us = self._gps_vel_reject_since_us = None
        # independent of the position filter's velocity (and of its gate): its own gate decides
        self._tilt_aid(t_gps, c_gps, gps_vel_enu)

    def _record_gps(self, res_pos: UpdateResult, res_vel: UpdateResult) -> None:
        book = self._book
        p, v = res_pos.innovation, res_vel.innovation
        book.gps_pos_innovation_enu_m = (p[0], p[1], p[2])
        book.gps_vel_innovation_enu_m_s = (v[0], v[1], v[2])
        book.gps_pos_test_ratio = res_pos.test_ratio
        book.gps_vel_test_ratio = res_vel.test_ratio
        if res_pos.accepted or res_vel.accepted:
            book.gps_fused += 1
        if not res_pos.accepted:
            book.gps_pos_rejected += 1
        if not res_vel.accepted:
            book.gps_vel_rejected += 1

    def _tilt_aid(self, t_gps_us: int, c_gps: Integrals, gps_vel_enu: Vec3) -> None:
        """Close a tilt-aiding window at a GPS fix: fuse ``(Δv_imu − Δv_gps)/T`` into the MEKF.

        Both delta-velocities span exactly the GPS timestamps ``[t0, t]``: the IMU's from the
        interpolated history, the GPS's as the difference of the two fixes' velocities.
        """
        cfg, book = self._cfg, self._book
        t0, c0 = self._aid_t0_us, self._aid_c0
        if t0 is None or c0 is None:
            self._start_tilt_aid(t_gps_us, c_gps, gps_vel_enu)
            return
        span_s = (t_gps_us - t0) * 1e-6
        if span_s < cfg.tilt_aid_window_s:
            return
        v0 = self._aid_v0_enu
        self._start_tilt_aid(t_gps_us, c_gps, gps_vel_enu)
        if span_s > cfg.tilt_aid_max_span_s:
            return
        inv = 1.0 / span_s
        dvg = (gps_vel_enu[0] - v0[0], gps_vel_enu[1] - v0[1], gps_vel_enu[2] - v0[2])
        residual = (
            (c_gps[0] - c0[0] - dvg[0]) * inv,
            (c_gps[1] - c0[1] - dvg[1]) * inv,
            (c_gps[2] - c0[2] - dvg[2]) * inv,
        )
        mean_f = ((c_gps[3] - c0[3]) * inv, (c_gps[4] - c0[4]) * inv, (c_gps[5] - c0[5]) * inv)
        self._a_kin_h_m_s2 = math.hypot(dvg[0], dvg[1]) * inv
        self._a_kin_t_us = self._t_us
        sigma = math.sqrt(
            2.0 * cfg.gps_vel_noise_m_s**2 * inv * inv
            + cfg.accel_noise_density_m_s2_sqrt_hz**2 * inv
            + cfg.tilt_aid_extra_noise_m_s2**2
        )
        result = self._att.fuse_tilt_aid(residual, mean_f, sigma, cfg.innovation_gate_sigma)
        i = result.innovation
        book.tilt_aid_innovation_enu_m_s2 = (i[0], i[1], i[2])
        book.tilt_aid_test_ratio = result.test_ratio
        if result.accepted:
            book.tilt_aid_fused += 1
            self._aid_reject_since_us = None
            return
        book.tilt_aid_rejected += 1
        since = self._aid_reject_since_us
        if since is None:
            self._aid_reject_since_us = t_gps_us
        elif t_gps_us - since >= cfg.tilt_aid_reset_timeout_us:
            self._att.widen_tilt()
            book.tilt_aid_resets += 1
            self._aid_reject_since_us = None

    def _start_tilt_aid(self, t_gps_us: int, c_gps: Integrals, gps_vel_enu: Vec3) -> None:
        self._aid_t0_us = t_gps_us
        self._aid_c0 = c_gps
        self._aid_v0_enu = gps_vel_enu
