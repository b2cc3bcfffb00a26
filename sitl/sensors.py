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
  :class:`autopilot.geodesy.LocalFrame` (pymap3d, inverted by Newton iteration);
  ENU velocity plus white noise; 3D fix. A fix is produced at
  ``gps_rate_hz`` of simulated time. Heights are taken as AMSL throughout: the geoid undulation is a
  constant over a flight area and is ignored. GNSS errors are white per fix (a real receiver's are
  correlated over seconds).

Random streams: the seed feeds a :class:`numpy.random.SeedSequence` whose spawned children drive the
initial biases, the IMU, the magnetometer, the barometer and the GNSS independently, so sampling one
sensor more or less often (or not at all) leaves the others' noise unchanged. Every sample draws its
normals even when a sigma is zero, so zeroing one noise term does not shift the others either.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from autopilot.environment import earth_field_enu_gauss, isa_pressure_hpa, isa_temperature_k
from autopilot.geodesy import LocalFrame
from autopilot.messages import BaroSample, GpsSample, ImuSample, MagSample
from autopilot.rotation import Vec3, mat_t_vec, quat_to_matrix
from sitl.dynamics import PlantState

FloatArray = NDArray[np.float64]

GPS_RATE_MIN_HZ = 5.0
GPS_RATE_MAX_HZ = 10.0
GPS_FIX_TYPE_3D = 3
"""MAVLink ``GPS_FIX_TYPE_3D_FIX``."""
_KELVIN_AT_0_C = 273.15
_US_PER_S = 1_000_000
_ZERO3: Vec3 = (0.0, 0.0, 0.0)
_SCALES_CACHE_SIZE = 16  # IMU sample intervals whose noise scales are remembered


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

    @property
    def is_ideal(self) -> bool:
        """True when no noise or bias term is non-zero."""
        return all(getattr(self, name) == 0.0 for name in self._NOISE_FIELDS)


SensorNoise.IDEAL = SensorNoise.ideal()
IDEAL_NOISE = SensorNoise.IDEAL
"""Module-level alias of :attr:`SensorNoise.IDEAL`."""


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


class _Normals:
    """Standard normal draws from one generator, fetched in blocks.

    numpy's ``Generator.standard_normal(n)`` fills its output with the same sequence that n single
    draws give, so taking k numbers at a time from a block of ``block`` leaves every stream exactly as
    before (same seed, same numbers) while one numpy call serves many samples (a call costs ~1.5 µs,
    several per 250 Hz step otherwise). The compiled sensor kernels read the block in place
    (:meth:`reserve`).
    """

    __slots__ = ("_block", "_i", "_rng", "buf")

    def __init__(self, rng: np.random.Generator, block: int) -> None:
        self._rng, self._block = rng, block
        self.buf: FloatArray = np.empty(0)
        self._i = 0

    def reserve(self, k: int) -> int:
        """Claim the next ``k`` numbers of the stream: they are ``buf[i : i + k]`` for the returned
        ``i`` (read ``buf`` after the call: a refill replaces it)."""
        i = self._i
        if i + k > len(self.buf):
            self.buf = np.concatenate((self.buf[i:], self._rng.standard_normal(max(self._block, k))))
            i = 0
        self._i = i + k
        return i

    def take(self, k: int) -> list[float]:
        """The next ``k`` standard normal numbers of the stream."""
        i = self.reserve(k)
        out: list[float] = self.buf[i : i + k].tolist()
        return out


# --- the compiled sensor kernel -----------------------------------------------------------------------
#
# One source for the IMU, magnetometer and barometer models: scalar code compiled by numba when it is
# installed (as the plant's dynamics kernel, :mod:`sitl.dynamics`), plain Python otherwise. The typed
# methods of SensorSuite call the three kernels one by one; the lockstep bridge calls _sense, which runs
# them on the plant kernel's output array in one call (SensorSuite.sample_array). The rotation and the
# atmosphere are the shared functions of autopilot.rotation and autopilot.environment, compiled here.
#
# Output layout (11 values): accelerometer 0-2 [m/s², FLU], gyro 3-5 [rad/s, FLU], magnetometer 6-8
# [gauss, FLU], pressure 9 [hPa], temperature 10 [°C].
# Magnetometer constants M: 0-2 the home field [gauss, ENU], 3 its noise σ. Barometer constants B:
# 0 home altitude [m AMSL], 1 pressure σ [hPa], 2 temperature σ [°C].
SENSE_LEN = 11

_q2m, _mtv, _isa_p, _isa_t = quat_to_matrix, mat_t_vec, isa_pressure_hpa, isa_temperature_k


