"""The one place where the project's frames meet MAVLink's (``frames-and-wiring.md`` §1–2).

Inside: world ENU, body FLU, seed rotor numbering. On the wire: world NED, body FRD, PX4/ArduPilot
output order. Every conversion here has a round-trip test; nothing outside ``autopilot/mavlink/`` and
``sitl/bridge.py`` may mention NED or FRD.

* vectors in the world frame: ``v_ned = (v_enu.y, v_enu.x, −v_enu.z)`` (an involution: the same map
  takes NED back to ENU);
* vectors in the body frame: ``v_frd = (v_flu.x, −v_flu.y, −v_flu.z)`` (also an involution);
* attitude: ``R_ned_frd = T · R_enu_flu · D`` with ``T`` the ENU↔NED permutation and ``D = diag(1, −1, −1)``;
  as quaternions ``q_ned_frd = q_T ⊗ q_enu_flu ⊗ q_D``, ``q_T = (0, √½, √½, 0)``, ``q_D = (0, 1, 0, 0)``;
* Euler angles: ``(φ, θ, ψ)_ned = (φ, −θ, π/2 − ψ)_enu``; compass heading ``= degrees(π/2 − ψ_enu) mod 360``;
  yaw rates change sign (clockwise positive in NED);
* the heading frame (forward, right, down, rotated by the yaw only: MAVLink's ``MAV_FRAME_BODY_NED`` as
  MAVSDK uses it) → NED by the rotation about down by the NED yaw.
"""

from __future__ import annotations

import math

from autopilot.airframe import Frame
from autopilot.rotation import Quat, Vec3, quat_multiply, quat_normalize, quat_to_euler, wrap_pi

_S = math.sqrt(0.5)
_Q_T: Quat = (0.0, _S, _S, 0.0)  # rotation taking ENU axes to NED axes (180° about (x+y)/√2)
_Q_D: Quat = (0.0, 1.0, 0.0, 0.0)  # 180° about body x: FLU ↔ FRD


def enu_to_ned(v_enu: Vec3) -> Vec3:
    """World vector ENU → NED (position, velocity, acceleration)."""
    return (v_enu[1], v_enu[0], -v_enu[2])


def ned_to_enu(v_ned: Vec3) -> Vec3:
    """World vector NED → ENU."""
    return (v_ned[1], v_ned[0], -v_ned[2])


def flu_to_frd(v_flu: Vec3) -> Vec3:
    """Body vector FLU → FRD (rates, specific force, magnetic field, torque)."""
    return (v_flu[0], -v_flu[1], -v_flu[2])


def frd_to_flu(v_frd: Vec3) -> Vec3:
    """Body vector FRD → FLU."""
    return (v_frd[0], -v_frd[1], -v_frd[2])


def _canonical(q: Quat) -> Quat:
    return q if q[0] >= 0.0 else (-q[0], -q[1], -q[2], -q[3])


def q_enu_flu_to_ned_frd(q_enu_flu: Quat) -> Quat:
    """Attitude quaternion body FLU → ENU into body FRD → NED (w ≥ 0)."""
    return _canonical(quat_normalize(quat_multiply(quat_multiply(_Q_T, q_enu_flu), _Q_D)))


def q_ned_frd_to_enu_flu(q_ned_frd: Quat) -> Quat:
    """Inverse of :func:`q_enu_flu_to_ned_frd` (both ``q_T`` and ``q_D`` are their own inverse up to sign)."""
    return _canonical(quat_normalize(quat_multiply(quat_multiply(_Q_T, q_ned_frd), _Q_D)))


def euler_enu_to_ned(roll_rad: float, pitch_rad: float, yaw_rad: float) -> Vec3:
    """Seed z-y-x Euler angles (ENU/FLU) → MAVLink roll, pitch, yaw (NED/FRD), yaw in (−π, π]."""
    return (roll_rad, -pitch_rad, wrap_pi(math.pi / 2.0 - yaw_rad))


