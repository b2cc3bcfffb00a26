"""The plant's compiled kernel: derivative, RK4 loop and ground projection over float64 arrays.

One source for the physics of :mod:`sitl.dynamics`: scalar code over float64 arrays, compiled by numba
when it is installed (interpreted, the 16 derivative evaluations of a 4 ms advance would take longer
than the plant's share of a lockstep step) and run as plain Python otherwise (``NUMBA_DISABLE_JIT=1``
gives the interpreted path for debugging).

State array ``y``: the 18 integrated states of ``PlantState.flat`` (:data:`STATE_LEN`);
:func:`step_kernel` returns them followed by the specific force [m/s², FLU] and the resting flag.

Packed constants P (indices):
  0 m, 1 ixx, 2 iyy, 3 izz, 4 kf, 5 km, 6 1/T_m, 7 J_r, 8-10 linear drag, 11-13 quadratic drag,
  14-16 wind ENU, 17 V_full, 18 V_full − V_empty, 19 capacity Wh, 20 efficiency,
  21-24 τx per newton of rotor i, 25-28 τy per newton, 29-32 τz per newton, 33-36 spin (±1)
Flags F: 0 motor_lag, 1 rotor_gyro, 2 drag, 3 ground_contact, 4 battery_sag.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from autopilot.airframe import STANDARD_GRAVITY_M_S2, Vehicle

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

_N = 18  # pos 3, vel 3, quat 4, rate 3, rotor speeds 4, energy 1
STATE_LEN = _N  # the integrated states, for the array's users outside the kernel
_G = STANDARD_GRAVITY_M_S2

_P_LEN = 37


def _forces(y: FloatArray, w0: float, w1: float, w2: float, w3: float, P: FloatArray, F: IntArray,
            out: FloatArray) -> None:  # fmt: skip
    """Thrust, torques, body drag and the rotation matrix at state ``y`` into ``out`` (17 values)."""
    scale = 1.0
    if F[4]:
        used = y[17] / P[19]
        volts = P[17] - P[18] * (used if used < 1.0 else 1.0)
        scale = (volts / P[17]) ** 2
    kf = P[4] * scale
    f0, f1, f2, f3 = kf * w0 * w0, kf * w1 * w1, kf * w2 * w2, kf * w3 * w3
    qw, qx, qy, qz = y[6], y[7], y[8], y[9]
    r11 = 1.0 - 2.0 * (qy * qy + qz * qz)
    r12 = 2.0 * (qx * qy - qw * qz)
    r13 = 2.0 * (qx * qz + qw * qy)
    r21 = 2.0 * (qx * qy + qw * qz)
    r22 = 1.0 - 2.0 * (qx * qx + qz * qz)
    r23 = 2.0 * (qy * qz - qw * qx)
    r31 = 2.0 * (qx * qz - qw * qy)
    r32 = 2.0 * (qy * qz + qw * qx)
    r33 = 1.0 - 2.0 * (qx * qx + qy * qy)
    fdx = fdy = fdz = 0.0
    if F[2]:
        ax_, ay_, az_ = y[3] - P[14], y[4] - P[15], y[5] - P[16]
        ub = r11 * ax_ + r21 * ay_ + r31 * az_  # Rᵀ v_rel: air-relative velocity in FLU
        vb = r12 * ax_ + r22 * ay_ + r32 * az_
        wb = r13 * ax_ + r23 * ay_ + r33 * az_
        # F = −d ∘ v − c ∘ v |v| (vehicle file): quadratic drag scales with the air speed |v|,
        # not with each component's own |v_i|, so it is invariant under yaw when cx = cy
        speed = math.sqrt(ub * ub + vb * vb + wb * wb)
        fdx = -(P[8] + P[11] * speed) * ub
        fdy = -(P[9] + P[12] * speed) * vb
        fdz = -(P[10] + P[13] * speed) * wb
    out[0] = f0 + f1 + f2 + f3
    out[1] = P[21] * f0 + P[22] * f1 + P[23] * f2 + P[24] * f3  # eq. (8)-(10): Σ y_i F_i
    out[2] = P[25] * f0 + P[26] * f1 + P[27] * f2 + P[28] * f3  # −Σ x_i F_i
    out[3] = P[29] * f0 + P[30] * f1 + P[31] * f2 + P[32] * f3  # eq. (7)
    out[4], out[5], out[6] = fdx, fdy, fdz
    out[7], out[8], out[9] = r11, r12, r13
    out[10], out[11], out[12] = r21, r22, r23
    out[13], out[14], out[15] = r31, r32, r33
    out[16] = scale


def _derivative(y: FloatArray, cmd: FloatArray, P: FloatArray, F: IntArray, fo: FloatArray,
                dy: FloatArray) -> None:  # fmt: skip
    """ẏ at ``y`` into ``dy``; ``fo`` is scratch for :func:`_forces`."""
    w0, w1, w2, w3 = y[13], y[14], y[15], y[16]
    if F[0]:
        inv_tau = P[6]
        dy[13] = (cmd[0] - w0) * inv_tau
        dy[14] = (cmd[1] - w1) * inv_tau
        dy[15] = (cmd[2] - w2) * inv_tau
        dy[16] = (cmd[3] - w3) * inv_tau
    else:
        w0, w1, w2, w3 = cmd[0], cmd[1], cmd[2], cmd[3]
        dy[13] = dy[14] = dy[15] = dy[16] = 0.0
    _forces(y, w0, w1, w2, w3, P, F, fo)
    thrust, tx, ty, tz = fo[0], fo[1], fo[2], fo[3]
    p, q, r = y[10], y[11], y[12]
    if F[1]:
        # τ_g = −J_r Ω_r (ω × ẑ_b) = −J_r Ω_r (q, −p, 0), Ω_r = Σ spin_i ω_i = −ω1 + ω2 − ω3 + ω4
        omega_r = P[33] * w0 + P[34] * w1 + P[35] * w2 + P[36] * w3
        tx -= P[7] * omega_r * q
        ty += P[7] * omega_r * p
    inv_m = 1.0 / P[0]
    fdx, fdy, fbz = fo[4], fo[5], thrust + fo[6]
    # eq. (12): body force (thrust along +z_b plus drag) rotated to the world, minus gravity
    ax = (fo[7] * fdx + fo[8] * fdy + fo[9] * fbz) * inv_m
    ay = (fo[10] * fdx + fo[11] * fdy + fo[12] * fbz) * inv_m
    az = (fo[13] * fdx + fo[14] * fdy + fo[15] * fbz) * inv_m - _G
    ixx, iyy, izz = P[1], P[2], P[3]
    # eq. (17)-(19)
    dp = ((iyy - izz) * q * r + tx) / ixx
    dq = ((izz - ixx) * p * r + ty) / iyy
    dr = ((ixx - iyy) * p * q + tz) / izz
    if F[3] and y[2] <= 0.0 and az <= 0.0:
        # the ground supports the vehicle: no further fall, no tipping while resting
        ax = ay = az = dp = dq = dr = 0.0
    qw, qx, qy, qz = y[6], y[7], y[8], y[9]
    dy[0], dy[1], dy[2] = y[3], y[4], y[5]
    dy[3], dy[4], dy[5] = ax, ay, az
    # q̇ = ½ q ⊗ (0, ω)
    dy[6] = 0.5 * (-qx * p - qy * q - qz * r)
    dy[7] = 0.5 * (qw * p + qy * r - qz * q)
    dy[8] = 0.5 * (qw * q + qz * p - qx * r)
    dy[9] = 0.5 * (qw * r + qx * q - qy * p)
    dy[10], dy[11], dy[12] = dp, dq, dr
    # energy: mechanical rotor power Σ km ω³ over the drive efficiency [Wh/s]
    dy[17] = P[5] * fo[16] * (w0 * w0 * w0 + w1 * w1 * w1 + w2 * w2 * w2 + w3 * w3 * w3) / (P[20] * 3600.0)


def _resting(y: FloatArray, cmd: FloatArray, P: FloatArray, F: IntArray, fo: FloatArray,
             dy: FloatArray) -> bool:  # fmt: skip
    """On the ground and unable to lift off with ``cmd``."""
    _derivative(y, cmd, P, F, fo, dy)
    return bool(dy[5] <= 0.0)


def _ground_contact(y: FloatArray, cmd: FloatArray, P: FloatArray, F: IntArray, fo: FloatArray,
                    dy: FloatArray) -> None:  # fmt: skip
    """Project onto the ground: no sinking; resting (thrust cannot lift) means level and still."""
    y[2] = 0.0
    y[5] = max(y[5], 0.0)
    if _resting(y, cmd, P, F, fo, dy):
        qw, qx, qy, qz = y[6], y[7], y[8], y[9]
        yaw = math.atan2(2.0 * (qx * qy + qw * qz), 1.0 - 2.0 * (qy * qy + qz * qz))
        y[3] = y[4] = y[5] = 0.0
        y[10] = y[11] = y[12] = 0.0
        y[6], y[7], y[8], y[9] = math.cos(0.5 * yaw), 0.0, 0.0, math.sin(0.5 * yaw)


def _advance(y: FloatArray, cmd: FloatArray, n: int, h: float, P: FloatArray, F: IntArray,
             sf: FloatArray) -> None:  # fmt: skip
    """``n`` RK4 sub-steps of ``h`` s in place on ``y``, then the specific force at the end into ``sf``."""
    fo = np.empty(17)
    k1, k2, k3, k4 = np.empty(_N), np.empty(_N), np.empty(_N), np.empty(_N)
    tmp = np.empty(_N)
    h2, h6 = 0.5 * h, h / 6.0
    # the velocity at the start [m/s, ENU], and whether the ground took some of it away since
    v0x, v0y, v0z = y[3], y[4], y[5]
    stopped = False
    for _ in range(n):
        _derivative(y, cmd, P, F, fo, k1)
        for i in range(_N):
            tmp[i] = y[i] + h2 * k1[i]
        _derivative(tmp, cmd, P, F, fo, k2)
        for i in range(_N):
            tmp[i] = y[i] + h2 * k2[i]
        _derivative(tmp, cmd, P, F, fo, k3)
        for i in range(_N):
            tmp[i] = y[i] + h * k3[i]
        _derivative(tmp, cmd, P, F, fo, k4)
        for i in range(_N):
            y[i] += h6 * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i])
        qn = math.sqrt(y[6] * y[6] + y[7] * y[7] + y[8] * y[8] + y[9] * y[9])
        y[6] /= qn
        y[7] /= qn
        y[8] /= qn
        y[9] /= qn
        if F[3] and y[2] <= 0.0:
            vx, vy, vz = y[3], y[4], y[5]
            _ground_contact(y, cmd, P, F, fo, k1)
            stopped = stopped or y[3] != vx or y[4] != vy or y[5] != vz
    if not F[0]:
        y[13], y[14], y[15], y[16] = cmd[0], cmd[1], cmd[2], cmd[3]
    # what an ideal accelerometer reads at the final state
    inv_m = 1.0 / P[0]
    if F[3] and y[2] <= 0.0 and y[5] <= 0.0 and _resting(y, y[13:17].copy(), P, F, fo, k1):
        # resting: the ground carries what the rotors do not, so the reading is Rᵀ (0, 0, g)
        qw, qx, qy, qz = y[6], y[7], y[8], y[9]
        sf[0] = 2.0 * (qx * qz - qw * qy) * _G
        sf[1] = 2.0 * (qy * qz + qw * qx) * _G
        sf[2] = (1.0 - 2.0 * (qx * qx + qy * qy)) * _G
    else:
        _forces(y, y[13], y[14], y[15], y[16], P, F, fo)
        sf[0] = fo[4] * inv_m
        sf[1] = fo[5] * inv_m
        sf[2] = (fo[0] + fo[6]) * inv_m
    if stopped:
        # a touchdown in this advance: the ground stopped the vehicle within it, so the reading is the
        # mean specific force over the advance, Rᵀ (Δv / (n h) + g ẑ) (what an accelerometer that
        # integrates over the period reports), or the estimator keeps integrating the descent through
        # the ground (tests/unit/test_dynamics.py::test_touchdown_reaches_the_accelerometer)
        qw, qx, qy, qz = y[6], y[7], y[8], y[9]
        s = 1.0 / (n * h)
        ex, ey, ez = (y[3] - v0x) * s, (y[4] - v0y) * s, (y[5] - v0z) * s + _G
        sf[0] = (
            (1.0 - 2.0 * (qy * qy + qz * qz)) * ex
            + 2.0 * (qx * qy + qw * qz) * ey
            + 2.0 * (qx * qz - qw * qy) * ez
        )
        sf[1] = (
            2.0 * (qx * qy - qw * qz) * ex
            + (1.0 - 2.0 * (qx * qx + qz * qz)) * ey
            + 2.0 * (qy * qz + qw * qx) * ez
        )
        sf[2] = (
            2.0 * (qx * qz + qw * qy) * ex
            + 2.0 * (qy * qz - qw * qx) * ey
            + (1.0 - 2.0 * (qx * qx + qy * qy)) * ez
        )


def _clamp_speed(w: float, w_max: float) -> float:
    """A commanded rotor speed within ``[0, w_max]``; NaN or ±Inf → 0 (a broken command stops the rotor)."""
    if not math.isfinite(w):
        return 0.0
    return min(w_max, max(0.0, w))


def step_kernel(y0: FloatArray, c0: float, c1: float, c2: float, c3: float, w_max: float, n: int,
                h: float, ground_z: float, P: FloatArray, F: IntArray) -> FloatArray:  # fmt: skip
    """One :meth:`Plant.advance` in one call: a copy of the 18 states ``y0`` (ENU z absolute) advanced by
    ``n`` RK4 sub-steps of ``h`` s with the clamped command held, followed by the specific force at the
    end, then 1.0 if it rests on the ground, else 0.0 (22 values). The kernel integrates z above the
    ground, hence the shift in and out."""
    out = np.empty(_N + 4)
    y = out[:_N]
    for i in range(_N):
        y[i] = y0[i]
    y[2] -= ground_z
    cmd = np.empty(4)
    cmd[0] = _clamp_speed(c0, w_max)
    cmd[1] = _clamp_speed(c1, w_max)
    cmd[2] = _clamp_speed(c2, w_max)
    cmd[3] = _clamp_speed(c3, w_max)
    _advance(y, cmd, n, h, P, F, out[_N : _N + 3])
    out[_N + 3] = 1.0 if F[3] and y[2] <= 0.0 and y[5] <= 0.0 else 0.0
    y[2] += ground_z
    return out


def derivative_kernel(y: FloatArray, cmd: FloatArray, P: FloatArray, F: IntArray, dy: FloatArray) -> None:
    """ẏ of the 18 states at ``y`` into ``dy`` (:meth:`Plant.derivative`, for tests and analysis)."""
    fo = np.empty(17)
    _derivative(y, cmd, P, F, fo, dy)


try:  # compile the kernel once per machine (cached next to this file)
    import numba

    _jit = numba.njit(cache=True, fastmath=False, nogil=True)
    _forces = _jit(_forces)
    _derivative = _jit(_derivative)
    _resting = _jit(_resting)
    _ground_contact = _jit(_ground_contact)
    _advance = _jit(_advance)
    _clamp_speed = _jit(_clamp_speed)
    step_kernel = _jit(step_kernel)
    derivative_kernel = _jit(derivative_kernel)
    COMPILED = True
except ImportError:  # pragma: no cover - numba is a declared dependency; this keeps the module importable
    COMPILED = False


def pack_vehicle(vehicle: Vehicle) -> tuple[FloatArray, IntArray]:
    """Constants and option flags of ``vehicle`` for the kernel (layout above)."""
    opts = vehicle.options
    B = vehicle.effectiveness()  # the same rotor table the controller's mixer is derived from
    bat = vehicle.battery
    wind = vehicle.wind_enu_m_s if opts.wind else (0.0, 0.0, 0.0)
    P = np.array(
        [
            vehicle.mass_kg,
            *vehicle.inertia_kg_m2,
            vehicle.kf_n_s2,
            vehicle.km_nm_s2,
            1.0 / vehicle.motor_time_constant_s,
            vehicle.rotor_inertia_kg_m2,
            *vehicle.drag_linear_n_per_m_s,
            *vehicle.drag_quadratic_n_per_m2_s2,
            *wind,
            bat.voltage_full_v,
            bat.voltage_full_v - bat.voltage_empty_v,
            bat.capacity_wh,
            bat.efficiency,
            *B[1],
            *B[2],
            *B[3],
            *(float(r.spin) for r in vehicle.rotors),
        ],
        dtype=np.float64,
    )
    assert P.shape == (_P_LEN,)
    F = np.array(
        [opts.motor_lag, opts.rotor_gyro, opts.drag, opts.ground_contact, opts.battery_sag], dtype=np.int64
    )
    return P, F