def _imu_kernel(f0: float, f1: float, f2: float, w0: float, w1: float, w2: float, bias: FloatArray,
                z: FloatArray, i: int, walk: bool, ka: float, kg: float, sa: float, sg: float,
                out: FloatArray, o: int) -> None:  # fmt: skip
    """IMU sample into ``out[o:o+6]``: truth ``f``, ``w`` plus the biases (``bias``: accel 0-2, gyro
    3-5, random-walked in place first when ``walk``) plus white noise, from the 12 normals at
    ``z[i]`` (bias steps 0-5, white noise 6-11)."""
    if walk:
        bias[0] = bias[0] + ka * z[i]
        bias[1] = bias[1] + ka * z[i + 1]
        bias[2] = bias[2] + ka * z[i + 2]
        bias[3] = bias[3] + kg * z[i + 3]
        bias[4] = bias[4] + kg * z[i + 4]
        bias[5] = bias[5] + kg * z[i + 5]
    out[o] = f0 + bias[0] + sa * z[i + 6]
    out[o + 1] = f1 + bias[1] + sa * z[i + 7]
    out[o + 2] = f2 + bias[2] + sa * z[i + 8]
    out[o + 3] = w0 + bias[3] + sg * z[i + 9]
    out[o + 4] = w1 + bias[4] + sg * z[i + 10]
    out[o + 5] = w2 + bias[5] + sg * z[i + 11]


def _mag_kernel(qw: float, qx: float, qy: float, qz: float, M: FloatArray, z: FloatArray, i: int,
                out: FloatArray, o: int) -> None:  # fmt: skip
    """Magnetometer sample into ``out[o:o+3]``: ``Rᵀ B_enu`` plus white noise from the 3 normals at
    ``z[i]``."""
    b = _mtv(_q2m((qw, qx, qy, qz)), (M[0], M[1], M[2]))
    s = M[3]
    out[o] = b[0] + s * z[i]
    out[o + 1] = b[1] + s * z[i + 1]
    out[o + 2] = b[2] + s * z[i + 2]


def _baro_kernel(up_m: float, B: FloatArray, z: FloatArray, i: int, out: FloatArray, o: int) -> None:
    """Barometer sample into ``out[o:o+2]`` (pressure, temperature) at ``up_m`` above home plus white
    noise from the 2 normals at ``z[i]``."""
    alt_amsl_m = B[0] + up_m
    out[o] = _isa_p(alt_amsl_m) + B[1] * z[i]
    out[o + 1] = _isa_t(alt_amsl_m) - _KELVIN_AT_0_C + B[2] * z[i + 1]


def _sense(y: FloatArray, bias: FloatArray, zi: FloatArray, ii: int, zm: FloatArray, im: int,
           zb: FloatArray, ib: int, walk: bool, ka: float, kg: float, sa: float, sg: float,
           M: FloatArray, B: FloatArray, out: FloatArray) -> None:  # fmt: skip
    """The three kernels on the plant kernel's state array ``y`` (:func:`sitl.dynamics.plant_array`)."""
    _imu_kernel(y[18], y[19], y[20], y[10], y[11], y[12], bias, zi, ii, walk, ka, kg, sa, sg, out, 0)
    _mag_kernel(y[6], y[7], y[8], y[9], M, zm, im, out, 6)
    _baro_kernel(y[2], B, zb, ib, out, 9)


try:  # compiled once per machine (cached next to this file)
    import numba

    _jit = numba.njit(cache=True, fastmath=False, nogil=True)
    _q2m, _mtv, _isa_p, _isa_t = _jit(_q2m), _jit(_mtv), _jit(_isa_p), _jit(_isa_t)
    _imu_kernel = _jit(_imu_kernel)
    _mag_kernel = _jit(_mag_kernel)
    _baro_kernel = _jit(_baro_kernel)
    _sense = _jit(_sense)
except ImportError:  # pragma: no cover - numba is a declared dependency; this keeps the module importable
    pass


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
        self._imu_rng = _Normals(np.random.default_rng(imu_ss), 12 * 256)
        self._mag_rng = _Normals(np.random.default_rng(mag_ss), 3 * 256)
        self._baro_rng = _Normals(np.random.default_rng(baro_ss), 2 * 256)
        self._gps_rng = _Normals(np.random.default_rng(gps_ss), 6 * 16)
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
        _imu_kernel(f[0], f[1], f[2], w[0], w[1], w[2], bias, z, i, walk, ka, kg, sa, sg, out, 0)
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
        _mag_kernel(q[0], q[1], q[2], q[3], self._mag_params, self._mag_rng.buf, i, out, 0)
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
        _baro_kernel(state.pos_enu_m[2], self._baro_params, self._baro_rng.buf, i, out, 0)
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
        _sense(y, bias, imu.buf, ii, mag.buf, im, baro.buf, ib, walk, ka, kg, sa, sg, mag_k, baro_k, out)
        values: list[float] = out.tolist()
        return values

    def gps_due(self, time_us: int) -> bool:
        """Whether :meth:`gps` would return a fix at ``time_us`` [µs] (does not change the schedule)."""
        return self._gps_restarts(time_us) or time_us >= self._gps_due_us(self._gps_count)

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
