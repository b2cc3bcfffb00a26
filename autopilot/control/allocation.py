"""Allocation: four demands → four rotor thrusts → rotor speeds (seed steps 16–22).

The mixer is not typed in: :class:`Allocator` derives ``M`` (eq. 32) from the vehicle's rotor table
(:func:`autopilot.airframe.effectiveness_matrix`) and inverts it numerically (eq. 34). The seed's
literal matrices are the test oracle.

Limits (eq. 37 and step 21): thrusts are kept in ``[0, F_max]`` before ``ω = √(F/kf)``. Two ways:

* ``priority=True`` (default), the seed's step-22 remedy: roll and pitch get the thrust range first
  (scaled down together, direction kept, only if they cannot fit at all), then yaw gets what is left
  (scaled down if needed), and the collective thrust is moved as far as the remaining room allows.
  While the roll/pitch demand fits it is delivered exactly.
* ``priority=False``: clip each motor on its own, which rotates the delivered torque and, on +,
  raises ΣF when a motor clips at zero (the vehicle climbs while under-rolling, step 22).
"""

from __future__ import annotations

import math

import numpy as np

from autopilot.airframe import FloatArray, Vehicle
from autopilot.messages import RotorCommand, WrenchSetpoint

Vec4 = tuple[float, float, float, float]


