"""Every tuning constant of the estimator, in one typed, frozen dataclass.

The defaults are designed for the SITL plant's default sensor models (see the module docstring of
:mod:`autopilot.estimation`); a real airframe changes them here and nowhere else.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class EstimatorConfig:
    """Tuning of the attitude MEKF and the position/velocity Kalman filter.

    Noise figures are 1σ. A "density" is the one-sided spectral density of a white process: the
    variance it adds over ``dt`` seconds is ``density² · dt``.

    Timing:
        imu_dt_max_s: longest IMU interval integrated in one step [s]; a longer gap (dropout) is
            integrated as this much, so one late sample cannot throw the state far.
        filter_update_interval_us: period of the filters' covariance (and, for position, state)
            prediction [µs], the role of PX4 EKF2's ``EKF2_PREDICT_US`` (default 10 000 µs there). The
            nominal attitude, position and velocity — what :meth:`Estimator.state` returns — are
            integrated with every IMU sample in plain floats; the filterpy ``predict`` of both filters
            runs once per this interval on the accumulated delta angle / delta velocity, and before
            every fusion, so updates always see the covariance of their own time. Between those, the
            covariance lags the output by less than this interval (only ``status()`` shows it). The
            default equals the fusion intervals below, so in steady flight each filter predicts once
            per fusion interval (10 IMU samples at 250 Hz), right before its updates.
        accel_fusion_interval_us: period of the accelerometer gravity-direction update [µs]; the
            latest sample is fused, the ones in between only propagate.
        mag_fusion_interval_us: period of the magnetometer heading update [µs] (latest sample fused).
        baro_fusion_interval_us: period of the barometer update [µs]; samples in between are averaged.

    Attitude (error state: body-frame attitude error δθ [rad, FLU], gyro bias error [rad/s, FLU]):
        gyro_noise_density_rad_s_sqrt_hz: gyro white noise [rad/s/√Hz] (angle random walk).
        gyro_bias_rw_rad_s2_sqrt_hz: gyro bias random walk [rad/s²/√Hz].
        gyro_bias_limit_rad_s: the bias estimate is clipped to ±this per axis [rad/s].
        accel_dir_noise_rad: 1σ of the specific-force direction as a measurement of "up" per fused
            sample while GPS shows the vehicle is not accelerating [rad] (covers sensor noise,
            vibration and hover wobble; the sensor alone is ≈ 0.003 rad). The three gravity-update σ
            figures scale with the square root of ``accel_fusion_interval_us``, which keeps the
            information per second: 0.0212 rad at 25 Hz is the former tuning of 0.03 rad at 50 Hz.
        accel_dir_noise_unaided_rad: the same without a recent GPS acceleration [rad]. Far larger on
            purpose: a multirotor's accelerometer points along its thrust, not gravity, whenever it
            accelerates, and ``||f| − g|`` hardly shows a banked turn, so without GPS the
            accelerometer may only trim slow gyro drift (0.212 rad at 25 Hz ≈ 0.04 rad per second).
        accel_manoeuvre_noise_gain: extra direction σ per unit of manoeuvre ratio ``e/g`` [rad/rad],
            where ``e`` [m/s²] is the estimated non-gravitational acceleration (see ``accel_gate_m_s2``).
        accel_gate_m_s2: no gravity update while the manoeuvre estimate ``e = max(||f| − g|, |a_gps,h|)``
            exceeds this [m/s²]; ``a_gps,h`` is the horizontal acceleration from the last tilt-aiding
            window's GPS velocity change (ignored when older than two windows). Neither term depends on
            the attitude estimate, so a tilt error cannot block its own correction.
        mag_noise_gauss: magnetometer white noise per axis [gauss]; the heading σ is this over the
            horizontal field strength.
        mag_heading_noise_min_rad: floor of the heading measurement σ [rad] (soft iron, model error).
        mag_strength_gate_frac: skip the heading update when ``|B|`` departs from the reference
            strength by more than this fraction (magnetic disturbance) [-].
        accel_reset_timeout_us: after this long with every gravity update rejected by the gate [µs],
            roll/pitch are re-aligned to the accelerometer (a gate must not lock an error in).
        mag_reset_timeout_us: the same for heading updates: yaw is re-aligned to the magnetometer [µs].
        init_tilt_std_rad: 1σ of roll/pitch after the accelerometer alignment [rad].
        init_yaw_std_rad: 1σ of yaw after the magnetometer alignment [rad].
        init_gyro_bias_std_rad_s: 1σ of the unknown turn-on gyro bias [rad/s].

    GPS-velocity tilt aiding (the accelerometer alone cannot tell tilt from acceleration in flight):
        tilt_aid_window_s: span of the delta-velocity comparison (IMU vs. GPS) [s].
        tilt_aid_extra_noise_m_s2: σ added to the delta-velocity acceleration residual for timing
            misalignment and model error [m/s²].
        tilt_aid_reset_timeout_us: after this long with every tilt-aiding update rejected [µs], the
            tilt covariance is widened by ``init_tilt_std_rad`` so the next one can correct the error.
        tilt_aid_max_span_s: a window longer than this (a GPS gap) is dropped, not fused; the GPS
            acceleration used by the manoeuvre gate also expires after this long [s].

    Position / velocity (state: pos ENU [m], vel ENU [m/s], accel bias along body z [m/s²], baro
    offset [m]):
        accel_noise_density_m_s2_sqrt_hz: accelerometer white noise [m/s²/√Hz].
        vel_process_noise_m_s2_sqrt_hz: extra velocity process noise for attitude error, drag and
            timing (added in quadrature to the accelerometer noise) [m/s²/√Hz].
        accel_bias_rw_m_s3_sqrt_hz: accelerometer bias random walk [m/s³/√Hz].
        accel_bias_limit_m_s2: the body-z accel bias estimate is clipped to ±this [m/s²].
        baro_noise_m: barometric altitude σ of one sample [m] (averaging n samples divides the
            variance by n).
        baro_offset_rw_m_s_sqrt_hz: random walk of the baro−GPS altitude offset [m/√s] (weather,
            temperature, ground effect).
        gps_eph_floor_m: lower bound on the horizontal GPS σ taken from the fix's ``eph`` [m].
        gps_epv_floor_m: lower bound on the vertical GPS σ taken from the fix's ``epv`` [m].
        gps_vel_noise_m_s: GPS velocity σ per axis [m/s].
        gps_min_fix_type: fixes with a lower ``fix_type`` are ignored (3 = 3D).
        gps_latency_max_s: a fix stamped earlier than this before the filter time is dropped as
            stale; a younger one is propagated to the filter time with the IMU delta-velocity [s].
        gps_reset_timeout_us: after this long with every GPS position (or every velocity) rejected
            [µs], position and velocity are reset to GPS (a lasting jump is a new truth, not an outlier).
        gps_outage_reset_s: when a fix arrives more than this after the previous valid one (an
            outage, during which dead reckoning may have drifted beyond what the covariance says) and
            fails the gate, position and velocity are reset to it at once [s].
        init_vel_std_m_s: 1σ of the velocity at the GPS alignment [m/s].
        init_accel_bias_std_m_s2: 1σ of the unknown turn-on accel bias along body z [m/s²].
        init_baro_offset_std_m: 1σ of the baro offset at alignment [m].

    Gating and reference:
        innovation_gate_sigma: an update whose innovation exceeds this many σ of its predicted
            innovation covariance on any axis is rejected and counted [-].
        mag_reference_lat_deg / mag_reference_lon_deg / mag_reference_alt_m: where the dipole field
            is evaluated until an origin is known (defaults: the SITL/HIL home) [deg, deg, m AMSL].
    """

    # timing
    imu_dt_max_s: float = 0.02
    filter_update_interval_us: int = 40_000
    accel_fusion_interval_us: int = 40_000
    mag_fusion_interval_us: int = 40_000
    baro_fusion_interval_us: int = 40_000
    # attitude
    gyro_noise_density_rad_s_sqrt_hz: float = 3.0e-4
    gyro_bias_rw_rad_s2_sqrt_hz: float = 4.0e-5
    gyro_bias_limit_rad_s: float = 0.2
    accel_dir_noise_rad: float = 0.0212
    accel_dir_noise_unaided_rad: float = 0.212
    accel_manoeuvre_noise_gain: float = 7.07
    accel_gate_m_s2: float = 2.5
    mag_noise_gauss: float = 0.002
    mag_heading_noise_min_rad: float = 0.02
    mag_strength_gate_frac: float = 0.4
    accel_reset_timeout_us: int = 3_000_000
    mag_reset_timeout_us: int = 3_000_000
    init_tilt_std_rad: float = 0.05
    init_yaw_std_rad: float = 0.1
    init_gyro_bias_std_rad_s: float = 0.01
    # tilt aiding
    tilt_aid_window_s: float = 0.5
    tilt_aid_extra_noise_m_s2: float = 0.05
    tilt_aid_max_span_s: float = 1.0
    tilt_aid_reset_timeout_us: int = 2_000_000
    # position / velocity
    accel_noise_density_m_s2_sqrt_hz: float = 2.0e-3
    vel_process_noise_m_s2_sqrt_hz: float = 0.05
    accel_bias_rw_m_s3_sqrt_hz: float = 3.0e-4
    accel_bias_limit_m_s2: float = 1.0
    baro_noise_m: float = 0.1
    baro_offset_rw_m_s_sqrt_hz: float = 0.02
    gps_eph_floor_m: float = 0.1
    gps_epv_floor_m: float = 0.2
    gps_vel_noise_m_s: float = 0.03
    gps_min_fix_type: int = 3
    gps_latency_max_s: float = 0.5
    gps_reset_timeout_us: int = 5_000_000
    gps_outage_reset_s: float = 2.0
    init_vel_std_m_s: float = 0.5
    init_accel_bias_std_m_s2: float = 0.2
    init_baro_offset_std_m: float = 0.5
    # gating and reference
    innovation_gate_sigma: float = 5.0
    mag_reference_lat_deg: float = 47.397742
    mag_reference_lon_deg: float = 8.545594
    mag_reference_alt_m: float = 488.0

    def __post_init__(self) -> None:
        positive = (
            "imu_dt_max_s",
            "filter_update_interval_us",
            "accel_fusion_interval_us",
            "mag_fusion_interval_us",
            "baro_fusion_interval_us",
            "gyro_noise_density_rad_s_sqrt_hz",
            "gyro_bias_rw_rad_s2_sqrt_hz",
            "gyro_bias_limit_rad_s",
            "accel_dir_noise_rad",
            "accel_dir_noise_unaided_rad",
            "accel_gate_m_s2",
            "mag_heading_noise_min_rad",
            "mag_strength_gate_frac",
            "accel_reset_timeout_us",
            "mag_reset_timeout_us",
            "init_tilt_std_rad",
            "init_yaw_std_rad",
            "init_gyro_bias_std_rad_s",
            "tilt_aid_window_s",
            "tilt_aid_max_span_s",
            "tilt_aid_reset_timeout_us",
            "gps_latency_max_s",
            "accel_noise_density_m_s2_sqrt_hz",
            "accel_bias_rw_m_s3_sqrt_hz",
            "accel_bias_limit_m_s2",
            "baro_noise_m",
            "baro_offset_rw_m_s_sqrt_hz",
            "gps_eph_floor_m",
            "gps_epv_floor_m",
            "gps_vel_noise_m_s",
            "gps_reset_timeout_us",
            "gps_outage_reset_s",
            "init_vel_std_m_s",
            "init_accel_bias_std_m_s2",
            "init_baro_offset_std_m",
            "innovation_gate_sigma",
        )
        for name in positive:
            value = getattr(self, name)
            if not value > 0:
                raise ValueError(f"EstimatorConfig.{name} must be > 0, got {value}")
        non_negative = (
            "accel_manoeuvre_noise_gain",
            "mag_noise_gauss",
            "tilt_aid_extra_noise_m_s2",
            "vel_process_noise_m_s2_sqrt_hz",
        )
        for name in non_negative:
            value = getattr(self, name)
            if not value >= 0:
                raise ValueError(f"EstimatorConfig.{name} must be >= 0, got {value}")
        if not self.tilt_aid_max_span_s >= self.tilt_aid_window_s:
            raise ValueError("EstimatorConfig.tilt_aid_max_span_s must be >= tilt_aid_window_s")


def filter_update_due_s(config: EstimatorConfig) -> float:
    """IMU time [s] after which a filter update is due: ``filter_update_interval_us`` less half a
    microsecond, since the filters sum their ``dt`` in seconds and the sum carries rounding."""
    return config.filter_update_interval_us * 1e-6 - 0.5e-6