def euler_ned_to_enu(roll_rad: float, pitch_rad: float, yaw_rad: float) -> Vec3:
    """MAVLink roll, pitch, yaw (NED/FRD) → seed Euler angles (ENU/FLU)."""
    return (roll_rad, -pitch_rad, wrap_pi(math.pi / 2.0 - yaw_rad))


def yaw_enu_to_ned(yaw_enu_rad: float) -> float:
    """ENU yaw (0 = nose east, counter-clockwise) → NED yaw (0 = north, clockwise) in (−π, π]."""
    return wrap_pi(math.pi / 2.0 - yaw_enu_rad)


def yaw_ned_to_enu(yaw_ned_rad: float) -> float:
    """NED yaw → ENU yaw in (−π, π]."""
    return wrap_pi(math.pi / 2.0 - yaw_ned_rad)


def yaw_rate_ned_to_enu(yaw_rate_ned_rad_s: float) -> float:
    """NED yaw rate (clockwise seen from above positive) → ENU yaw rate (counter-clockwise positive);
    the same map takes ENU back to NED."""
    return -yaw_rate_ned_rad_s


yaw_rate_enu_to_ned = yaw_rate_ned_to_enu


def heading_frd_to_ned(v_frd: Vec3, yaw_enu_rad: float) -> Vec3:
    """A vector in the heading frame (forward, right, down: the body frame without roll and pitch,
    MAV_FRAME_BODY_NED's meaning for MAVSDK's ``set_velocity_body``) → NED, for heading ``yaw_enu_rad``."""
    yaw_ned = math.pi / 2.0 - yaw_enu_rad
    c, s = math.cos(yaw_ned), math.sin(yaw_ned)
    return (c * v_frd[0] - s * v_frd[1], s * v_frd[0] + c * v_frd[1], v_frd[2])


def heading_deg(yaw_enu_rad: float) -> float:
    """Compass heading in [0, 360) degrees (MAVLink ``hdg``) from ENU yaw."""
    return math.degrees(math.pi / 2.0 - yaw_enu_rad) % 360.0


# Wire output channel k (0-based) carries seed rotor WIRE_TO_SEED[frame][k] (1-based), frames-and-wiring §2.
WIRE_TO_SEED: dict[Frame, tuple[int, int, int, int]] = {
    Frame.X: (2, 4, 1, 3),  # PX4/ArduPilot Quad-X: front-right, rear-left, front-left, rear-right
    Frame.PLUS: (4, 2, 1, 3),  # ArduPilot MOTOR_FRAME_TYPE_PLUS: right, left, front, back
}


def seed_to_wire(
    frame: Frame, per_rotor: tuple[float, float, float, float]
) -> tuple[float, float, float, float]:
    """Reorder per-rotor values from seed numbering to wire output order."""
    order = WIRE_TO_SEED[frame]
    return (
        per_rotor[order[0] - 1],
        per_rotor[order[1] - 1],
        per_rotor[order[2] - 1],
        per_rotor[order[3] - 1],
    )


# The inverse permutation: seed rotor i (0-based) is on wire channel _SEED_CHANNEL[frame][i].
_SEED_CHANNEL: dict[Frame, tuple[int, int, int, int]] = {
    frame: (order.index(1), order.index(2), order.index(3), order.index(4))
    for frame, order in WIRE_TO_SEED.items()
}


def wire_to_seed(
    frame: Frame, outputs: tuple[float, float, float, float]
) -> tuple[float, float, float, float]:
    """Reorder the first four wire outputs into seed rotor numbering."""
    c0, c1, c2, c3 = _SEED_CHANNEL[frame]
    return (outputs[c0], outputs[c1], outputs[c2], outputs[c3])


def quat_to_ned_euler(q_enu_flu: Quat) -> Vec3:
    """MAVLink roll, pitch, yaw [rad] (NED/FRD, z-y-x) of a body FLU → ENU attitude."""
    return quat_to_euler(q_enu_flu_to_ned_frd(q_enu_flu))
