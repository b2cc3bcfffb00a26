"""Rotations in the seed's conventions, as plain-float functions.

Conventions, stated once for the whole project:

* World frame ENU (x East, y North, z Up); body frame FLU (x forward, y left, z up).
* Euler angles are intrinsic z-y-x: yaw ψ about z, then pitch θ about the new y, then roll φ about the
  new x (seed, "Conventions" 3). ``R = Rz(ψ) Ry(θ) Rx(φ)`` maps body coordinates to world coordinates
  (seed eq. 1).
* Quaternions are Hamilton, scalar first ``(w, x, y, z)``; ``q_enu_flu`` rotates FLU body coordinates
  into ENU world coordinates, i.e. ``v_enu = q ⊗ v_flu ⊗ q*``. This is the convention of MAVLink,
  PX4 and MAVSDK as well, so only the frames change at the MAVLink edge, never the algebra.
* Matrices are row-major 9-tuples ``(r11, r12, r13, r21, ..., r33)``.

Everything here works on tuples of Python floats rather than numpy arrays: the control loop handles
3- and 4-vectors, where a numpy call's fixed overhead costs more than the dozen multiplications it
would do.
"""

from __future__ import annotations

import math

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]
Mat3 = tuple[float, float, float, float, float, float, float, float, float]

QUAT_IDENTITY: Quat = (1.0, 0.0, 0.0, 0.0)
TWO_PI = 2.0 * math.pi


def wrap_pi(angle_rad: float) -> float:
    """Wrap an angle to (−π, π] (seed step 14: a yaw error must be wrapped)."""
    wrapped = math.fmod(angle_rad + math.pi, TWO_PI)
    if wrapped <= 0.0:
        wrapped += TWO_PI
    return wrapped - math.pi


def euler_to_matrix(roll_rad: float, pitch_rad: float, yaw_rad: float) -> Mat3:
    """Body→world rotation ``R = Rz(ψ) Ry(θ) Rx(φ)`` of seed eq. (1)."""
    cf, sf = math.cos(roll_rad), math.sin(roll_rad)
    ct, st = math.cos(pitch_rad), math.sin(pitch_rad)
    cp, sp = math.cos(yaw_rad), math.sin(yaw_rad)
    return (
        cp * ct, sf * st * cp - sp * cf, sf * sp + st * cf * cp,
        sp * ct, sf * sp * st + cf * cp, -sf * cp + sp * st * cf,
        -st, sf * ct, cf * ct,
    )  # fmt: skip


def matrix_to_euler(R: Mat3) -> Vec3:
    """Invert seed eq. (1): return ``(φ, θ, ψ)`` in rad from a body→world matrix.

    Uses ``R31 = −sθ``, ``R32 = sφ cθ``, ``R33 = cφ cθ``, ``R21 = sψ cθ``, ``R11 = cψ cθ``.
    θ is in [−π/2, π/2]; φ and ψ are in (−π, π].
    """
    r31 = max(-1.0, min(1.0, R[6]))
    return (math.atan2(R[7], R[8]), -math.asin(r31), math.atan2(R[3], R[0]))


def euler_to_quat(roll_rad: float, pitch_rad: float, yaw_rad: float) -> Quat:
    """Quaternion ``q_z(ψ) ⊗ q_y(θ) ⊗ q_x(φ)``, the same rotation as seed eq. (1)."""
    cr, sr = math.cos(0.5 * roll_rad), math.sin(0.5 * roll_rad)
    cp, sp = math.cos(0.5 * pitch_rad), math.sin(0.5 * pitch_rad)
    cy, sy = math.cos(0.5 * yaw_rad), math.sin(0.5 * yaw_rad)
    return (
        cy * cp * cr + sy * sp * sr,
        cy * cp * sr - sy * sp * cr,
        cy * sp * cr + sy * cp * sr,
        sy * cp * cr - cy * sp * sr,
    )


def quat_to_matrix(q: Quat) -> Mat3:
    """Rotation matrix of a unit Hamilton quaternion ``(w, x, y, z)``."""
    w, x, y, z = q
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz = x * y, x * z, y * z
    wx, wy, wz = w * x, w * y, w * z
    return (
        1.0 - 2.0 * (yy + zz), 2.0 * (xy - wz), 2.0 * (xz + wy),
        2.0 * (xy + wz), 1.0 - 2.0 * (xx + zz), 2.0 * (yz - wx),
        2.0 * (xz - wy), 2.0 * (yz + wx), 1.0 - 2.0 * (xx + yy),
    )  # fmt: skip


def matrix_to_quat(R: Mat3) -> Quat:
    """Unit quaternion (w ≥ 0) of a rotation matrix (Shepperd's method, numerically safe)."""
    r11, r12, r13, r21, r22, r23, r31, r32, r33 = R
    trace = r11 + r22 + r33
    if trace > 0.0:
        s = 2.0 * math.sqrt(trace + 1.0)
        q = (0.25 * s, (r32 - r23) / s, (r13 - r31) / s, (r21 - r12) / s)
    elif r11 > r22 and r11 > r33:
        s = 2.0 * math.sqrt(1.0 + r11 - r22 - r33)
        q = ((r32 - r23) / s, 0.25 * s, (r12 + r21) / s, (r13 + r31) / s)
    elif r22 > r33:
        s = 2.0 * math.sqrt(1.0 + r22 - r11 - r33)
        q = ((r13 - r31) / s, (r12 + r21) / s, 0.25 * s, (r23 + r32) / s)
    else:
        s = 2.0 * math.sqrt(1.0 + r33 - r11 - r22)
        q = ((r21 - r12) / s, (r13 + r31) / s, (r23 + r32) / s, 0.25 * s)
    return quat_normalize(q if q[0] >= 0.0 else (-q[0], -q[1], -q[2], -q[3]))


