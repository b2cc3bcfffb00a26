"""Health and consistency report of the estimator (the role of PX4's ``estimator_status``)."""

from __future__ import annotations

from dataclasses import dataclass

from autopilot.rotation import Vec3

ZERO3: Vec3 = (0.0, 0.0, 0.0)


@dataclass(frozen=True, slots=True)
class EstimatorStatus:
    """A snapshot of the estimator's internals.

    Innovations are "measurement − prediction" of the last update *attempted* for that sensor
    (fused or rejected). A test ratio is the largest ``|innovation_i| / √S_ii`` over the axes of that
    update, ``S`` the predicted innovation covariance: 1 is a 1σ innovation, and an update with a
    ratio above ``EstimatorConfig.innovation_gate_sigma`` is rejected.

    Attributes:
        timestamp_us: time of the last IMU sample integrated [µs].
        attitude_initialised: the attitude was aligned from accelerometer and magnetometer.
        position_initialised: position/velocity were aligned to a GPS fix.
        origin_set: a local origin is known (explicit, or from the first fix).
        origin_lla: origin ``(lat [deg], lon [deg], alt [m AMSL])`` or None.
        accel_innovation_flu: gravity-direction innovation (unit-vector difference ≈ rad) [FLU].
        mag_innovation_rad: heading innovation [rad].
        tilt_aid_innovation_enu_m_s2: IMU − GPS delta-velocity acceleration residual [m/s², ENU].
        gps_pos_innovation_enu_m: GPS position innovation [m, ENU].
        gps_vel_innovation_enu_m_s: GPS velocity innovation [m/s, ENU].
        baro_innovation_m: barometric altitude innovation [m].
        accel_test_ratio, mag_test_ratio, tilt_aid_test_ratio, gps_pos_test_ratio,
        gps_vel_test_ratio, baro_test_ratio: normalised innovation ratios [-].
        pos_std_enu_m: √diag of the position covariance [m, ENU].
        vel_std_enu_m_s: √diag of the velocity covariance [m/s, ENU].
        att_std_rad: √diag of the attitude-error covariance (body-frame small angles) [rad, FLU].
        gyro_bias_flu_rad_s: estimated gyro bias [rad/s, FLU].
        gyro_bias_std_rad_s: √diag of the gyro-bias covariance [rad/s, FLU].
        accel_bias_z_m_s2: estimated accelerometer bias along body z [m/s²].
        baro_offset_m: estimated baro altitude − true altitude [m].
        accel_fused, mag_fused, tilt_aid_fused, gps_fused, baro_fused: updates fused so far.
        accel_rejected, mag_rejected, tilt_aid_rejected, gps_pos_rejected, gps_vel_rejected,
        baro_rejected: updates rejected by the innovation gate.
        accel_skipped_manoeuvre: gravity updates skipped because the vehicle was accelerating.
        mag_skipped_disturbed: heading updates skipped because ``|B|`` was implausible.
        gps_no_fix: fixes ignored for a ``fix_type`` below the minimum.
        gps_stale: fixes dropped for a timestamp older than ``gps_latency_max_s``.
        accel_resets, mag_resets, gps_resets: re-alignments after a lasting rejection (roll/pitch to
            the accelerometer, yaw to the magnetometer, position and velocity to GPS).
        tilt_aid_resets: tilt covariance widenings after a lasting tilt-aiding rejection.
        imu_invalid, mag_invalid, baro_invalid, gps_invalid: samples refused for NaN/Inf (or, for
            the IMU, a timestamp that did not advance; for the baro, a pressure ≤ 0).
    """

    timestamp_us: int
    attitude_initialised: bool
    position_initialised: bool
    origin_set: bool
    origin_lla: tuple[float, float, float] | None
    accel_innovation_flu: Vec3 = ZERO3
    mag_innovation_rad: float = 0.0
    tilt_aid_innovation_enu_m_s2: Vec3 = ZERO3
    gps_pos_innovation_enu_m: Vec3 = ZERO3
    gps_vel_innovation_enu_m_s: Vec3 = ZERO3
    baro_innovation_m: float = 0.0
    accel_test_ratio: float = 0.0
    mag_test_ratio: float = 0.0
    tilt_aid_test_ratio: float = 0.0
    gps_pos_test_ratio: float = 0.0
    gps_vel_test_ratio: float = 0.0
    baro_test_ratio: float = 0.0
    pos_std_enu_m: Vec3 = ZERO3
    vel_std_enu_m_s: Vec3 = ZERO3
    att_std_rad: Vec3 = ZERO3
    gyro_bias_flu_rad_s: Vec3 = ZERO3
    gyro_bias_std_rad_s: Vec3 = ZERO3
    accel_bias_z_m_s2: float = 0.0
    baro_offset_m: float = 0.0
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


@dataclass(slots=True)
class StatusBook:
    """Mutable record of innovations and counters; ``Estimator.status`` freezes it into an
    :class:`EstimatorStatus`."""

    accel_innovation_flu: Vec3 = ZERO3
    mag_innovation_rad: float = 0.0
    tilt_aid_innovation_enu_m_s2: Vec3 = ZERO3
    gps_pos_innovation_enu_m: Vec3 = ZERO3
    gps_vel_innovation_enu_m_s: Vec3 = ZERO3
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
