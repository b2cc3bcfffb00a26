"""Innovation gating around filterpy's ``KalmanFilter.update``, and a cheap small-matrix inverse for it."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class UpdateResult:
    """Outcome of one gated update.

    Attributes:
        accepted: the measurement was fused.
        innovation: ``z − H x`` per measurement axis (units of the measurement).
        test_ratio: ``max_i |innovation_i| / √S_ii`` [-].
    """

    accepted: bool
    innovation: tuple[float, ...]
    test_ratio: float


def small_inv(S: FloatArray) -> FloatArray:
    """Inverse of an innovation covariance, for filterpy's ``KalmanFilter.inv`` hook.

    ``numpy.linalg.inv`` spends far more time on its Python-level checks than on a 1×1 or 3×3
    inversion, and every fusion calls it; the reciprocal and the closed-form 3×3 inverse (adjugate
    over determinant) skip that overhead. ``S`` is symmetric positive definite here
    (``H P Hᵀ + R`` with ``R > 0``), so the closed form is well conditioned. Other sizes go to
    ``numpy.linalg.inv``.
    """
    n = S.shape[0]
    if n == 1:
        return 1.0 / S
    if n == 3:  # the 3-axis updates: gravity direction, tilt aiding, GPS position or velocity alone
        a, b, c, d, e, f, g, h, i = S.ravel().tolist()
        A, B, C = e * i - f * h, c * h - b * i, b * f - c * e
        k = 1.0 / (a * A + d * B + g * C)
        return np.array(
            [
                [A * k, B * k, C * k],
                [(f * g - d * i) * k, (a * i - c * g) * k, (c * d - a * f) * k],
                [(d * h - e * g) * k, (b * g - a * h) * k, (a * e - b * d) * k],
            ]
        )
    inv: FloatArray = np.asarray(np.linalg.inv(S), dtype=np.float64)
    return inv


def innovation_ratio(y: list[float], s_diag: list[float]) -> float:
    """``max_i |y_i| / √S_ii`` over the axes of ``y`` (∞ for a non-positive ``S_ii``)."""
    ratio = 0.0
    for yi, s_ii in zip(y, s_diag, strict=False):
        r = abs(yi) / math.sqrt(s_ii) if s_ii > 0.0 else math.inf
        ratio = max(ratio, r)
    return ratio


def gated_update(kf: Any, z: FloatArray, H: FloatArray, R: FloatArray, gate_sigma: float) -> UpdateResult:
    """Fuse ``z`` (column vector) into filterpy filter ``kf`` unless an axis exceeds ``gate_sigma``.

    filterpy's ``update`` forms the innovation ``y = z − H x`` and ``S = H P Hᵀ + R`` anyway and keeps
    them as ``kf.y`` and ``kf.S``, so the gate reads them after the update instead of forming ``S`` a
    second time; a rejected update is rolled back by restoring the prior ``x`` and ``P`` (filterpy
    rebinds both to new arrays in ``update``, so the prior ones are intact). Rejections are rare, so
    this costs one filterpy update per accepted measurement and nothing more.
    """
    x0, P0 = kf.x, kf.P
    kf.update(z, R=R, H=H)
    y = kf.y[:, 0].tolist()
    ratio = innovation_ratio(y, kf.S.diagonal().tolist())
    if not ratio <= gate_sigma:
        kf.x, kf.P = x0, P0
        return UpdateResult(False, tuple(y), ratio)
    return UpdateResult(True, tuple(y), ratio)
