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

The kernel (:mod:`sitl.plant_kernel`: derivative, RK4 loop, ground projection) is scalar code over
float64 arrays compiled with numba: a 4 ms control period is 16 derivative evaluations, which
interpreted Python cannot do within the plant's share of a lockstep step faster than real time
(``tools/bench_sitl.py`` prints the figures).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from autopilot.airframe import Vehicle
from autopilot.rotation import QUAT_IDENTITY, Quat, Vec3, euler_to_quat, quat_to_euler
from sitl.plant_kernel import STATE_LEN, FloatArray, derivative_kernel, pack_vehicle, step_kernel

Vec4 = tuple[float, float, float, float]
_PLAN_CACHE_SIZE = 16  # distinct advance durations remembered (a plant steps by one period)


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
    # The kernel's array of this state (plant_array; set by the Plant that made the state, None
    # otherwise, e.g. after dataclasses.replace): the next advance reads it instead of rebuilding it.
    _array: FloatArray | None = field(default=None, init=False, compare=False, repr=False)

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


def plant_array(state: PlantState) -> FloatArray:
    """The plant kernel's array of ``state`` (22 values: the 18 of :meth:`PlantState.flat`, the specific
    force [m/s², FLU], then 1.0 if resting on the ground else 0.0). Read-only: it may be the state's own."""
    y = state._array
    if y is None:
        y = np.array((*state.flat(), *state.specific_force_flu_m_s2, 1.0 if state.on_ground else 0.0))
    return y


class Plant:
    """The plant model of one vehicle; immutable configuration, state passed in and out.

    Args:
        vehicle: the shared vehicle description (rotor table, mass, inertia, options).
        substep_s: RK4 step [s], default 1 ms.
        ground_z_m: height of the ground in ENU [m].
    """

    __slots__ = ("_F", "_P", "_plans", "_w_max", "ground_z_m", "substep_s", "vehicle")

    def __init__(self, vehicle: Vehicle, *, substep_s: float = 0.001, ground_z_m: float = 0.0) -> None:
        if not (substep_s > 0.0 and math.isfinite(substep_s)):
            raise ValueError(f"substep_s must be > 0, got {substep_s}")
        self.vehicle = vehicle
        self.substep_s = substep_s
        self.ground_z_m = ground_z_m
        self._P, self._F = pack_vehicle(vehicle)
        self._w_max = vehicle.rotor_speed_max_rad_s
        self._plans: dict[float, tuple[int, float, int]] = {}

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
        y = np.array([*pos_enu_m, *vel_enu_m_s, *q, *rate_flu_rad_s, *rotor_speed_rad_s, 0.0])
        w = rotor_speed_rad_s
        # no sub-steps: the ground projection and the specific force of the state as given
        out = step_kernel(y, w[0], w[1], w[2], w[3], math.inf, 0, 0.0, self.ground_z_m, self._P, self._F)
        return self.state_of(out, time_us)

    def derivative(self, state: PlantState, rotor_speed_cmd_rad_s: Vec4) -> tuple[float, ...]:
        """ẏ of the 18 flat states at ``state`` (for tests and analysis)."""
        y = np.array(state.flat())
        y[2] -= self.ground_z_m
        dy = np.empty(STATE_LEN)
        derivative_kernel(y, np.array(rotor_speed_cmd_rad_s, dtype=np.float64), self._P, self._F, dy)
        return tuple(dy.tolist())

    def set_wind(self, wind_enu_m_s: Vec3) -> None:
        """The air's velocity [m/s, ENU] from the next advance on (a gust model changes it each step).

        Raises:
            ValueError: the vehicle has no drag (the wind acts through the drag alone) or a value is
                not finite.
        """
        if not self.vehicle.options.drag:
            raise ValueError("wind needs the drag option on: it acts on the vehicle through its drag")
        if not all(math.isfinite(v) for v in wind_enu_m_s):
            raise ValueError(f"wind must be finite, got {wind_enu_m_s}")
        self._P[14], self._P[15], self._P[16] = wind_enu_m_s

    def advance(
        self, state: PlantState, rotor_speed_cmd_rad_s: Sequence[float], duration_s: float
    ) -> PlantState:
        """Integrate for ``duration_s`` with the rotor-speed command held (zero-order hold).

        Args:
            state: state at the start.
            rotor_speed_cmd_rad_s: commanded ω_1..ω_4 [rad/s], seed numbering; clipped to [0, ω_max],
                NaN or ±Inf → 0.
            duration_s: how long to integrate [s]; split into whole RK4 sub-steps of at most
                ``substep_s``.

        Returns:
            The state at ``time_us + duration``.
        """
        return self.state_of(*self.advance_array(state, rotor_speed_cmd_rad_s, duration_s))

    def advance_array(
        self, state: PlantState, rotor_speed_cmd_rad_s: Sequence[float], duration_s: float
    ) -> tuple[FloatArray, int]:
        """:meth:`advance` as the kernel's array of the new state (:func:`plant_array`) and its time
        [µs]; :meth:`state_of` makes the state of them. The lockstep bridge samples the sensors from the
        array and makes the state after it has sent them. Arguments as for :meth:`advance`.
        """
        plan = self._plans.get(duration_s)
        if plan is None:
            plan = self._plan(duration_s)
        n, h, dt_us = plan
        if len(rotor_speed_cmd_rad_s) != 4:
            raise ValueError("expected four rotor-speed commands")
        c0, c1, c2, c3 = rotor_speed_cmd_rad_s
        out = step_kernel(
            plant_array(state), c0, c1, c2, c3, self._w_max, n, h, self.ground_z_m, self._P, self._F
        )
        return out, state.time_us + dt_us

    def _plan(self, duration_s: float) -> tuple[int, float, int]:
        """Sub-step count, sub-step [s] and duration [µs] of an advance by ``duration_s`` (cached: the
        plant steps by one fixed period)."""
        if not (duration_s >= 0.0 and math.isfinite(duration_s)):
            raise ValueError(f"duration_s must be finite and >= 0, got {duration_s}")
        n = max(1, math.ceil(duration_s / self.substep_s - 1e-9)) if duration_s > 0.0 else 0
        plan = (n, duration_s / n if n else 0.0, round(duration_s * 1e6))
        if len(self._plans) < _PLAN_CACHE_SIZE:
            self._plans[duration_s] = plan
        return plan

    def state_of(self, out: FloatArray, time_us: int) -> PlantState:
        """The state held in a kernel array ``out`` (:func:`plant_array`; it becomes the state's own)."""
        y = out.tolist()
        state = PlantState(
            time_us,
            (y[0], y[1], y[2]),
            (y[3], y[4], y[5]),
            (y[6], y[7], y[8], y[9]),
            (y[10], y[11], y[12]),
            (y[13], y[14], y[15], y[16]),
            y[17],
            (y[18], y[19], y[20]),
            y[21] != 0.0,
        )
        object.__setattr__(state, "_array", out)  # frozen: set once, by its maker
        return state


__all__ = ["QUAT_IDENTITY", "FloatArray", "Plant", "PlantState", "plant_array"]
