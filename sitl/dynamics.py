"""The plant: a pure rigid-body step of the seed's 12-state model, with the Limitations as options.

Model (seed step 9):

* translation in the world frame, ``m ẍ = −m g ẑ + R (0, 0, ΣF)ᵀ`` (eq. 12, 14–16), plus body drag;
* rotation in the body frame, ``I ω̇ = τ − ω × Iω`` (eq. 13, 17–19), plus rotor gyroscopic torque;
* attitude kinematics. The seed integrates Euler angles with eq. (5), which is singular at
  θ = ±π/2 (gimbal lock). Here the attitude is a unit quaternion ``q_enu_flu`` with
  ``q̇ = ½ q ⊗ (0, ω)``; tests check it agrees with eq. (5) away from ±90°.

Options from the seed's "Limitations", each switched by the vehicle file (``[model]``):

* ``motor_lag``: ``ω̇_i = (ω_cmd,i − ω_i)/T_m``, a first-order rotor-speed lag.
* ``rotor_gyro``: ``τ_g = −J_r Ω_r ω × ẑ_b`` with ``Ω_r = −ω1 + ω2 − ω3 + ω4`` (rotors 1, 3 turn in the
  −z_b sense).
* ``drag``: body-axis linear and quadratic drag on the air-relative velocity ``v`` (FLU),
  ``F = −d ∘ v − c ∘ v |v|`` with per-axis coefficients ``d``, ``c`` and the air speed ``|v|``.
* ``wind``: a steady wind ``wind_enu_m_s``; drag acts on ``v − wind``.
* ``ground_contact``: the ground ``z = 0`` carries the vehicle. A vehicle whose thrust cannot lift it
  rests there level (its yaw kept), with zero velocity and rate: it neither sinks nor bounces.
* ``battery_sag``: the drawn energy lowers the pack voltage, and kf and km scale with ``(V/V_full)²``.

Integration is classic fixed-step RK4 (sub-step ``substep_s``, default 1 ms) with the quaternion
renormalised after each sub-step. Rotor commands are held constant over a call to
:meth:`Plant.advance` (zero-order hold, as from a digital controller).

State is flattened to tuples of floats and the derivative is a closure over constants: a plant step
runs ~16 derivative evaluations per 4 ms control period, so numpy's per-call overhead would dominate.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from autopilot.airframe import STANDARD_GRAVITY_M_S2, Vehicle
from autopilot.rotation import QUAT_IDENTITY, Quat, Vec3, euler_to_quat, quat_to_euler

Vec4 = tuple[float, float, float, float]
_N = 18  # pos 3, vel 3, quat 4, rate 3, rotor speeds 4, energy 1
_G = STANDARD_GRAVITY_M_S2


@dataclass(frozen=True, slots=True)
class PlantState:
    """Ground-truth state of the plant.

    Attributes:
        time_us: simulated time [µs].
        pos_enu_m: centre of mass [m, ENU].
        vel_enu_m_s: velocity [m/s, ENU].
        q_enu_flu: attitude, body FLU → world ENU (Hamilton, w first).
        rate_flu_rad_s: body angular velocity ``(p, q, r)`` [rad/s].
        rotor_speed_rad_s: rotor speeds ω_1..ω_4 in seed numbering [rad/s].
        energy_used_wh: energy drawn from the battery [Wh].
        specific_force_flu_m_s2: what an ideal accelerometer reads: non-gravitational force / mass,
            including the ground's support when resting [m/s², FLU].
        on_ground: resting on the ground.
    """

    time_us: int
    pos_enu_m: Vec3
    vel_enu_m_s: Vec3
    q_enu_flu: Quat
    rate_flu_rad_s: Vec3
    rotor_speed_rad_s: Vec4
    energy_used_wh: float
    specific_force_flu_m_s2: Vec3
    on_ground: bool

    def flat(self) -> tuple[float, ...]:
        """The 18 integrated states as one tuple."""
        return (
            *self.pos_enu_m,
            *self.vel_enu_m_s,
            *self.q_enu_flu,
            *self.rate_flu_rad_s,
            *self.rotor_speed_rad_s,
            self.energy_used_wh,
        )

    @property
    def euler_rad(self) -> Vec3:
        """``(φ, θ, ψ)`` [rad]."""
        return quat_to_euler(self.q_enu_flu)


Derivative = Callable[[Sequence[float], Vec4], list[float]]


def _make_derivative(vehicle: Vehicle) -> tuple[Derivative, Callable[[Sequence[float]], Vec3]]:
    """Build ``f(y, ω_cmd) → ẏ`` and the specific-force function for ``vehicle`` (constants captured)."""
    opts = vehicle.options
    m = vehicle.mass_kg
    inv_m = 1.0 / m
    ixx, iyy, izz = vehicle.inertia_kg_m2
    kf, km = vehicle.kf_n_s2, vehicle.km_nm_s2
    B = vehicle.effectiveness()  # the same rotor table the controller's mixer is derived from
    bx = [float(v) for v in B[1]]  # τx per newton of each rotor
    by = [float(v) for v in B[2]]
    bz = [float(v) for v in B[3]]
    spins = [float(r.spin) for r in vehicle.rotors]
    inv_tau_m = 1.0 / vehicle.motor_time_constant_s
    jr = vehicle.rotor_inertia_kg_m2
    dlx, dly, dlz = vehicle.drag_linear_n_per_m_s
    dqx, dqy, dqz = vehicle.drag_quadratic_n_per_m2_s2
    wx_, wy_, wz_ = vehicle.wind_enu_m_s if opts.wind else (0.0, 0.0, 0.0)
    bat = vehicle.battery
    v_full, v_span, cap_wh, eff = (
        bat.voltage_full_v,
        bat.voltage_full_v - bat.voltage_empty_v,
        bat.capacity_wh,
        bat.efficiency,
    )
    motor_lag, rotor_gyro, drag = opts.motor_lag, opts.rotor_gyro, opts.drag
    ground, sag = opts.ground_contact, opts.battery_sag
    b0x, b1x, b2x, b3x = bx
    b0y, b1y, b2y, b3y = by
    b0z, b1z, b2z, b3z = bz
    s0, s1, s2, s3 = spins

    def forces(y: Sequence[float], w0: float, w1: float, w2: float, w3: float) -> tuple[float, ...]:
        """Thrust, torques and body drag at state y with rotor speeds w (shared by f and sensors)."""
        scale = 1.0
        if sag:
            volts = v_full - v_span * min(1.0, y[17] / cap_wh)
            scale = (volts / v_full) ** 2
        f0, f1, f2, f3 = (
            kf * scale * w0 * w0,
            kf * scale * w1 * w1,
            kf * scale * w2 * w2,
            kf * scale * w3 * w3,
        )
        thrust = f0 + f1 + f2 + f3
        tx = b0x * f0 + b1x * f1 + b2x * f2 + b3x * f3
        ty = b0y * f0 + b1y * f1 + b2y * f2 + b3y * f3
        tz = b0z * f0 + b1z * f1 + b2z * f2 + b3z * f3
        qw, qx, qy, qz = y[6], y[7], y[8], y[9]
        # rotation matrix body → world (only the entries needed)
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
        if drag:
            ax_, ay_, az_ = y[3] - wx_, y[4] - wy_, y[5] - wz_
            ub = r11 * ax_ + r21 * ay_ + r31 * az_  # Rᵀ v_rel: air-relative velocity in FLU
            vb = r12 * ax_ + r22 * ay_ + r32 * az_
            wb = r13 * ax_ + r23 * ay_ + r33 * az_
            # F = −d ∘ v − c ∘ v |v| (vehicle file): quadratic drag scales with the air speed |v|,
            # not with each component's own |v_i|, so it is invariant under yaw when cx = cy
            speed = math.sqrt(ub * ub + vb * vb + wb * wb)
            fdx = -(dlx + dqx * speed) * ub
            fdy = -(dly + dqy * speed) * vb
            fdz = -(dlz + dqz * speed) * wb
        return (thrust, tx, ty, tz, fdx, fdy, fdz, r11, r12, r13, r21, r22, r23, r31, r32, r33, scale)

    def f(y: Sequence[float], cmd: Vec4) -> list[float]:
        w0, w1, w2, w3 = y[13], y[14], y[15], y[16]
        if motor_lag:
            dw0 = (cmd[0] - w0) * inv_tau_m
            dw1 = (cmd[1] - w1) * inv_tau_m
            dw2 = (cmd[2] - w2) * inv_tau_m
            dw3 = (cmd[3] - w3) * inv_tau_m
        else:
            w0, w1, w2, w3 = cmd
            dw0 = dw1 = dw2 = dw3 = 0.0
        (thrust, tx, ty, tz, fdx, fdy, fdz, r11, r12, r13, r21, r22, r23, r31, r32, r33, scale) = forces(
            y, w0, w1, w2, w3
        )
        p, q, r = y[10], y[11], y[12]
        if rotor_gyro:
            # τ_g = −J_r Ω_r (ω × ẑ_b) = −J_r Ω_r (q, −p, 0)
            omega_r = s0 * w0 + s1 * w1 + s2 * w2 + s3 * w3
            tx -= jr * omega_r * q
            ty += jr * omega_r * p
        # eq. (12): body force (thrust along +z_b plus drag) rotated to world, minus gravity
        fbz = thrust + fdz
        ax = (r11 * fdx + r12 * fdy + r13 * fbz) * inv_m
        ay = (r21 * fdx + r22 * fdy + r23 * fbz) * inv_m
        az = (r31 * fdx + r32 * fdy + r33 * fbz) * inv_m - _G
        # eq. (17)–(19)
        dp = ((iyy - izz) * q * r + tx) / ixx
        dq = ((izz - ixx) * p * r + ty) / iyy
        dr = ((ixx - iyy) * p * q + tz) / izz
        if ground and y[2] <= 0.0 and az <= 0.0:
            # the ground supports the vehicle: no further fall, no tipping while resting
            ax = ay = az = dp = dq = dr = 0.0
        qw, qx, qy, qz = y[6], y[7], y[8], y[9]
        # q̇ = ½ q ⊗ (0, ω)
        dqw = 0.5 * (-qx * p - qy * q - qz * r)
        dqx = 0.5 * (qw * p + qy * r - qz * q)
        dqy = 0.5 * (qw * q + qz * p - qx * r)
        dqz = 0.5 * (qw * r + qx * q - qy * p)
        # energy: mechanical rotor power Σ km ω³ over the drive efficiency [Wh/s]
        de = km * scale * (w0 * w0 * w0 + w1 * w1 * w1 + w2 * w2 * w2 + w3 * w3 * w3) / (eff * 3600.0)
        return [y[3], y[4], y[5], ax, ay, az, dqw, dqx, dqy, dqz, dp, dq, dr, dw0, dw1, dw2, dw3, de]

    def specific_force(y: Sequence[float]) -> Vec3:
        fo = forces(y, y[13], y[14], y[15], y[16])
        return (fo[4] * inv_m, fo[5] * inv_m, (fo[0] + fo[6]) * inv_m)

    return f, specific_force


class Plant:
    """The plant model of one vehicle; immutable configuration, state passed in and out.

    Args:
        vehicle: the shared vehicle description (rotor table, mass, inertia, options).
        substep_s: RK4 step [s], default 1 ms.
        ground_z_m: height of the ground in ENU [m].
    """

    __slots__ = ("_derivative", "_specific_force", "ground_z_m", "substep_s", "vehicle")

    def __init__(self, vehicle: Vehicle, *, substep_s: float = 0.001, ground_z_m: float = 0.0) -> None:
        if not (substep_s > 0.0 and math.isfinite(substep_s)):
            raise ValueError(f"substep_s must be > 0, got {substep_s}")
        self.vehicle = vehicle
        self.substep_s = substep_s
        self.ground_z_m = ground_z_m
        self._derivative, self._specific_force = _make_derivative(vehicle)

    def initial_state(
        self,
        pos_enu_m: Vec3 = (0.0, 0.0, 0.0),
        *,
        yaw_rad: float = 0.0,
        q_enu_flu: Quat | None = None,
        vel_enu_m_s: Vec3 = (0.0, 0.0, 0.0),
        rate_flu_rad_s: Vec3 = (0.0, 0.0, 0.0),
        rotor_speed_rad_s: Vec4 = (0.0, 0.0, 0.0, 0.0),
        time_us: int = 0,
    ) -> PlantState:
        """A state at rest (by default on the ground at the origin, nose along ``yaw_rad``)."""
        q = q_enu_flu if q_enu_flu is not None else euler_to_quat(0.0, 0.0, yaw_rad)
        rel = (pos_enu_m[0], pos_enu_m[1], pos_enu_m[2] - self.ground_z_m)
        y = [*rel, *vel_enu_m_s, *q, *rate_flu_rad_s, *rotor_speed_rad_s, 0.0]
        return self._to_state(y, time_us)

    def derivative(self, state: PlantState, rotor_speed_cmd_rad_s: Vec4) -> tuple[float, ...]:
        """ẏ of the 18 flat states at ``state`` (for tests and analysis)."""
        y = list(state.flat())
        y[2] -= self.ground_z_m
        return tuple(self._derivative(y, rotor_speed_cmd_rad_s))

    def advance(
        self, state: PlantState, rotor_speed_cmd_rad_s: Sequence[float], duration_s: float
    ) -> PlantState:
        """Integrate for ``duration_s`` with the rotor-speed command held (zero-order hold).

        Args:
            state: state at the start.
            rotor_speed_cmd_rad_s: commanded ω_1..ω_4 [rad/s], seed numbering; clipped to [0, ω_max].
            duration_s: how long to integrate [s]; split into whole RK4 sub-steps of at most
                ``substep_s``.

        Returns:
            The state at ``time_us + duration``.
        """
        if not (duration_s >= 0.0 and math.isfinite(duration_s)):
            raise ValueError(f"duration_s must be finite and >= 0, got {duration_s}")
        w_max = self.vehicle.rotor_speed_max_rad_s
        c = [0.0 if not math.isfinite(w) else min(w_max, max(0.0, w)) for w in rotor_speed_cmd_rad_s]
        if len(c) != 4:
            raise ValueError("expected four rotor-speed commands")
        cmd: Vec4 = (c[0], c[1], c[2], c[3])
        n = max(1, math.ceil(duration_s / self.substep_s - 1e-9)) if duration_s > 0.0 else 0
        h = duration_s / n if n else 0.0
        y = list(state.flat())
        y[2] -= self.ground_z_m
        f = self._derivative
        ground = self.vehicle.options.ground_contact
        lag = self.vehicle.options.motor_lag
        h2, h6 = 0.5 * h, h / 6.0
        for _ in range(n):
            k1 = f(y, cmd)
            k2 = f([a + h2 * b for a, b in zip(y, k1, strict=True)], cmd)
            k3 = f([a + h2 * b for a, b in zip(y, k2, strict=True)], cmd)
            k4 = f([a + h * b for a, b in zip(y, k3, strict=True)], cmd)
            y = [
                a + h6 * (b1 + 2.0 * (b2 + b3) + b4)
                for a, b1, b2, b3, b4 in zip(y, k1, k2, k3, k4, strict=True)
            ]
            qn = math.sqrt(y[6] * y[6] + y[7] * y[7] + y[8] * y[8] + y[9] * y[9])
            y[6] /= qn
            y[7] /= qn
            y[8] /= qn
            y[9] /= qn
            if ground and y[2] <= 0.0:
                self._ground_contact(y, cmd)
        if not lag:
            y[13], y[14], y[15], y[16] = cmd
        return self._to_state(y, state.time_us + round(duration_s * 1e6))

    def _ground_contact(self, y: list[float], cmd: Vec4) -> None:
        """Project onto the ground: no sinking; resting (thrust cannot lift) means level and still."""
        y[2] = 0.0
        y[5] = max(y[5], 0.0)
        if self._derivative(y, cmd)[5] <= 0.0:
            _, _, yaw = quat_to_euler((y[6], y[7], y[8], y[9]))
            y[3] = y[4] = y[5] = 0.0
            y[10] = y[11] = y[12] = 0.0
            y[6], y[7], y[8], y[9] = euler_to_quat(0.0, 0.0, yaw)

    def _to_state(self, y: Sequence[float], time_us: int) -> PlantState:
        on_ground = self.vehicle.options.ground_contact and y[2] <= 0.0 and y[5] <= 0.0
        sf = self._specific_force(y)
        if on_ground and self._derivative(y, (y[13], y[14], y[15], y[16]))[5] <= 0.0:
            # resting: the ground pushes up with whatever the rotors do not carry
            qw, qx, qy, qz = y[6], y[7], y[8], y[9]
            # gravity reaction g ẑ_world expressed in body: Rᵀ (0, 0, g) − what thrust/drag already give
            gx = 2.0 * (qx * qz - qw * qy) * _G
            gy = 2.0 * (qy * qz + qw * qx) * _G
            gz = (1.0 - 2.0 * (qx * qx + qy * qy)) * _G
            sf = (gx, gy, gz)
        return PlantState(
            time_us=time_us,
            pos_enu_m=(y[0], y[1], y[2] + self.ground_z_m),
            vel_enu_m_s=(y[3], y[4], y[5]),
            q_enu_flu=(y[6], y[7], y[8], y[9]),
            rate_flu_rad_s=(y[10], y[11], y[12]),
            rotor_speed_rad_s=(y[13], y[14], y[15], y[16]),
            energy_used_wh=y[17],
            specific_force_flu_m_s2=sf,
            on_ground=on_ground,
        )


__all__ = ["QUAT_IDENTITY", "Plant", "PlantState"]
