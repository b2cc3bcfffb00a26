"""From commanded acceleration to desired attitude (seed steps 12–13).

Two forms, one per attitude law:

* :func:`euler_tilt` is the seed's eq. (27): small-angle roll and pitch at any heading ψ, divided by
  the exact specific thrust ``z̈_c + g``, then clamped.
* :func:`geometric_tilt` aligns the body z axis exactly with the specific-thrust vector
  (Lee et al. 2010, the seed's reference 3), which stays correct at large tilt.

Both clamp the tilt of the body z axis from vertical to ``tilt_max_rad``. Each clamp is a bound on the
horizontal command relative to the specific thrust, ``|(ẍ_c, ÿ_c)| ≤ r (z̈_c + g)``, with the ratio ``r``
of :func:`horizontal_limit_ratio`; the position PID limits its output and raises ``saturated_xy`` (its
anti-windup flag) with the same ratio, the same :func:`specific_thrust` and the same
:func:`limit_horizontal`, so the flag is set exactly when the clamp here is what bounds the tilt.
"""

from __future__ import annotations

import math

from autopilot.airframe import STANDARD_GRAVITY_M_S2
from autopilot.messages import AccelerationSetpoint, AttitudeSetpoint
from autopilot.rotation import euler_to_quat, matrix_to_quat

_G = STANDARD_GRAVITY_M_S2
_MIN_SPECIFIC_THRUST_M_S2 = 0.1 * _G  # guard for the division in eq. (27) (reached if acc_down > 0.9 g)


def specific_thrust(acc_up_m_s2: float) -> float:
    """The specific thrust ``z̈_c + g`` of eq. (27)–(28) [m/s²], kept above the division guard."""
    return max(_MIN_SPECIFIC_THRUST_M_S2, acc_up_m_s2 + _G)


def horizontal_limit_ratio(tilt_max_rad: float, *, geometric: bool) -> float:
    """Largest ``|(ẍ_c, ÿ_c)| / (z̈_c + g)`` that the tilt clamp of the selected law lets through.

    * :func:`euler_tilt` (eq. 27): the matrix of eq. (26) is orthogonal, so
      ``√(φ_d² + θ_d²) = |(ẍ_c, ÿ_c)| / (z̈_c + g)`` and clamping the angle at ``tilt_max`` clamps the
      ratio at ``tilt_max`` itself (the small-angle form, below ``tan(tilt_max)``).
    * :func:`geometric_tilt`: ``b₃ ∝ (ẍ_c, ÿ_c, z̈_c + g)`` tilts by ``atan(ratio)``, so ``tan(tilt_max)``.

    Args:
        tilt_max_rad: tilt clamp [rad], below π/2.
        geometric: True for :func:`geometric_tilt` (``ATT_LAW = 1``), False for :func:`euler_tilt`.
    """
    return math.tan(tilt_max_rad) if geometric else tilt_max_rad


def limit_horizontal(ax: float, ay: float, limit_m_s2: float) -> tuple[float, float, bool]:
    """Scale ``(ax, ay)`` down to length ``limit_m_s2``, keeping its direction.

    Returns:
        The limited ``(ax, ay)`` and whether the limit was active.
    """
    a_xy = math.hypot(ax, ay)
    if a_xy > limit_m_s2:
        scale = limit_m_s2 / a_xy
        return ax * scale, ay * scale, True
    return ax, ay, False