class Allocator:
    """Mixer and limits for one vehicle; stateless after construction."""

    __slots__ = (
        "_B",
        "_f_max",
        "_inv_l",
        "_kf",
        "_kf_over_km",
        "_m_inv",
        "_priority",
        "effectiveness",
        "mixer",
        "mixer_inverse",
    )

    def __init__(self, vehicle: Vehicle, *, priority: bool = True) -> None:
        self.effectiveness: FloatArray = vehicle.effectiveness()
        self.mixer: FloatArray = vehicle.seed_mixer()  # M of eq. (32), derived from geometry
        self.mixer_inverse: FloatArray = np.asarray(np.linalg.inv(self.mixer), dtype=np.float64)  # eq. (34)
        self._m_inv: tuple[Vec4, ...] = tuple(
            (float(r[0]), float(r[1]), float(r[2]), float(r[3])) for r in self.mixer_inverse
        )
        self._B: tuple[Vec4, ...] = tuple(
            (float(r[0]), float(r[1]), float(r[2]), float(r[3])) for r in self.effectiveness
        )
        self._inv_l = 1.0 / vehicle.moment_arm_m
        self._kf_over_km = vehicle.kf_n_s2 / vehicle.km_nm_s2
        self._kf = vehicle.kf_n_s2
        self._f_max = vehicle.thrust_max_per_rotor_n
        self._priority = priority
        if any(row[0] <= 0.0 for row in self._m_inv):
            raise ValueError("every rotor must carry part of the collective thrust")

    @property
    def priority(self) -> bool:
        """True when channel priority (seed step 22) is used."""
        return self._priority

    def demands(self, wrench: WrenchSetpoint) -> Vec4:
        """Seed eq. (31): ``u = (ΣF, τx/l, τy/l, τz kf/km)`` [N each]."""
        tx, ty, tz = wrench.torque_flu_nm
        return (wrench.thrust_n, tx * self._inv_l, ty * self._inv_l, tz * self._kf_over_km)

    def thrusts_unlimited(self, u: Vec4) -> Vec4:
        """Seed eq. (34)/(35): ``F = M⁻¹ u`` without limits [N]."""
        m = self._m_inv
        return (
            m[0][0] * u[0] + m[0][1] * u[1] + m[0][2] * u[2] + m[0][3] * u[3],
            m[1][0] * u[0] + m[1][1] * u[1] + m[1][2] * u[2] + m[1][3] * u[3],
            m[2][0] * u[0] + m[2][1] * u[1] + m[2][2] * u[2] + m[2][3] * u[3],
            m[3][0] * u[0] + m[3][1] * u[1] + m[3][2] * u[2] + m[3][3] * u[3],
        )

    def wrench_of(self, thrust_n: Vec4, timestamp_us: int = 0) -> WrenchSetpoint:
        """The thrust and torque that rotor thrusts ``F`` produce (effectiveness matrix times F)."""
        b = self._B
        f0, f1, f2, f3 = thrust_n
        return WrenchSetpoint(
            timestamp_us,
            b[0][0] * f0 + b[0][1] * f1 + b[0][2] * f2 + b[0][3] * f3,
            (
                b[1][0] * f0 + b[1][1] * f1 + b[1][2] * f2 + b[1][3] * f3,
                b[2][0] * f0 + b[2][1] * f1 + b[2][2] * f2 + b[2][3] * f3,
                b[3][0] * f0 + b[3][1] * f1 + b[3][2] * f2 + b[3][3] * f3,
            ),
        )

    def allocate(self, wrench: WrenchSetpoint) -> RotorCommand:
        """Rotor thrusts within ``[0, F_max]`` and rotor speeds (eq. 37) for a wrench demand.

        Raises:
            ValueError: a non-finite demand (the mixer never turns NaN into motor commands).
        """
        tx, ty, tz = wrench.torque_flu_nm
        if not (
            math.isfinite(wrench.thrust_n) and math.isfinite(tx) and math.isfinite(ty) and math.isfinite(tz)
        ):
            raise ValueError(f"non-finite wrench demand {wrench}")
        u1 = wrench.thrust_n
        u2, u3, u4 = tx * self._inv_l, ty * self._inv_l, tz * self._kf_over_km
        f_max = self._f_max
        if self._priority:
            thrusts, saturated = self._prioritised(u1, u2, u3, u4)
        else:
            raw = self.thrusts_unlimited((u1, u2, u3, u4))
            clipped = [min(f_max, max(0.0, f)) for f in raw]
            saturated = clipped != list(raw)
            thrusts = (clipped[0], clipped[1], clipped[2], clipped[3])
        kf = self._kf
        speeds = (
            math.sqrt(thrusts[0] / kf),
            math.sqrt(thrusts[1] / kf),
            math.sqrt(thrusts[2] / kf),
            math.sqrt(thrusts[3] / kf),
        )
        return RotorCommand(
            wrench.timestamp_us, thrusts, speeds, self.wrench_of(thrusts, wrench.timestamp_us), saturated
        )

    def _prioritised(self, u1: float, u2: float, u3: float, u4: float) -> tuple[Vec4, bool]:
        """Seed step 22: roll/pitch first, then yaw, then collective thrust absorbs the rest."""
        f_max = self._f_max
        m = self._m_inv
        rp = [row[1] * u2 + row[2] * u3 for row in m]
        yw = [row[3] * u4 for row in m]
        col = [row[0] for row in m]  # > 0 for every rotor (checked at construction)
        saturated = False
        # 1. roll and pitch: the spread between rotors must fit into [0, F_max]
        span = max(rp) - min(rp)
        if span > f_max:
            scale = f_max / span
            rp = [v * scale for v in rp]
            saturated = True
        # 2. yaw: largest k in [0, 1] with spread(rp + k·yw) ≤ F_max (pairwise linear constraints)
        k = 1.0
        for i in range(4):
            for j in range(4):
                slope = yw[i] - yw[j]
                if slope > 0.0:
                    k_ij = (f_max - (rp[i] - rp[j])) / slope
                    if k_ij < k:
                        k = max(0.0, k_ij)
        if k < 1.0:
            saturated = True
        d = [a + k * b for a, b in zip(rp, yw, strict=True)]
        # 3. collective: the feasible interval of ΣF given the differential part d
        lo = max(-d[i] / col[i] for i in range(4))
        hi = min((f_max - d[i]) / col[i] for i in range(4))
        s = u1
        if s < lo:
            s, saturated = lo, True
        elif s > hi:
            s, saturated = (hi if hi >= lo else lo), True
        out = [min(f_max, max(0.0, col[i] * s + d[i])) for i in range(4)]
        return (out[0], out[1], out[2], out[3]), saturated
