"""Configuration of the SITL sensor suite: where the plant is (:class:`Home`) and how its sensors err
(:class:`SensorNoise`: noise, bias and rates). Plain frozen values, checked on construction; the models
that use them are in :mod:`sitl.sensors`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from typing import Any, ClassVar

GPS_RATE_MIN_HZ = 5.0
GPS_RATE_MAX_HZ = 10.0


@dataclass(frozen=True, slots=True)
class Home:
    """The geodetic origin of the plant's ENU frame.

    Attributes:
        lat_deg: WGS-84 latitude [deg], in [−90, 90].
        lon_deg: WGS-84 longitude [deg], in [−180, 180].
        alt_amsl_m: altitude of the ENU origin (the ground, z = 0) above mean sea level [m].
    """

    lat_deg: float
    lon_deg: float
    alt_amsl_m: float

    def __post_init__(self) -> None:
        if not -90.0 <= self.lat_deg <= 90.0:
            raise ValueError(f"lat_deg must be in [-90, 90], got {self.lat_deg}")
        if not -180.0 <= self.lon_deg <= 180.0:
            raise ValueError(f"lon_deg must be in [-180, 180], got {self.lon_deg}")
        if not math.isfinite(self.alt_amsl_m):
            raise ValueError(f"alt_amsl_m must be finite, got {self.alt_amsl_m}")


DEFAULT_HOME = Home(47.397742, 8.545594, 488.0)
"""PX4's SITL default home (Zürich, ETH Hönggerberg)."""


@dataclass(frozen=True, slots=True)
class SensorNoise:
    """Noise, bias and rate of the sensor suite. All sigmas are 1σ of a zero-mean Gaussian.

    IMU (per axis, body FLU; ``dt`` is the simulated time since the previous IMU sample):

    Attributes:
        accel_noise_density: accelerometer white-noise density [m/s²/√Hz]; per-sample
            σ = density · √(1/dt) (2.0e-3 → 0.032 m/s² at 250 Hz).
        accel_bias_random_walk: accelerometer bias random walk [m/s³/√Hz]; the bias moves by
            σ = rw · √dt each sample.
        accel_bias_initial_sigma: σ of the accelerometer's turn-on bias [m/s²], drawn once.
        gyro_noise_density: gyroscope white-noise density [rad/s/√Hz]; σ = density · √(1/dt).
        gyro_bias_random_walk: gyroscope bias random walk [rad/s²/√Hz]; step σ = rw · √dt.
        gyro_bias_initial_sigma: σ of the gyroscope's turn-on bias [rad/s], drawn once.
        imu_nominal_rate_hz: IMU rate [Hz] assumed for the white-noise σ of the first sample and of a
            sample whose time does not advance (restart); not a schedule, the IMU samples on demand.
        mag_noise_sigma_gauss: magnetometer white noise per sample and axis [gauss, FLU].
        baro_noise_sigma_hpa: barometer pressure white noise per sample [hPa] (0.012 hPa ≈ 0.1 m at
            the ground).
        baro_temperature_noise_c: barometer temperature white noise per sample [°C].
        gps_rate_hz: GNSS fix rate [Hz] of simulated time; must be in [5, 10].
        gps_horizontal_sigma_m: GNSS position white noise per fix on each of east and north [m].
        gps_vertical_sigma_m: GNSS position white noise per fix on up [m].
        gps_velocity_sigma_m_s: GNSS velocity white noise per fix and ENU axis [m/s].
        gps_eph_m: horizontal accuracy the receiver reports (1σ) [m]; a reported figure, not noise.
        gps_epv_m: vertical accuracy the receiver reports (1σ) [m].
        gps_satellites: satellites the receiver reports as used.

    ``SensorNoise.IDEAL`` (or :meth:`ideal`) zeroes every noise and bias term and keeps the rates and
    the reported figures (eph, epv, satellites).
    """

    accel_noise_density: float = 2.0e-3
    accel_bias_random_walk: float = 3.0e-4
    accel_bias_initial_sigma: float = 0.0
    gyro_noise_density: float = 1.8e-4
    gyro_bias_random_walk: float = 2.0e-5
    gyro_bias_initial_sigma: float = 0.0
    imu_nominal_rate_hz: float = 250.0
    mag_noise_sigma_gauss: float = 0.002
    baro_noise_sigma_hpa: float = 0.012
    baro_temperature_noise_c: float = 0.01
    gps_rate_hz: float = 10.0
    gps_horizontal_sigma_m: float = 0.1
    gps_vertical_sigma_m: float = 0.2
    gps_velocity_sigma_m_s: float = 0.03
    gps_eph_m: float = 0.3
    gps_epv_m: float = 0.4
    gps_satellites: int = 10

    IDEAL: ClassVar[SensorNoise]
    """Noise-free sensors at the default rates (set below the class)."""

    _NOISE_FIELDS: ClassVar[tuple[str, ...]] = (
        "accel_noise_density",
        "accel_bias_random_walk",
        "accel_bias_initial_sigma",
        "gyro_noise_density",
        "gyro_bias_random_walk",
        "gyro_bias_initial_sigma",
        "mag_noise_sigma_gauss",
        "baro_noise_sigma_hpa",
        "baro_temperature_noise_c",
        "gps_horizontal_sigma_m",
        "gps_vertical_sigma_m",
        "gps_velocity_sigma_m_s",
    )

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name != "gps_satellites" and not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f"{f.name} must be finite and >= 0, got {value}")
        if not GPS_RATE_MIN_HZ <= self.gps_rate_hz <= GPS_RATE_MAX_HZ:
            raise ValueError(
                f"gps_rate_hz must be in [{GPS_RATE_MIN_HZ}, {GPS_RATE_MAX_HZ}] Hz, got {self.gps_rate_hz}"
            )
        if not self.imu_nominal_rate_hz > 0.0:
            raise ValueError(f"imu_nominal_rate_hz must be > 0, got {self.imu_nominal_rate_hz}")
        if isinstance(self.gps_satellites, bool) or not isinstance(self.gps_satellites, int):
            raise TypeError(f"gps_satellites must be an int, got {self.gps_satellites!r}")
        if not 0 <= self.gps_satellites <= 255:
            raise ValueError(f"gps_satellites must be in [0, 255], got {self.gps_satellites}")

    @classmethod
    def ideal(cls, base: SensorNoise | None = None) -> SensorNoise:
        """``base`` (default: the defaults) with every noise and bias term zero.

        Args:
            base: configuration whose rates and reported figures are kept.

        Returns:
            A configuration whose sensors read the truth exactly.
        """
        zeros: dict[str, Any] = dict.fromkeys(cls._NOISE_FIELDS, 0.0)
        return replace(base if base is not None else cls(), **zeros)

    def scaled(self, factor: float) -> SensorNoise:
        """Every noise and bias term times ``factor`` (>= 0); rates and reported figures kept.

        Raises:
            ValueError: ``factor`` is negative or not finite.
        """
        if not (math.isfinite(factor) and factor >= 0.0):
            raise ValueError(f"noise scale must be finite and >= 0, got {factor}")
        return replace(self, **{name: getattr(self, name) * factor for name in self._NOISE_FIELDS})

    @property
    def is_ideal(self) -> bool:
        """True when no noise or bias term is non-zero."""
        return all(getattr(self, name) == 0.0 for name in self._NOISE_FIELDS)


SensorNoise.IDEAL = SensorNoise.ideal()
IDEAL_NOISE = SensorNoise.IDEAL
"""Module-level alias of :attr:`SensorNoise.IDEAL`."""