def euler_tilt(acc_sp: AccelerationSetpoint, tilt_max_rad: float) -> AttitudeSetpoint:
    """Seed eq. (27) with the tilt clamp.

        φ_d = (ẍ_c sψ − ÿ_c cψ) / (z̈_c + g),   θ_d = (ẍ_c cψ + ÿ_c sψ) / (z̈_c + g)

    The clamp limits ``√(φ_d² + θ_d²)``, which bounds the true tilt ``acos(cφ cθ)`` from above. It is
    applied to ``(ẍ_c, ÿ_c)`` before the rotation by ψ, which is the same thing because eq. (26)'s matrix
    is orthogonal, and lets the position PID share the one definition (:func:`horizontal_limit_ratio`).

    Args:
        acc_sp: commanded acceleration ẍ_c [m/s², ENU] and yaw ψ_d [rad].
        tilt_max_rad: tilt clamp [rad].

    Returns:
        Desired attitude ``(φ_d, θ_d, ψ_d)`` as a quaternion, the specific-thrust vector and the
        body-rate feed-forward of the yaw rate mapped through eq. (4).
    """
    ax, ay, az = acc_sp.acc_enu_m_s2
    spec = specific_thrust(az)
    ax, ay, _ = limit_horizontal(ax, ay, spec * horizontal_limit_ratio(tilt_max_rad, geometric=False))
    psi = acc_sp.yaw_rad
    s, c = math.sin(psi), math.cos(psi)
    roll = (ax * s - ay * c) / spec
    pitch = (ax * c + ay * s) / spec
    # yaw-rate feed-forward mapped through eq. (4): (p, q, r) = W(φ, θ) (0, 0, ψ̇)
    yaw_rate = acc_sp.yaw_rate_rad_s
    cos_pitch = math.cos(pitch)
    rate_ff = (
        -math.sin(pitch) * yaw_rate,
        math.sin(roll) * cos_pitch * yaw_rate,
        math.cos(roll) * cos_pitch * yaw_rate,
    )
    return AttitudeSetpoint(acc_sp.timestamp_us, euler_to_quat(roll, pitch, psi), (ax, ay, spec), rate_ff)


def geometric_tilt(acc_sp: AccelerationSetpoint, tilt_max_rad: float) -> AttitudeSetpoint:
    """Desired rotation whose body z axis is the specific-thrust direction ``ẍ_c + g ẑ``.

    The body x axis is chosen in the vertical plane of heading ψ_d (so the z-y-x yaw of the result is
    exactly ψ_d), a variant of Lee et al.'s ``b1c`` construction that keeps the seed's yaw meaning.

    Args:
        acc_sp: commanded acceleration ẍ_c [m/s², ENU] and yaw ψ_d [rad].
        tilt_max_rad: tilt clamp [rad], must be below π/2.
    """
    ax, ay, az = acc_sp.acc_enu_m_s2
    tz = specific_thrust(az)
    ax, ay, _ = limit_horizontal(ax, ay, tz * horizontal_limit_ratio(tilt_max_rad, geometric=True))
    norm = math.sqrt(ax * ax + ay * ay + tz * tz)
    b3x, b3y, b3z = ax / norm, ay / norm, tz / norm
    hx, hy = math.cos(acc_sp.yaw_rad), math.sin(acc_sp.yaw_rad)
    # b1 = h + β ẑ with b1 ⊥ b3  ⇒  β = −(h·b3)/b3z; b3z > 0 because the tilt is clamped below π/2.
    beta = -(hx * b3x + hy * b3y) / b3z
    n1 = math.sqrt(hx * hx + hy * hy + beta * beta)
    b1x, b1y, b1z = hx / n1, hy / n1, beta / n1
    # b2 = b3 × b1
    b2x = b3y * b1z - b3z * b1y
    b2y = b3z * b1x - b3x * b1z
    b2z = b3x * b1y - b3y * b1x
    R_d = (b1x, b2x, b3x, b1y, b2y, b3y, b1z, b2z, b3z)
    yaw_rate = acc_sp.yaw_rate_rad_s
    return AttitudeSetpoint(
        timestamp_us=acc_sp.timestamp_us,
        q_enu_flu_d=matrix_to_quat(R_d),
        thrust_acc_enu_m_s2=(ax, ay, tz),
        # world yaw rate (0, 0, ψ̇) expressed in the desired body frame: R_dᵀ ẑ ψ̇
        rate_flu_rad_s_d=(b1z * yaw_rate, b2z * yaw_rate, b3z * yaw_rate),
    )
