"""Sensor models of the SITL plant: IMU, magnetometer, barometer and GNSS from the true state.

A pure module: no I/O, no wall clock. Every sample is a function of the :class:`PlantState` passed in,
the configuration and the state of seeded random generators, so one seed reproduces a run bit for bit.

Models (frames and units as in :mod:`autopilot.rotation`; world ENU, body FLU):

* **Accelerometer** ``a_flu = f_flu + b_a + n_a``: ``f_flu`` is the plant's specific force (what an
  ideal accelerometer reads, +g on z when level at rest), ``b_a`` a random-walk bias, ``n_a`` white.
* **Gyroscope** ``ω_flu = ω_true + b_g + n_g``, the same structure.
* White IMU noise is specified as a density ``N`` [unit/√Hz]; the discrete sample of an integrating
  sampler over ``dt`` has ``σ = N √(1/dt)``. The bias does a random walk ``b ← b + K √dt ξ``
  (``K`` [unit/s/√Hz], ``ξ ~ N(0, 1)``). ``dt`` is the simulated time since the previous IMU sample
  (from ``time_us``); for the first sample, and when time stands still or runs backwards (a restart),
  ``dt`` is the nominal ``1/imu_nominal_rate_hz`` for the white noise and the bias does not move.
  This is the Gazebo ``gazebo_imu_plugin`` model without its bias correlation time.
* **Magnetometer**: the dipole field :func:`autopilot.environment.earth_field_enu_gauss` at ``home``,
  rotated into the body with the transpose of the attitude, plus white noise.
* **Barometer**: ISA pressure and temperature at ``home.alt_amsl_m + z`` plus white noise.
* **GNSS**: the ENU position relative to ``home`` plus white noise, converted to WGS-84 with
  :class:`autopilot.geodesy.LocalFrame`;
  ENU velocity plus white noise; 3D fix. A fix is produced at
  ``gps_rate_hz`` of simulated time. Heights are taken as AMSL throughout: the geoid undulation is a
  constant over a flight area and is ignored. GNSS errors are white per fix (a real receiver's are
  correlated over seconds).

Random streams: the seed feeds a :class:`numpy.random.SeedSequence` whose spawned children drive the
initial biases, the IMU, the magnetometer, the barometer and the GNSS independently, so sampling one
sensor more or less often (or not at all) leaves the others' noise unchanged. Every sample draws its
normals even when a sigma is zero, so zeroing one noise term does not shift the others either.

The configuration (:class:`Home`, :class:`SensorNoise`) is in :mod:`sitl.sensor_config`, the compiled
arithmetic of the IMU, magnetometer and barometer models in :mod:`sitl.sensor_kernels`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from autopilot.environment import earth_field_enu_gauss
from autopilot.geodesy import LocalFrame
from autopilot.messages import BaroSample, GpsSample, ImuSample, MagSample
from autopilot.rotation import Vec3
from sitl.dynamics import PlantState
from sitl.sensor_config import DEFAULT_HOME, GPS_RATE_MAX_HZ, GPS_RATE_MIN_HZ, IDEAL_NOISE, Home, SensorNoise
from sitl.sensor_kernels import SENSE_LEN, Normals, baro_kernel, imu_kernel, mag_kernel, sense

FloatArray = NDArray[np.float64]

GPS_FIX_TYPE_3D = 3
"""MAVLink ``GPS_FIX_TYPE_3D_FIX``."""
_US_PER_S = 1_000_000
_ZERO3: Vec3 = (0.0, 0.0, 0.0)
_SCALES_CACHE_SIZE = 16  # IMU sample intervals whose noise scales are remembered


@dataclass(frozen=True, slots=True)
class SensorReadings:
    """One step's worth of sensor samples.

    Attributes:
        imu: accelerometer and gyroscope [m/s², rad/s; FLU].
        mag: magnetometer [gauss, FLU].
        baro: barometer [hPa, °C].
        gps: a GNSS fix when one was due at ``gps_rate_hz``, else ``None``.
    """

    imu: ImuSample
    mag: MagSample
    baro: BaroSample
    gps: GpsSample | None


class SensorSuite:
    """The vehicle's sensors: truth in, noisy samples out.

    Stateful (biases, the previous IMU time, the GNSS schedule and the random generators) but pure:
    no I/O and no wall clock; time is only ever ``state.time_us``.

    Args:
        home: geodetic origin of the plant's ENU frame.
        noise: noise, bias and rate configuration (:attr:`SensorNoise.IDEAL` for noise-free sensors).
        seed: non-negative integer seed; equal seeds and equal inputs give bit-identical samples.
    """

    __slots__ = (
        "_baro_params",
        "_baro_rng",
        "_field_enu_gauss",
        "_gps_count",
        "_gps_epoch_us",
        "_gps_last_us",
        "_gps_rng",
        "_imu_bias_flu",
        "_imu_last_us",
        "_imu_rng",
        "_imu_scales",
        "_mag_params",
        "_mag_rng",
        "_out",
        "home",
        "local_frame",
        "noise",
        "seed",
    )

    def __init__(self, home: Home, noise: SensorNoise, seed: int) -> None:
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise ValueError(f"seed must be a non-negative int, got {seed!r}")
        self.home = home
        self.noise = noise
        self.seed = seed
        # one child stream per sensor; append new children at the end so existing streams stay put
        bias_ss, imu_ss, mag_ss, baro_ss, gps_ss = np.random.SeedSequence(seed).spawn(5)
        self._imu_rng = Normals(np.random.default_rng(imu_ss), 12 * 256)
        self._mag_rng = Normals(np.random.default_rng(mag_ss), 3 * 256)
        self._baro_rng = Normals(np.random.default_rng(baro_ss), 2 * 256)
        self._gps_rng = Normals(np.random.default_rng(gps_ss), 6 * 16)
        z = np.random.default_rng(bias_ss).standard_normal(6).tolist()
        sa, sg = noise.accel_bias_initial_sigma, noise.gyro_bias_initial_sigma
        # accelerometer [m/s², FLU] 0-2, gyroscope [rad/s, FLU] 3-5; the IMU kernel walks it in place
        self._imu_bias_flu = np.array([sa * z[0], sa * z[1], sa * z[2], sg * z[3], sg * z[4], sg * z[5]])
        self._field_enu_gauss = earth_field_enu_gauss(home.lat_deg, home.lon_deg, home.alt_amsl_m)
        self._mag_params = np.array([*self._field_enu_gauss, noise.mag_noise_sigma_gauss])
        n = noise
        self._baro_params = np.array([home.alt_amsl_m, n.baro_noise_sigma_hpa, n.baro_temperature_noise_c])
        self._imu_scales: dict[int, tuple[bool, float, float, float, float]] = {}
        self._out = np.empty(SENSE_LEN)  # scratch output of the kernels
        self.local_frame = LocalFrame(home.lat_deg, home.lon_deg, home.alt_amsl_m)
        self._imu_last_us: int | None = None
        self._gps_epoch_us = 0  # time of the first fix of the current schedule [µs]
        self._gps_count = 0  # index of the next due fix of the current schedule
        self._gps_last_us: int | None = None  # time of the last GNSS call [µs]; None: no fix yet

    # --- ground truth the tests and estimator checks may read -------------------------------------

    @property
    def accel_bias_flu_m_s2(self) -> Vec3:
        """Current accelerometer bias [m/s², FLU] (the one in the latest IMU sample)."""
        b = self._imu_bias_flu.tolist()
        return (b[0], b[1], b[2])

    @property
    def gyro_bias_flu_rad_s(self) -> Vec3:
        """Current gyroscope bias [rad/s, FLU] (the one in the latest IMU sample)."""
        b = self._imu_bias_flu.tolist()
        return (b[3], b[4], b[5])

    @property
    def field_enu_gauss(self) -> Vec3:
        """The model Earth field at home [gauss, ENU] that the magnetometer measures."""
        return self._field_enu_gauss

    # --- sensors --------------------------------------------------------------------------------

    def _imu_step(self, t_us: int) -> tuple[bool, float, float, float, float]:
        """The IMU's timing for a sample at ``t_us`` [µs]: whether the bias walks, the bias steps'
        σ (accel, gyro) and the white noise σ (accel, gyro); remembers ``t_us`` as the last sample."""
        last = self._imu_last_us
        self._imu_last_us = t_us
        dt_us = t_us - last if last is not None and t_us > last else 0
        scales = self._imu_scales.get(dt_us)
        if scales is not None:
            return scales
        n = self.noise
        if dt_us > 0:
            sqrt_dt = math.sqrt(dt_us / _US_PER_S)
            walk, ka, kg = True, n.accel_bias_random_walk * sqrt_dt, n.gyro_bias_random_walk * sqrt_dt
            inv_sqrt_dt = 1.0 / sqrt_dt
        else:  # first sample, or time stood still / went backwards: nominal dt, bias unchanged
            walk, ka, kg = False, 0.0, 0.0
            inv_sqrt_dt = math.sqrt(n.imu_nominal_rate_hz)
        scales = (walk, ka, kg, n.accel_noise_density * inv_sqrt_dt, n.gyro_noise_density * inv_sqrt_dt)
        if len(self._imu_scales) < _SCALES_CACHE_SIZE:  # a lockstep plant samples at one period
            self._imu_scales[dt_us] = scales
        return scales

    def imu(self, state: PlantState) -> ImuSample:
        """Accelerometer and gyroscope sample at ``state.time_us``.

        Args:
            state: true plant state; uses ``specific_force_flu_m_s2`` [m/s², FLU] and
                ``rate_flu_rad_s`` [rad/s, FLU].

        Returns:
            Truth plus the (updated) biases plus white noise of σ = density · √(1/dt).
        """
        walk, ka, kg, sa, sg = self._imu_step(state.time_us)
        i = self._imu_rng.reserve(12)
        f, w, out = state.specific_force_flu_m_s2, state.rate_flu_rad_s, self._out
        z, bias = self._imu_rng.buf, self._imu_bias_flu
        imu_kernel(f[0], f[1], f[2], w[0], w[1], w[2], bias, z, i, walk, ka, kg, sa, sg, out, 0)
        v = out.tolist()
        return ImuSample(state.time_us, (v[0], v[1], v[2]), (v[3], v[4], v[5]))

    def mag(self, state: PlantState) -> MagSample:
        """Magnetometer sample: the home field rotated into the body, plus white noise.

        Args:
            state: true plant state; uses ``q_enu_flu`` (body FLU → world ENU).

        Returns:
            ``Rᵀ B_enu + n`` [gauss, FLU].
        """
        i = self._mag_rng.reserve(3)
        q, out = state.q_enu_flu, self._out
        mag_kernel(q[0], q[1], q[2], q[3], self._mag_params, self._mag_rng.buf, i, out, 0)
        v = out.tolist()
        return MagSample(state.time_us, (v[0], v[1], v[2]))

    def baro(self, state: PlantState) -> BaroSample:
        """Barometer sample: ISA at ``home.alt_amsl_m + z`` plus white noise.

        Args:
            state: true plant state; uses ``pos_enu_m[2]`` [m, up from the ENU origin].

        Returns:
            Static pressure [hPa] and air temperature [°C].
        """
        i = self._baro_rng.reserve(2)
        out = self._out
        baro_kernel(state.pos_enu_m[2], self._baro_params, self._baro_rng.buf, i, out, 0)
        v = out.tolist()
        return BaroSample(state.time_us, v[0], v[1])

    def sample_array(self, y: FloatArray, time_us: int) -> list[float]:
        """IMU, magnetometer and barometer at once, as plain values: the lockstep bridge's fast path.

        The same models, draws and state changes as :meth:`imu`, :meth:`mag` and :meth:`baro` called
        in turn on the state that ``y`` holds (GNSS is left to :meth:`gps`).

        Args:
            y: the plant kernel's array of a state (:func:`sitl.dynamics.plant_array`).
            time_us: the state's time [µs].

        Returns:
            Accelerometer [m/s², FLU] ×3, gyroscope [rad/s, FLU] ×3, magnetometer [gauss, FLU] ×3,
            pressure [hPa], temperature [°C].
        """
        walk, ka, kg, sa, sg = self._imu_step(time_us)
        imu, mag, baro = self._imu_rng, self._mag_rng, self._baro_rng
        ii, im, ib = imu.reserve(12), mag.reserve(3), baro.reserve(2)
        out = self._out
        bias, mag_k, baro_k = self._imu_bias_flu, self._mag_params, self._baro_params
        sense(y, bias, imu.buf, ii, mag.buf, im, baro.buf, ib, walk, ka, kg, sa, sg, mag_k, baro_k, out)
        values: list[float] = out.tolist()
        return values

    def gps(self, state: PlantState) -> GpsSample | None:
        """A GNSS fix if one is due at ``state.time_us``, else ``None``.

        The first call yields a fix and starts a schedule at that time; fix ``k`` is due at
        ``epoch + k / gps_rate_hz``. A call after a gap yields one fix (no burst) and resumes on the
        same grid. Time earlier than the previous call (a restart) yields a fix and restarts the
        schedule there. The same as :meth:`gps_schedule` and, when it says so, :meth:`gps_fix`.

        Args:
            state: true plant state; uses ``pos_enu_m`` [m, ENU from home] and ``vel_enu_m_s``.

        Returns:
            A 3D fix with WGS-84 latitude/longitude [deg], AMSL altitude [m] and ENU velocity [m/s].
        """
        return self.gps_fix(state) if self.gps_schedule(state.time_us) else None

    def gps_schedule(self, time_us: int) -> bool:
        """Move the GNSS schedule to ``time_us`` [µs] (what :meth:`gps` does first); True when a fix is
        due there, which the caller then takes with :meth:`gps_fix` of the state of that time."""
        t_us = time_us
        if self._gps_restarts(t_us):
            self._gps_epoch_us, self._gps_count = t_us, 1
        elif t_us >= self._gps_due_us(self._gps_count):
            # the first grid point strictly after t: one fix after a gap, not a burst
            k = max(
                self._gps_count + 1,
                math.floor((t_us - self._gps_epoch_us) * self.noise.gps_rate_hz / _US_PER_S),
            )
            while k > self._gps_count + 1 and self._gps_due_us(k - 1) > t_us:  # float floor guards
                k -= 1
            while self._gps_due_us(k) <= t_us:
                k += 1
            self._gps_count = k
        else:
            self._gps_last_us = t_us
            return False
        self._gps_last_us = t_us
        return True

    def gps_fix(self, state: PlantState) -> GpsSample:
        """The fix :meth:`gps_schedule` said was due, at ``state``."""
        return self._fix(state)

    def sample(self, state: PlantState) -> SensorReadings:
        """All sensors at ``state.time_us``; ``gps`` is ``None`` unless a fix is due."""
        return SensorReadings(
            imu=self.imu(state), mag=self.mag(state), baro=self.baro(state), gps=self.gps(state)
        )

    # --- helpers --------------------------------------------------------------------------------

    def _gps_restarts(self, time_us: int) -> bool:
        """No fix yet, or time went back past the previous GNSS call (a restart)."""
        return self._gps_last_us is None or time_us < self._gps_last_us

    def _gps_due_us(self, k: int) -> float:
        """Due time of fix ``k`` of the current schedule [µs]."""
        return self._gps_epoch_us + k * _US_PER_S / self.noise.gps_rate_hz

    def _fix(self, state: PlantState) -> GpsSample:
        n = self.noise
        z = self._gps_rng.take(6)
        sh, sv, svel = n.gps_horizontal_sigma_m, n.gps_vertical_sigma_m, n.gps_velocity_sigma_m_s
        e, nn, u = state.pos_enu_m
        lat, lon, alt = self.local_frame.enu_to_geodetic(e + sh * z[0], nn + sh * z[1], u + sv * z[2])
        v = state.vel_enu_m_s
        return GpsSample(
            timestamp_us=state.time_us,
            lat_deg=float(lat),
            lon_deg=float(lon),
            alt_amsl_m=float(alt),
            vel_enu_m_s=(v[0] + svel * z[3], v[1] + svel * z[4], v[2] + svel * z[5]),
            eph_m=n.gps_eph_m,
            epv_m=n.gps_epv_m,
            fix_type=GPS_FIX_TYPE_3D,
            satellites=n.gps_satellites,
        )


__all__ = [
    "DEFAULT_HOME",
    "GPS_FIX_TYPE_3D",
    "GPS_RATE_MAX_HZ",
    "GPS_RATE_MIN_HZ",
    "IDEAL_NOISE",
    "Home",
    "SensorNoise",
    "SensorReadings",
    "SensorSuite",
]
