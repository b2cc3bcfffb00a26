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
_isfinite = math.isfinite
_sqrt = math.sqrt


def _clean_inverse(m: FloatArray) -> FloatArray:
    """``M⁻¹`` without LAPACK round-off: the seed's inverses (eq. 34) have exact zeros and entries of
    equal magnitude (±1/4, ±1/(2L), ±kF/(4kM)); LAPACK leaves ~1e-17 where a zero belongs and 1-ulp
    differences between equal entries, and which it leaves depends on the build. Entries below 1e-12
    of the largest become 0, and the rest are rounded to 12 significant digits, far below any
    physical meaning and enough to restore the equalities the allocator's yaw fast path relies on."""
    inv = np.asarray(np.linalg.inv(m), dtype=np.float64)
    scale = float(np.abs(inv).max())
    inv[np.abs(inv) < 1e-12 * scale] = 0.0
    return np.asarray([[float(f"{x:.12g}") for x in row] for row in inv], dtype=np.float64)


class Allocator:
    """Mixer and limits for one vehicle; stateless after construction."""

    __slots__ = (
        "_B",
        "_collective",
        "_f_max",
        "_inv_kf",
        "_inv_l",
        "_kf_over_km",
        "_m_inv",
        "_pairs",
        "_priority",
        "_yaw_split",
        "effectiveness",
        "mixer",
        "mixer_inverse",
    )

    def __init__(self, vehicle: Vehicle, *, priority: bool = True) -> None:
        self.effectiveness: FloatArray = vehicle.effectiveness()
        self.mixer: FloatArray = vehicle.seed_mixer()  # M of eq. (32), derived from geometry
        self.mixer_inverse: FloatArray = _clean_inverse(self.mixer)  # eq. (34)
        self._m_inv: tuple[Vec4, ...] = tuple(
            (float(r[0]), float(r[1]), float(r[2]), float(r[3])) for r in self.mixer_inverse
        )
        self._B: tuple[Vec4, ...] = tuple(
            (float(r[0]), float(r[1]), float(r[2]), float(r[3])) for r in self.effectiveness
        )
        self._inv_l = 1.0 / vehicle.moment_arm_m
        self._kf_over_km = vehicle.kf_n_s2 / vehicle.km_nm_s2
        self._inv_kf = 1.0 / vehicle.kf_n_s2
        self._collective: Vec4 = (self._m_inv[0][0], self._m_inv[1][0], self._m_inv[2][0], self._m_inv[3][0])
        # ordered rotor pairs whose yaw weights differ: the only pairs that can bound the yaw scale
        self._pairs: tuple[tuple[int, int], ...] = tuple(
            (i, j)
            for i in range(4)
            for j in range(4)
            # equal weights (to round-off) bound nothing; a 1-ulp difference would give a bogus bound
            if abs(self._m_inv[i][3] - self._m_inv[j][3]) > 1e-9 * max(abs(self._m_inv[i][3]), 1e-300)
        )
        # rotors whose yaw weight is +a and −a, when the yaw column has that form (fast path of step 2)
        yaw_col = [row[3] for row in self._m_inv]
        pos = tuple(i for i in range(4) if yaw_col[i] > 0.0)
        neg = tuple(i for i in range(4) if yaw_col[i] < 0.0)
        self._yaw_split: tuple[tuple[int, int], tuple[int, int]] | None = None
        if (
            len(pos) == 2
            and len(neg) == 2
            and math.isclose(min(abs(c) for c in yaw_col), max(abs(c) for c in yaw_col), rel_tol=1e-12)
        ):
            self._yaw_split = ((pos[0], pos[1]), (neg[0], neg[1]))
        self._f_max = vehicle.thrust_max_per_rotor_n
        self._priority = priority
        if min(self._collective) <= 0.0:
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
        u1 = wrench.thrust_n
        if not (_isfinite(u1) and _isfinite(tx) and _isfinite(ty) and _isfinite(tz)):
            raise ValueError(f"non-finite wrench demand {wrench}")
        # seed eq. (31): the four demands
        u2, u3, u4 = tx * self._inv_l, ty * self._inv_l, tz * self._kf_over_km
        (m00, m01, m02, m03), (m10, m11, m12, m13), (m20, m21, m22, m23), (m30, m31, m32, m33) = self._m_inv
        f_max = self._f_max
        # roll/pitch and yaw parts of eq. (34) per rotor; the collective part is m_i0 · u1
        r0, r1, r2, r3 = m01 * u2 + m02 * u3, m11 * u2 + m12 * u3, m21 * u2 + m22 * u3, m31 * u2 + m32 * u3
        y0, y1, y2, y3 = m03 * u4, m13 * u4, m23 * u4, m33 * u4
        if self._priority:
            f0, f1, f2, f3, saturated = self._prioritised(u1, (r0, r1, r2, r3), (y0, y1, y2, y3))
        else:
            f0 = min(f_max, max(0.0, m00 * u1 + r0 + y0))
            f1 = min(f_max, max(0.0, m10 * u1 + r1 + y1))
            f2 = min(f_max, max(0.0, m20 * u1 + r2 + y2))
            f3 = min(f_max, max(0.0, m30 * u1 + r3 + y3))
            saturated = (
                f0 != m00 * u1 + r0 + y0
                or f1 != m10 * u1 + r1 + y1
                or f2 != m20 * u1 + r2 + y2
                or f3 != m30 * u1 + r3 + y3
            )
        inv_kf = self._inv_kf
        speeds = (_sqrt(f0 * inv_kf), _sqrt(f1 * inv_kf), _sqrt(f2 * inv_kf), _sqrt(f3 * inv_kf))
        return RotorCommand(wrench.timestamp_us, (f0, f1, f2, f3), speeds, saturated)

    def _prioritised(self, u1: float, rp: Vec4, yw: Vec4) -> tuple[float, float, float, float, bool]:
        """Seed step 22: roll/pitch first, then yaw, then collective thrust absorbs the rest.

        Args:
            u1: demanded ΣF [N].
            rp: per-rotor roll/pitch thrust deviations [N].
            yw: per-rotor yaw thrust deviations [N].
        """
        f_max = self._f_max
        r0, r1, r2, r3 = rp
        saturated = False
        # 1. roll and pitch: their spread between rotors must fit into [0, F_max]
        span = max(r0, r1, r2, r3) - min(r0, r1, r2, r3)
        if span > f_max:
            scale = f_max / span
            r0, r1, r2, r3 = r0 * scale, r1 * scale, r2 * scale, r3 * scale
            saturated = True
        # 2. yaw: largest k in [0, 1] with spread(rp + k·yw) ≤ F_max. Each ordered rotor pair (i, j)
        # whose yaw deviation grows apart gives the linear bound k ≤ (F_max − (rp_i − rp_j))/(yw_i − yw_j).
        rps = (r0, r1, r2, r3)
        k = 1.0
        split = self._yaw_split
        if split is not None:
            # yaw weights ±a (every quad of the seed): the binding pair is the largest rp among the
            # rotors yaw pushes up against the smallest among those it pulls down
            up, down = split
            if yw[up[0]] < 0.0:
                up, down = down, up
            slope = 2.0 * yw[up[0]]  # yw_i − yw_j for i in up, j in down; 0 when there is no yaw demand
            if slope > 0.0:
                k_b = (f_max - (max(rps[up[0]], rps[up[1]]) - min(rps[down[0]], rps[down[1]]))) / slope
                if k_b < k:
                    k = k_b if k_b > 0.0 else 0.0
        else:
            for i, j in self._pairs:
                slope = yw[i] - yw[j]
                if slope > 0.0:
                    k_ij = (f_max - (rps[i] - rps[j])) / slope
                    if k_ij < k:
                        k = k_ij if k_ij > 0.0 else 0.0
        if k < 1.0:
            saturated = True
        d0, d1, d2, d3 = r0 + k * yw[0], r1 + k * yw[1], r2 + k * yw[2], r3 + k * yw[3]
        # 3. collective: the interval of ΣF that keeps every rotor in [0, F_max] given the deviations d
        c0, c1, c2, c3 = self._collective
        lo = max(-d0 / c0, -d1 / c1, -d2 / c2, -d3 / c3)
        hi = min((f_max - d0) / c0, (f_max - d1) / c1, (f_max - d2) / c2, (f_max - d3) / c3)
        s = u1
        if s < lo:
            s, saturated = lo, True
        elif s > hi:
            s, saturated = (hi if hi >= lo else lo), True
        return (
            min(f_max, max(0.0, c0 * s + d0)),
            min(f_max, max(0.0, c1 * s + d1)),
            min(f_max, max(0.0, c2 * s + d2)),
            min(f_max, max(0.0, c3 * s + d3)),
            saturated,
        )
