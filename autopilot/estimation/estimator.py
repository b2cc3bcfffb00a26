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

Wiring (each arrow is a filterpy predict or update; the measurement updates, their gates and the
way out of each gate are in :mod:`~autopilot.estimation.fusion`, which this class extends):

* IMU (every sample): nominal attitude and output position/velocity integration; every
  ``filter_update_interval_us`` the attitude MEKF covariance prediction and the position KF
  prediction (with the accelerometer rotated to ENU with the attitude estimate, minus gravity); every
  ``accel_fusion_interval_us`` a gravity-direction update of the MEKF.
* Magnetometer and barometer: checked here (finite, after alignment, with an origin for the baro),
  then a heading update and an averaged barometric altitude update.
* GPS: geodetic → local ENU about the origin (:class:`~autopilot.geodesy.LocalFrame`); the first fix
  aligns the position filter,
  later ones wait for the next filter update for their position, velocity and tilt-aiding updates.

A controller that wants the output before the filter work can split :meth:`Estimator.on_imu` into
:meth:`Estimator.propagate_imu` (read :meth:`Estimator.state` now, act) and
:meth:`Estimator.run_filters` (the predictions and fusions the sample made due); the autopilot does
this to keep the filter off the sensor-to-actuator path. Either way the filter runs the same
sequence of operations.

The origin is set with :meth:`Estimator.set_origin` (or the constructor's ``origin_lla``) or, failing
that, taken from the first fix. Until one is known the magnetic reference is the field at
``mag_reference_*`` (the SITL home); when the origin arrives, the attitude is turned by the change in
reference declination.
"""

from __future__ import annotations

import math
from dataclasses import fields

from autopilot.airframe import STANDARD_GRAVITY_M_S2
from autopilot.environment import earth_field_enu_gauss, isa_altitude_m
from autopilot.estimation.attitude import AttitudeMekf, align_triad
from autopilot.estimation.config import EstimatorConfig
from autopilot.estimation.fusion import SensorFusion
from autopilot.estimation.position import PositionKf
from autopilot.estimation.status import EstimatorStatus, StatusBook
from autopilot.geodesy import LocalFrame
from autopilot.messages import BaroSample, GpsSample, ImuSample, MagSample, VehicleState
from autopilot.rotation import Vec3

_G = STANDARD_GRAVITY_M_S2
_ZERO3: Vec3 = (0.0, 0.0, 0.0)
_LAT_LIMIT_DEG = 90.0
_LON_LIMIT_DEG = 180.0


def _finite3(v: Vec3) -> bool:
    return math.isfinite(v[0]) and math.isfinite(v[1]) and math.isfinite(v[2])


class Estimator(SensorFusion):
    """Attitude MEKF + position/velocity KF behind four sensor callbacks.

    Args:
        config: tuning constants (defaults match the SITL plant's sensors).
        origin_lla: the local ENU origin ``(lat [deg], lon [deg], alt [m AMSL])``, as PX4's
            ``commander set_ekf_origin`` / SET_GPS_GLOBAL_ORIGIN sets it, instead of the first GPS fix
            (see :meth:`set_origin`; it survives :meth:`reset`). None (the default): the first fix.
    """

    __slots__ = (
        "_att",
        "_baro_offset_pending",
        "_book",
        "_cfg",
        "_enu",
        "_last_accel_flu",
        "_last_accel_fusion_us",
        "_last_baro_hpa",
        "_last_mag_flu",
        "_mag_ref_enu_gauss",
        "_mag_ref_heading_rad",
        "_mag_ref_strength_gauss",
        "_origin",
        "_origin_explicit",
        "_pos",
        "_t_us",
        "_work",
        "_work_due",
    )

    def __init__(
        self,
        config: EstimatorConfig | None = None,
        origin_lla: tuple[float, float, float] | None = None,
    ) -> None:
        self._cfg = config or EstimatorConfig()
        self._att = AttitudeMekf(self._cfg)
        self._pos = PositionKf(self._cfg)
        self._origin: tuple[float, float, float] | None = None
        self._enu: LocalFrame | None = None
        self._origin_explicit = False
        self._mag_ref_enu_gauss: Vec3 = _ZERO3
        self._mag_ref_heading_rad = 0.0
        self._mag_ref_strength_gauss = 0.0
        self._set_mag_reference(
            self._cfg.mag_reference_lat_deg, self._cfg.mag_reference_lon_deg, self._cfg.mag_reference_alt_m
        )
        self._clear()
        if origin_lla is not None:
            self.set_origin(*origin_lla)

    def _clear(self) -> None:
        """Counters, buffers and timing back to their initial values (filters untouched)."""
        self._book = StatusBook()
        self._clear_fusion()
        self._t_us: int | None = None
        self._last_accel_flu: Vec3 | None = None
        self._last_mag_flu: Vec3 | None = None
        self._last_accel_fusion_us: int | None = None
        self._last_baro_hpa: float | None = None
        self._baro_offset_pending = False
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
        self._enu = LocalFrame(lat_deg, lon_deg, alt_amsl_m)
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
        self._fuse_mag(sample.timestamp_us, mag)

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
        self._fuse_baro(sample.timestamp_us, p, origin)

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
        gps_pos_enu = enu.geodetic_to_enu(sample.lat_deg, sample.lon_deg, sample.alt_amsl_m)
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
