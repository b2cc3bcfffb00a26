"""The sensor models' arithmetic: the compiled IMU, magnetometer and barometer kernels and the blocked
normal draws they read.

One source for the IMU, magnetometer and barometer models: scalar code compiled by numba when it is
installed (as the plant's dynamics kernel, :mod:`sitl.dynamics`), plain Python otherwise. The typed
methods of :class:`~sitl.sensors.SensorSuite` call the three kernels one by one; the lockstep bridge
calls :func:`sense`, which runs them on the plant kernel's output array in one call
(``SensorSuite.sample_array``). The rotation and the atmosphere are the shared functions of
:mod:`autopilot.rotation` and :mod:`autopilot.environment`, compiled here.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from autopilot.environment import isa_pressure_hpa, isa_temperature_k
from autopilot.rotation import mat_t_vec, quat_to_matrix

FloatArray = NDArray[np.float64]

_KELVIN_AT_0_C = 273.15


class Normals:
    """Standard normal draws from one generator, fetched in blocks.

    numpy's ``Generator.standard_normal(n)`` fills its output with the same sequence that n single
    draws give, so taking k numbers at a time from a block of ``block`` leaves every stream exactly as
    before (same seed, same numbers) while one numpy call serves many samples (a call's fixed cost
    dwarfs drawing a dozen numbers, and each 250 Hz step would make several). The compiled sensor
    kernels read the block in place (:meth:`reserve`).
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


# Output layout (11 values): accelerometer 0-2 [m/s², FLU], gyro 3-5 [rad/s, FLU], magnetometer 6-8
# [gauss, FLU], pressure 9 [hPa], temperature 10 [°C].
# Magnetometer constants M: 0-2 the home field [gauss, ENU], 3 its noise σ. Barometer constants B:
# 0 home altitude [m AMSL], 1 pressure σ [hPa], 2 temperature σ [°C].
SENSE_LEN = 11

_q2m, _mtv, _isa_p, _isa_t = quat_to_matrix, mat_t_vec, isa_pressure_hpa, isa_temperature_k


def imu_kernel(f0: float, f1: float, f2: float, w0: float, w1: float, w2: float, bias: FloatArray,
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


def mag_kernel(qw: float, qx: float, qy: float, qz: float, M: FloatArray, z: FloatArray, i: int,
               out: FloatArray, o: int) -> None:  # fmt: skip
    """Magnetometer sample into ``out[o:o+3]``: ``Rᵀ B_enu`` plus white noise from the 3 normals at
    ``z[i]``."""
    b = _mtv(_q2m((qw, qx, qy, qz)), (M[0], M[1], M[2]))
    s = M[3]
    out[o] = b[0] + s * z[i]
    out[o + 1] = b[1] + s * z[i + 1]
    out[o + 2] = b[2] + s * z[i + 2]


def baro_kernel(up_m: float, B: FloatArray, z: FloatArray, i: int, out: FloatArray, o: int) -> None:
    """Barometer sample into ``out[o:o+2]`` (pressure, temperature) at ``up_m`` above home plus white
    noise from the 2 normals at ``z[i]``."""
    alt_amsl_m = B[0] + up_m
    out[o] = _isa_p(alt_amsl_m) + B[1] * z[i]
    out[o + 1] = _isa_t(alt_amsl_m) - _KELVIN_AT_0_C + B[2] * z[i + 1]


def sense(y: FloatArray, bias: FloatArray, zi: FloatArray, ii: int, zm: FloatArray, im: int,
          zb: FloatArray, ib: int, walk: bool, ka: float, kg: float, sa: float, sg: float,
          M: FloatArray, B: FloatArray, out: FloatArray) -> None:  # fmt: skip
    """The three kernels on the plant kernel's state array ``y`` (:func:`sitl.dynamics.plant_array`)."""
    imu_kernel(y[18], y[19], y[20], y[10], y[11], y[12], bias, zi, ii, walk, ka, kg, sa, sg, out, 0)
    mag_kernel(y[6], y[7], y[8], y[9], M, zm, im, out, 6)
    baro_kernel(y[2], B, zb, ib, out, 9)


try:  # compiled once per machine (cached next to this file)
    import numba

    _jit = numba.njit(cache=True, fastmath=False, nogil=True)
    _q2m, _mtv, _isa_p, _isa_t = _jit(_q2m), _jit(_mtv), _jit(_isa_p), _jit(_isa_t)
    imu_kernel = _jit(imu_kernel)
    mag_kernel = _jit(mag_kernel)
    baro_kernel = _jit(baro_kernel)
    sense = _jit(sense)
except ImportError:  # pragma: no cover - numba is a declared dependency; this keeps the module importable
    pass
