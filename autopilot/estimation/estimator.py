"""The estimator: sensor samples in, :class:`~autopilot.messages.VehicleState` out.

Pure: no clock, no I/O. Time enters only as the samples' ``timestamp_us``; the filter time is that of
the last IMU sample. Magnetometer and baro samples are fused at the filter time they arrive at; a GPS
fix waits for the next filter update and is then carried from its own timestamp to the filter time
with the IMU's delta-velocity history (so delivery latency up to ``gps_latency_max_s`` costs little),
not by re-running the filter.

Two rates, after PX4 EKF2 (IMU down-sampling to the ``EKF2_PREDICT_US`` filter period,
``src/modules/ekf2/EKF/imu_down_sampler/imu_down_sampler.cpp``; output at IMU rate,
``src/modules/ekf2/EKF/output_predictor/output_predictor.cpp``): every IMU sample moves the nominal
attitude (gyro, bias-corrected) and the output position/velocity (accelerometer rotated to ENU) in
plain floats, and :meth:`Estimator.state` returns those, current to the latest sample; the filterpy
``predict`` of both filters runs once per ``filter_update_interval_us`` on the accumulated interval
(and before any fusion), where its state agrees with the output, so the output only moves by what
the corrections move it. See :mod:`~autopilot.estimation.attitude` and
:mod:`~autopilot.estimation.position` for the interval models.

Wiring (each arrow is a filterpy predict or update):

* IMU (every sample): nominal attitude and output position/velocity integration; every
  ``filter_update_interval_us`` the attitude MEKF covariance prediction and the position KF
  prediction (with the accelerometer rotated to ENU with the attitude estimate, minus gravity); every
  ``accel_fusion_interval_us`` a gravity-direction update of the MEKF, down-weighted by the
  estimated manoeuvre acceleration and skipped above ``accel_gate_m_s2``.
* Magnetometer: every ``mag_fusion_interval_us`` a heading update against the tilted-dipole field at
  the origin (:func:`autopilot.environment.earth_field_enu_gauss`), the same model the plant uses.
* Barometer: ``isa_altitude_m(p̄) − origin altitude`` with ``p̄`` the pressure averaged over
  ``baro_fusion_interval_us`` (carried from the samples' mean time to the fusion time with the
  vertical velocity), fused as ``p_z + b_baro``.
* GPS: geodetic → local ENU about the origin (:class:`~autopilot.estimation._enu.LocalEnu`, the
  steps of ``pymap3d.geodetic2enu`` in scalar arithmetic); position and velocity
  updates of the position KF; and every ``tilt_aid_window_s`` the IMU-vs-GPS delta-velocity residual
  as a tilt measurement of the MEKF (what makes tilt observable while manoeuvring).

A controller that wants the output before the filter work can split :meth:`Estimator.on_imu` into
:meth:`Estimator.propagate_imu` (read :meth:`Estimator.state` now, act) and
:meth:`Estimator.run_filters` (the predictions and fusions the sample made due); the autopilot does
this to keep the filter off the sensor-to-actuator path. Either way the filter runs the same
sequence of operations.

Every gate has a way out: a sensor rejected for longer than its timeout re-aligns its part of the
state (tilt to the accelerometer, yaw to the magnetometer, position/velocity to GPS, or a widened
tilt covariance for the tilt aiding), so an error the gate let grow cannot lock itself in.

The origin is set with :meth:`Estimator.set_origin` or, failing that, taken from the first fix. Until
one is known the magnetic reference is the field at ``mag_reference_*`` (the SITL home); when the
origin arrives, the attitude is turned by the change in reference declination.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from autopilot.airframe import STANDARD_GRAVITY_M_S2
from autopilot.environment import earth_field_enu_gauss, isa_altitude_m
from autopilot.estimation._enu import LocalEnu
from autopilot.estimation._history import Integrals
from autopilot.estimation._kalman import UpdateResult
from autopilot.estimation.attitude import AttitudeMekf, align_triad
from autopilot.estimation.config import EstimatorConfig
from autopilot.estimation.position import PositionKf
from autopilot.estimation.status import EstimatorStatus
from autopilot.messages import BaroSample, GpsSample, ImuSample, MagSample, VehicleState
from autopilot.rotation import Vec3

_G = STANDARD_GRAVITY_M_S2
_ZERO3: Vec3 = (0.0, 0.0, 0.0)
_LAT_LIMIT_DEG = 90.0
_LON_LIMIT_DEG = 180.0


_PendingFix = tuple[int, Vec3, Vec3, float, float]
"""A GPS fix waiting for the next filter update: ``(timestamp [µs], position [m, ENU], velocity
[m/s, ENU], horizontal σ [m], vertical σ [m])``."""


def _finite3(v: Vec3) -> bool:
    return math.isfinite(v[0]) and math.isfinite(v[1]) and math.isfinite(v[2])


@dataclass(slots=True)
class _Book:
    """Mutable record of innovations and counters; :meth:`Estimator.status` freezes it."""

    accel_innovation_flu: Vec3 = _ZERO3
    mag_innovation_rad: float = 0.0
    tilt_aid_innovation_enu_m_s2: Vec3 = _ZERO3
    gps_pos_innovation_enu_m: Vec3 = _ZERO3
    gps_vel_innovation_enu_m_s: Vec3 = _ZERO3
    baro_innovation_m: float = 0.0
    accel_test_ratio: float = 0.0
    mag_test_ratio: float = 0.0
    tilt_aid_test_ratio: float = 0.0
    gps_pos_test_ratio: float = 0.0
    gps_vel_test_ratio: float = 0.0
    baro_test_ratio: float = 0.0
    accel_fused: int = 0
    mag_fused: int = 0
    tilt_aid_fused: int = 0
    gps_fused: int = 0
    baro_fused: int = 0
    accel_rejected: int = 0
    mag_rejected: int = 0
    tilt_aid_rejected: int = 0
    gps_pos_rejected: int = 0
    gps_vel_rejected: int = 0
    baro_rejected: int = 0
    accel_skipped_manoeuvre: int = 0
    mag_skipped_disturbed: int = 0
    gps_no_fix: int = 0
    gps_stale: int = 0
    accel_resets: int = 0
    tilt_aid_resets: int = 0
    mag_resets: int = 0
    gps_resets: int = 0
    imu_invalid: int = 0
    mag_invalid: int = 0
    baro_invalid: int = 0
    gps_invalid: int = 0


class Estimator:
    """Attitude MEKF + position/velocity KF behind four sensor callbacks.

    Args:
        config: tuning constants (defaults match the SITL plant's sensors).
    """

    __slots__ = (
        "_a_kin_h_m_s2",
        "_a_kin_t_us",
        "_accel_reject_since_us",
        "_aid_c0",
        "_aid_reject_since_us",
        "_aid_t0_us",
        "_aid_v0_enu",
        "_att",
        "_baro_last_fusion_us",
        "_baro_n",
        "_baro_offset_pending",
        "_baro_sum_hpa",
        "_baro_sum_t_us",
        "_book",
        "_cfg",
        "_enu",
        "_gps_last_valid_us",
        "_gps_pending",
        "_gps_pos_reject_since_us",
        "_gps_vel_reject_since_us",
        "_last_accel_flu",
        "_last_accel_fusion_us",
        "_last_baro_hpa",
        "_last_mag_flu",
        "_last_mag_fusion_us",
        "_mag_ref_enu_gauss",
        "_mag_ref_heading_rad",
        "_mag_ref_strength_gauss",
        "_mag_reject_since_us",
        "_origin",
        "_origin_explicit",
        "_pos",
        "_t_us",
        "_work",
        "_work_due",
    )

    def __init__(self, config: EstimatorConfig | None = None) -> None:
        self._cfg = config or EstimatorConfig()
        self._att = AttitudeMekf(self._cfg)
        self._pos = PositionKf(self._cfg)
        self._origin: tuple[float, float, float] | None = None
        self._enu: LocalEnu | None = None
        self._origin_explicit = False
        self._mag_ref_enu_gauss: Vec3 = _ZERO3
        self._mag_ref_heading_rad = 0.0
        self._mag_ref_strength_gauss = 0.0
        self._set_mag_reference(
            self._cfg.mag_reference_lat_deg, self._cfg.mag_reference_lon_deg, self._cfg.mag_reference_alt_m
        )
        self._clear()

    def _clear(self) -> None:
        """Counters, buffers and timing back to their initial values (filters untouched)."""
        self._book = _Book()
        self._t_us: int | None = None
        self._last_accel_flu: Vec3 | None = None
        self._last_mag_flu: Vec3 | None = None
        self._last_accel_fusion_us: int | None = None
        self._last_mag_fusion_us: int | None = None
        self._last_baro_hpa: float | None = None
        self._baro_last_fusion_us: int | None = None
        self._baro_sum_hpa = 0.0
        self._baro_sum_t_us = 0
        self._baro_n = 0
        self._baro_offset_pending = False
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
        self._aid_v0_enu: Vec3 = _ZERO3
        # filter work made due by propagate_imu, waiting for run_filters: (position predict + pending
        # fix, attitude predict, accelerometer sample of the gravity update or None, its time [µs])
        self._work_due = False
        self._work: tuple[bool, bool, Vec3 | None, int] = (False, False, None, 0)

    # --- configuration -----------------------------------------------------------------------------------

    @property
    def config(self) -> EstimatorConfig:
        """The tuning in use."""
        return self._cfg

    @property
    def origin_lla(self) -> tuple[float, float, float] | None:
        """Local origin ``(lat [deg], lon [deg], alt [m AMSL])`` or None."""
        return self._origin

    def set_origin(self, lat_deg: float, lon_deg: float, alt_amsl_m: float) -> None:
        """Fix the local ENU origin (and the magnetic reference) at a place.

        An origin set here survives :meth:`reset`. Changing the origin while the position filter is
        aligned drops that alignment: the next GPS fix re-aligns it in the new frame.

        Raises:
            ValueError: non-finite or out-of-range coordinates.
        """
        if not (
            math.isfinite(lat_deg)
            and math.isfinite(lon_deg)
            and math.isfinite(alt_amsl_m)
            and abs(lat_deg) <= _LAT_LIMIT_DEG
            and abs(lon_deg) <= _LON_LIMIT_DEG
        ):
            raise ValueError(f"invalid origin ({lat_deg}, {lon_deg}, {alt_amsl_m})")
        self._apply_origin(lat_deg, lon_deg, alt_amsl_m)
        self._origin_explicit = True

    def _apply_origin(self, lat_deg: float, lon_deg: float, alt_amsl_m: float) -> None:
        if self._origin is not None and self._pos.initialised:
            self._pos.reset()
        self._gps_pending = None  # its ENU position is in the previous frame
        self._origin = (lat_deg, lon_deg, alt_amsl_m)
        self._enu = LocalEnu(lat_deg, lon_deg, alt_amsl_m)
        old_heading = self._mag_ref_heading_rad
        self._set_mag_reference(lat_deg, lon_deg, alt_amsl_m)
        if self._att.initialised:
            # the attitude was aligned to the previous reference's declination: carry it over
            self._att.rotate_about_world_z(self._mag_ref_heading_rad - old_heading)

    def _set_mag_reference(self, lat_deg: float, lon_deg: float, alt_amsl_m: float) -> None:
        ref = earth_field_enu_gauss(lat_deg, lon_deg, alt_amsl_m)
        self._mag_ref_enu_gauss = ref
        self._mag_ref_heading_rad = math.atan2(ref[1], ref[0])
        self._mag_ref_strength_gauss = math.sqrt(ref[0] ** 2 + ref[1] ** 2 + ref[2] ** 2)

    def reset(self) -> None:
        """Back to the state after construction; an explicit origin (:meth:`set_origin`) is kept."""
        origin = self._origin if self._origin_explicit else None
        self._att.reset()
        self._pos.reset()
        self._clear()
        self._origin = None
        self._enu = None
        cfg = self._cfg
        self._set_mag_reference(cfg.mag_reference_lat_deg, cfg.mag_reference_lon_deg, cfg.mag_reference_alt_m)
        if origin is not None:
            self._apply_origin(*origin)

    # --- outputs -----------------------------------------------------------------------------------------

    def state(self) -> VehicleState:
        """Current estimate. Position/velocity are zero until the GPS alignment, the attitude identity
        until the accelerometer/magnetometer alignment."""
        t = self._t_us
        att, pos = self._att, self._pos
        if pos.initialised:  # positional arguments: this runs every control period
            return VehicleState(
                0 if t is None else t, pos.pos_enu_m, pos.vel_enu_m_s, att.q_enu_flu, att.rate_flu_rad_s
            )
        return VehicleState(0 if t is None else t, _ZERO3, _ZERO3, att.q_enu_flu, att.rate_flu_rad_s)

    def status(self) -> EstimatorStatus:
        """Snapshot of flags, innovations, test ratios, uncertainties and counters."""
        att, pos, book = self._att, self._pos, self._book
        counters = {f.name: getattr(book, f.name) for f in fields(book)}
        return EstimatorStatus(
            timestamp_us=self._t_us if self._t_us is not None else 0,
            attitude_initialised=att.initialised,
            position_initialised=pos.initialised,
            origin_set=self._origin is not None,
            origin_lla=self._origin,
            pos_std_enu_m=pos.pos_std_enu_m() if pos.initialised else _ZERO3,
            vel_std_enu_m_s=pos.vel_std_enu_m_s() if pos.initialised else _ZERO3,
            att_std_rad=att.attitude_std_rad() if att.initialised else _ZERO3,
            gyro_bias_flu_rad_s=att.gyro_bias_flu_rad_s,
            gyro_bias_std_rad_s=att.gyro_bias_std_rad_s() if att.initialised else _ZERO3,
            accel_bias_z_m_s2=pos.accel_bias_z_m_s2 if pos.initialised else 0.0,
            baro_offset_m=pos.baro_offset_m if pos.initialised else 0.0,
            **counters,
        )

    # --- IMU ---------------------------------------------------------------------------------------------

    def _try_align(self) -> None:
        accel, mag = self._last_accel_flu, self._last_mag_flu
        if accel is None or mag is None:
            return
        norm = math.sqrt(accel[0] ** 2 + accel[1] ** 2 + accel[2] ** 2)
        if abs(norm - _G) > self._cfg.accel_gate_m_s2:
            return  # accelerating or falling: this sample does not show "up"
        q = align_triad(accel, mag, self._mag_ref_enu_gauss)
        if q is not None:
            self._att.initialise(q)

    def on_imu(self, sample: ImuSample) -> None:
        """Integrate one IMU sample (accelerometer [m/s², FLU], gyro [rad/s, FLU]).

        Every sample: nominal attitude, output position/velocity (plain floats). Once per
        ``filter_update_interval_us``: the filterpy predictions; once per ``accel_fusion_interval_us``:
        the gravity-direction update. The same as :meth:`propagate_imu` then :meth:`run_filters`.
        """
        self.propagate_imu(sample)
        self.run_filters()

    def propagate_imu(self, sample: ImuSample) -> None:
        """The every-sample half of :meth:`on_imu`: nominal attitude and output position/velocity.

        The filter work the sample makes due (predictions, pending GPS fix, gravity update) waits for
        :meth:`run_filters`, so a controller can read :meth:`state` and act before paying for it, as
        PX4's controllers read EKF2's output predictor while the filter runs on a delayed horizon. Any
        other input (the next IMU sample, magnetometer, baro, GPS) runs that work first, so the filter
        sees the same sequence of operations whichever way it is driven.
        """
        if self._work_due:
            self.run_filters()
        accel, gyro = sample.accel_flu_m_s2, sample.gyro_flu_rad_s
        isfinite = math.isfinite
        if not (
            isfinite(accel[0])
            and isfinite(accel[1])
            and isfinite(accel[2])
            and isfinite(gyro[0])
            and isfinite(gyro[1])
            and isfinite(gyro[2])
        ):
            self._book.imu_invalid += 1
            return
        t_us = sample.timestamp_us
        t_prev = self._t_us
        if t_prev is not None and t_us <= t_prev:
            self._book.imu_invalid += 1
            return
        self._t_us = t_us
        att = self._att
        if not att.initialised or t_prev is None:
            self._last_accel_flu = accel
            if not att.initialised:
                self._try_align()
            return
        cfg = self._cfg
        dt_s = min((t_us - t_prev) * 1e-6, cfg.imu_dt_max_s)
        att_due = att.propagate(gyro, dt_s)
        pos = self._pos
        pos_due = pos.initialised and pos.propagate(t_us, accel, att.q_enu_flu, dt_s)
        last = self._last_accel_fusion_us
        gravity_due = last is None or t_us - last >= cfg.accel_fusion_interval_us
        if pos_due or att_due or gravity_due:
            self._work_due = True
            self._work = (pos_due, att_due, accel if gravity_due else None, t_us)

    def run_filters(self) -> None:
        """The filter work the last :meth:`propagate_imu` made due; nothing when there is none."""
        if not self._work_due:
            return
        self._work_due = False
        pos_due, att_due, accel, t_us = self._work
        if pos_due:
            self._pos.flush()
            self._fuse_pending_gps()
        if att_due:
            self._att.flush()
        if accel is not None:
            self._last_accel_fusion_us = t_us
            self._fuse_gravity(accel, t_us)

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

    # --- magnetometer ------------------------------------------------------------------------------------

    def on_mag(self, sample: MagSample) -> None:
        """Fuse (or, before alignment, store) a magnetometer sample [gauss, FLU]."""
        if self._work_due:
            self.run_filters()
        mag = sample.field_flu_gauss
        book = self._book
        if not _finite3(mag):
            book.mag_invalid += 1
            return
        self._last_mag_flu = mag
        att = self._att
        if not att.initialised:
            self._try_align()
            return
        cfg = self._cfg
        t_us = sample.timestamp_us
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

    # --- barometer ---------------------------------------------------------------------------------------

    def on_baro(self, sample: BaroSample) -> None:
        """Average and fuse barometric altitude (ISA pressure altitude minus the origin altitude).

        The pressure [hPa] is averaged over ``baro_fusion_interval_us`` and the mean converted once
        (the ISA curve is straight to ~1e-6 m over the noise and the motion of one interval); that
        altitude belongs to the samples' mean time, half an interval ago, so it is carried to the
        fusion time with the estimated vertical velocity (2 cm at 2 m/s and 40 ms otherwise).
        """
        if self._work_due:
            self.run_filters()
        p = sample.pressure_hpa
        book = self._book
        if not (math.isfinite(p) and p > 0.0 and math.isfinite(sample.temperature_c)):
            book.baro_invalid += 1
            return
        self._last_baro_hpa = p
        pos, origin = self._pos, self._origin
        if not pos.initialised or origin is None:
            return
        if self._baro_offset_pending:
            self._baro_offset_pending = False
            pos.set_baro_offset(isa_altitude_m(p) - origin[2] - pos.pos_enu_m[2])
            return
        t_us = sample.timestamp_us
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

    # --- GPS ---------------------------------------------------------------------------------------------

    def on_gps(self, sample: GpsSample) -> None:
        """Fuse a GPS fix (position via the local ENU origin, velocity, and tilt aiding).

        The first fix aligns the position filter at once; later ones are fused at the next filter
        update (``filter_update_interval_us`` at most, or the next baro fusion), carried from their
        timestamp to that time with the IMU's delta-velocity history.
        """
        if self._work_due:
            self.run_filters()
        book, cfg = self._book, self._cfg
        if not (
            math.isfinite(sample.lat_deg)
            and math.isfinite(sample.lon_deg)
            and math.isfinite(sample.alt_amsl_m)
            and _finite3(sample.vel_enu_m_s)
            and math.isfinite(sample.eph_m)
            and math.isfinite(sample.epv_m)
            and abs(sample.lat_deg) <= _LAT_LIMIT_DEG
            and abs(sample.lon_deg) <= _LON_LIMIT_DEG
        ):
            book.gps_invalid += 1
            return
        if sample.fix_type < cfg.gps_min_fix_type:
            book.gps_no_fix += 1
            return
        if self._origin is None:
            self._apply_origin(sample.lat_deg, sample.lon_deg, sample.alt_amsl_m)
        origin, enu = self._origin, self._enu
        assert origin is not None
        assert enu is not None
        gps_pos_enu = enu.enu(sample.lat_deg, sample.lon_deg, sample.alt_amsl_m)
        gps_vel_enu = sample.vel_enu_m_s
        std_h = max(sample.eph_m, cfg.gps_eph_floor_m)
        std_v = max(sample.epv_m, cfg.gps_epv_floor_m)
        t_now = self._t_us
        if not self._att.initialised or t_now is None:
            return  # the position filter needs an attitude to propagate
        t_gps = sample.timestamp_us
        lag_s = max(0, t_now - t_gps) * 1e-6
        if lag_s > cfg.gps_latency_max_s:
            book.gps_stale += 1
            return
        pos = self._pos
        if not pos.initialised:
            pos_enu = (
                gps_pos_enu[0] + gps_vel_enu[0] * lag_s,
                gps_pos_enu[1] + gps_vel_enu[1] * lag_s,
                gps_pos_enu[2] + gps_vel_enu[2] * lag_s,
            )
            baro_hpa = self._last_baro_hpa
            if baro_hpa is not None:
                offset, self._baro_offset_pending = isa_altitude_m(baro_hpa) - origin[2] - pos_enu[2], False
            else:
                offset, self._baro_offset_pending = 0.0, True
            pos.initialise(t_now, pos_enu, gps_vel_enu, offset, std_h, std_v)
            self._gps_last_valid_us = t_gps
            self._gps_pos_reject_since_us = self._gps_vel_reject_since_us = None
            self._aid_t0_us = None
            return
        if self._gps_pending is not None:  # two fixes within one filter interval: the first one now
            pos.flush()
            self._fuse_pending_gps()
        # fused at the next filter update (at most filter_update_interval_us from now), like the
        # other sensors, rather than predicting the filter once more for it now
        self._gps_pending = (t_gps, gps_pos_enu, gps_vel_enu, std_h, std_v)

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
