"""Inner loop: attitude laws producing total thrust and body torque (seed steps 13–16).

* :class:`EulerAttitudePd` is the seed's eq. (29): PD on Euler-angle errors with body-rate damping,
  the yaw error wrapped to (−π, π] and its proportional term limited to ``k_d · MC_YAWRATE_MAX`` (a yaw
  rate request, as PX4 limits yaw rate), so a large heading change cannot take the thrust the
  allocator needs for lift; the commanded angular acceleration becomes torque through
  eq. (30), optionally with the gyroscopic term ``ω × Iω`` added back as feed-forward (step 15).
  Total thrust is eq. (28), optionally tilt-compensated (step 13).
* :class:`GeometricAttitude` is the SO(3) law of Lee, Leok and McClamroch (2010), the seed's
  reference 3, for large tilt: ``e_Ω = Ω − RᵀR_d Ω_d``, ``τ = I(−k_R e_R − k_Ω e_Ω) + Ω × IΩ`` and
  thrust ``f = m (ẍ_c + g ẑ)·R ẑ``, with the attitude error ``e_R = 2 sin(α/2) n`` of the rotation
  ``R_dᵀR = exp(α n^)``, ``α ∈ [0, π]``, rather than that paper's ``½ (R_dᵀR − RᵀR_d)^∨ = sin(α) n``,
  which vanishes at α = π (a 180° heading step never turns) and is weak near it. This is the error of
  T. Lee, "Exponential stability of an attitude tracking control system on SO(3) for large-angle
  rotational maneuvers", Systems & Control Letters 61 (2012), scaled by 2 so that both agree to first
  order (``e_R ≈ α n``, the same gains), and PX4's quaternion error ``2 · canonical(q⁻¹ q_d).imag``
  (``mc_att_control/AttitudeControl``, after Brescianini, Hehn and D'Andrea, "Nonlinear quadrocopter
  attitude control", ETH Zürich 2013).

Both return a :class:`~autopilot.messages.WrenchSetpoint` for the same mixer.
"""

from __future__ import annotations

import math

from autopilot.airframe import Vehicle
from autopilot.control.gains import AttitudeGains
from autopilot.messages import AttitudeSetpoint, VehicleState, WrenchSetpoint
from autopilot.rotation import Quat, Vec3, quat_to_euler, quat_to_matrix, wrap_pi

_COS_TILT_COMP_FLOOR = math.cos(math.radians(70.0))  # bound the tilt-compensation gain at 1/cos 70° ≈ 2.9
# |cos(α/2)| below which an attitude error counts as exactly α = π (both ways equally short): ~2e-9 rad,
# far above the rounding of a quaternion product, so the tie rule below decides and not the rounding
_HALF_TURN_TIE = 1e-9


class EulerAttitudePd:
    """Seed eq. (29)–(31): Euler-angle PD to angular acceleration, then torque and thrust."""

    __slots__ = ("_euler_d", "_gains", "_inertia", "_mass_kg", "_q_d")

    def __init__(self, vehicle: Vehicle, gains: AttitudeGains) -> None:
        self._inertia = vehicle.inertia_kg_m2
        self._mass_kg = vehicle.mass_kg
        self._gains = gains
        # The setpoint changes at the position-loop rate, this law runs 5× faster: convert q_d once.
        self._q_d: tuple[float, float, float, float] | None = None
        self._euler_d = (0.0, 0.0, 0.0)

    def set_gains(self, gains: AttitudeGains) -> None:
        """Use new gains from the next update on."""
        self._gains = gains

    def update(self, sp: AttitudeSetpoint, state: VehicleState) -> WrenchSetpoint:
        """One step of eq. (29) and (30).

        Args:
            sp: desired attitude, specific thrust [m/s², ENU] and body-rate feed-forward [rad/s, FLU].
            state: current attitude and body rates.

        Returns:
            Thrust ΣF [N] along +z_b and torque (τx, τy, τz) [N·m, FLU].
        """
        g = self._gains
        roll, pitch, yaw = quat_to_euler(state.q_enu_flu)
        if sp.q_enu_flu_d != self._q_d:
            self._q_d = sp.q_enu_flu_d
            self._euler_d = quat_to_euler(sp.q_enu_flu_d)
        roll_d, pitch_d, yaw_d = self._euler_d
        p, q, r = state.rate_flu_rad_s
        pd, qd, rd = sp.rate_flu_rad_s_d
        kpx, kpy, kpz = g.kp
        kdx, kdy, kdz = g.kd
        # eq. (29); the yaw error is wrapped so a setpoint across ±π turns the short way (step 14)
        dp = kpx * (roll_d - roll) + kdx * (pd - p)
        dq = kpy * (pitch_d - pitch) + kdy * (qd - q)
        # Limit the yaw rate the angle error asks for: k_p e + k_d (r_d − r) = k_d (k_p/k_d e + r_d − r)
        yaw_term = kpz * wrap_pi(yaw_d - yaw)
        if kdz > 0.0:
            lim = kdz * g.yaw_rate_max_rad_s
            yaw_term = min(lim, max(-lim, yaw_term))
        dr = yaw_term + kdz * (rd - r)
        ixx, iyy, izz = self._inertia
        # eq. (30) τ = I ω̇_c, plus ω × Iω (eq. 17–19 solved for τ) when feed-forward is on
        tx, ty, tz = ixx * dp, iyy * dq, izz * dr
        if g.gyro_feedforward:
            tx += (izz - iyy) * q * r
            ty += (ixx - izz) * p * r
            tz += (iyy - ixx) * p * q
        spec_z = sp.thrust_acc_enu_m_s2[2]
        thrust = self._mass_kg * spec_z  # eq. (28)
        if g.tilt_compensation:
            thrust /= max(_COS_TILT_COMP_FLOOR, math.cos(roll) * math.cos(pitch))
        return WrenchSetpoint(state.timestamp_us, max(0.0, thrust), (tx, ty, tz))