def quat_to_euler(q: Quat) -> Vec3:
    """``(φ, θ, ψ)`` in rad of a unit quaternion (via seed eq. 1's entries)."""
    w, x, y, z = q
    r31 = 2.0 * (x * z - w * y)
    r32 = 2.0 * (y * z + w * x)
    r33 = 1.0 - 2.0 * (x * x + y * y)
    r21 = 2.0 * (x * y + w * z)
    r11 = 1.0 - 2.0 * (y * y + z * z)
    r31 = max(-1.0, min(1.0, r31))
    return (math.atan2(r32, r33), -math.asin(r31), math.atan2(r21, r11))


def quat_yaw(q: Quat) -> float:
    """The yaw ``ψ`` [rad] of :func:`quat_to_euler` alone."""
    w, x, y, z = q
    return math.atan2(2.0 * (x * y + w * z), 1.0 - 2.0 * (y * y + z * z))


def quat_multiply(a: Quat, b: Quat) -> Quat:
    """Hamilton product ``a ⊗ b``."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    )


def quat_conjugate(q: Quat) -> Quat:
    """Conjugate (the inverse of a unit quaternion)."""
    return (q[0], -q[1], -q[2], -q[3])


def quat_normalize(q: Quat) -> Quat:
    """Scale to unit norm; raises ``ValueError`` for a zero or non-finite quaternion."""
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    if not (n > 0.0 and math.isfinite(n)):
        raise ValueError(f"cannot normalise quaternion {q}")
    return (q[0] / n, q[1] / n, q[2] / n, q[3] / n)


def quat_rotate(q: Quat, v: Vec3) -> Vec3:
    """Rotate ``v`` by ``q``: for ``q_enu_flu`` this maps FLU coordinates to ENU."""
    w, x, y, z = q
    vx, vy, vz = v
    # t = 2 (q_vec × v); v' = v + w t + q_vec × t
    tx = 2.0 * (y * vz - z * vy)
    ty = 2.0 * (z * vx - x * vz)
    tz = 2.0 * (x * vy - y * vx)
    return (
        vx + w * tx + (y * tz - z * ty),
        vy + w * ty + (z * tx - x * tz),
        vz + w * tz + (x * ty - y * tx),
    )


def mat_t_vec(R: Mat3, v: Vec3) -> Vec3:
    """``Rᵀ v`` (seed eq. 2: the transpose maps world to body)."""
    return (
        R[0] * v[0] + R[3] * v[1] + R[6] * v[2],
        R[1] * v[0] + R[4] * v[1] + R[7] * v[2],
        R[2] * v[0] + R[5] * v[1] + R[8] * v[2],
    )


def mat_mul(A: Mat3, B: Mat3) -> Mat3:
    """``A B``."""
    return (
        A[0] * B[0] + A[1] * B[3] + A[2] * B[6],
        A[0] * B[1] + A[1] * B[4] + A[2] * B[7],
        A[0] * B[2] + A[1] * B[5] + A[2] * B[8],
        A[3] * B[0] + A[4] * B[3] + A[5] * B[6],
        A[3] * B[1] + A[4] * B[4] + A[5] * B[7],
        A[3] * B[2] + A[4] * B[5] + A[5] * B[8],
        A[6] * B[0] + A[7] * B[3] + A[8] * B[6],
        A[6] * B[1] + A[7] * B[4] + A[8] * B[7],
        A[6] * B[2] + A[7] * B[5] + A[8] * B[8],
    )


def cross(a: Vec3, b: Vec3) -> Vec3:
    """``a × b``."""
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def euler_rates_from_body_rates(roll_rad: float, pitch_rad: float, rate_flu_rad_s: Vec3) -> Vec3:
    """Seed eq. (5): ``(φ̇, θ̇, ψ̇)`` from body rates ``(p, q, r)``; singular at θ = ±π/2."""
    p, q, r = rate_flu_rad_s
    sf, cf = math.sin(roll_rad), math.cos(roll_rad)
    ct, tt = math.cos(pitch_rad), math.tan(pitch_rad)
    return (p + sf * tt * q + cf * tt * r, cf * q - sf * r, (sf * q + cf * r) / ct)


def body_rates_from_euler_rates(roll_rad: float, pitch_rad: float, euler_rates_rad_s: Vec3) -> Vec3:
    """Seed eq. (4): ``(p, q, r) = W(φ, θ) (φ̇, θ̇, ψ̇)``."""
    dphi, dtheta, dpsi = euler_rates_rad_s
    sf, cf = math.sin(roll_rad), math.cos(roll_rad)
    st, ct = math.sin(pitch_rad), math.cos(pitch_rad)
    return (dphi - st * dpsi, cf * dtheta + sf * ct * dpsi, -sf * dtheta + cf * ct * dpsi)