class GeometricAttitude:
    """SO(3) attitude law of Lee et al. (2010), sharing the seed's mixer."""

    __slots__ = ("_gains", "_inertia", "_mass_kg")

    def __init__(self, vehicle: Vehicle, gains: AttitudeGains) -> None:
        self._inertia = vehicle.inertia_kg_m2
        self._mass_kg = vehicle.mass_kg
        self._gains = gains

    def set_gains(self, gains: AttitudeGains) -> None:
        """Use new gains from the next update on."""
        self._gains = gains

    def update(self, sp: AttitudeSetpoint, state: VehicleState) -> WrenchSetpoint:
        """Torque from the rotation error on SO(3) and thrust projected on the current body z axis.

        Args:
            sp: desired attitude R_d, specific thrust [m/s², ENU] and Ω_d [rad/s, desired body frame].
            state: current attitude R and body rates Ω [rad/s, FLU].
        """
        R = quat_to_matrix(state.q_enu_flu)
        D = quat_to_matrix(sp.q_enu_flu_d)
        # E = R_dᵀ R
        e11 = D[0] * R[0] + D[3] * R[3] + D[6] * R[6]
        e12 = D[0] * R[1] + D[3] * R[4] + D[6] * R[7]
        e13 = D[0] * R[2] + D[3] * R[5] + D[6] * R[8]
        e21 = D[1] * R[0] + D[4] * R[3] + D[7] * R[6]
        e22 = D[1] * R[1] + D[4] * R[4] + D[7] * R[7]
        e23 = D[1] * R[2] + D[4] * R[5] + D[7] * R[8]
        e31 = D[2] * R[0] + D[5] * R[3] + D[8] * R[6]
        e32 = D[2] * R[1] + D[5] * R[4] + D[8] * R[7]
        e33 = D[2] * R[2] + D[5] * R[5] + D[8] * R[8]
        erx, ery, erz = _rotation_error(sp.q_enu_flu_d, state.q_enu_flu)
        # e_Ω = Ω − Eᵀ Ω_d
        wdx, wdy, wdz = sp.rate_flu_rad_s_d
        p, q, r = state.rate_flu_rad_s
        ewx = p - (e11 * wdx + e21 * wdy + e31 * wdz)
        ewy = q - (e12 * wdx + e22 * wdy + e32 * wdz)
        ewz = r - (e13 * wdx + e23 * wdy + e33 * wdz)
        g = self._gains
        krx, kry, krz = g.geo_kr
        kwx, kwy, kwz = g.geo_kw
        ixx, iyy, izz = self._inertia
        tx = ixx * (-krx * erx - kwx * ewx) + (izz - iyy) * q * r
        ty = iyy * (-kry * ery - kwy * ewy) + (ixx - izz) * p * r
        yaw_term = -krz * erz
        # the same yaw-rate limit as the Euler law: with e_R bounded away from 0 near π, a large heading
        # error turns at MC_YAWRATE_MAX, as the Euler law's wrapped error does (seed step 14)
        if kwz > 0.0:
            lim = kwz * g.yaw_rate_max_rad_s
            yaw_term = min(lim, max(-lim, yaw_term))
        tz = izz * (yaw_term - kwz * ewz) + (iyy - ixx) * p * q
        tax, tay, taz = sp.thrust_acc_enu_m_s2
        thrust = self._mass_kg * (tax * R[2] + tay * R[5] + taz * R[8])
        return WrenchSetpoint(state.timestamp_us, max(0.0, thrust), (tx, ty, tz))


def _rotation_error(q_d: Quat, q: Quat) -> Vec3:
    """Attitude error ``e_R = 2 sin(α/2) n`` of ``R_dᵀR = exp(α n^)``, the short way (α ∈ [0, π]).

    From the error quaternion ``q_e = q_d* ⊗ q = (cos(α/2), sin(α/2) n)``: ``e_R = ±2 vec(q_e)`` with the
    sign of its scalar part, which picks the rotation by at most π (q and −q are the same attitude).
    Near α = 0 it is ``α n``, as Lee et al.'s ``½ (E − Eᵀ)^∨ = sin(α) n``; at α = π it has its largest
    length, 2, where that one vanishes. At exactly π both ways are equally short and the scalar part
    carries no sign, so a fixed rule picks the turn: positive about z if the half turn has a heading
    part (as the Euler law, whose yaw error wrapped to (−π, π] turns +π about +z, seed step 14), else
    positive about x, then y. PX4 fixes the sign the same way (``Quaternion::canonical()`` makes the
    first non-zero component positive), in the order x, y, z.
    """
    dw, dx, dy, dz = q_d
    w, x, y, z = q
    # q_e = q_d* ⊗ q (Hamilton product, w first)
    ew = dw * w + dx * x + dy * y + dz * z
    ex = dw * x - dx * w - dy * z + dz * y
    ey = dw * y + dx * z - dy * w - dz * x
    ez = dw * z - dx * y + dy * x - dz * w
    if ew > _HALF_TURN_TIE:
        k = 2.0
    elif ew < -_HALF_TURN_TIE:
        k = -2.0
    else:  # a half turn: τ = −k_R e_R positive about z, else x, else y (e_R of that component < 0)
        first = ez if abs(ez) > _HALF_TURN_TIE else (ex if abs(ex) > _HALF_TURN_TIE else ey)
        k = 2.0 if first < 0.0 else -2.0
    return (k * ex, k * ey, k * ez)
