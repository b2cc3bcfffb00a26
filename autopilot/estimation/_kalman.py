"""Innovation gating in front of filterpy's ``KalmanFilter.update``."""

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


def gated_update(kf: Any, z: FloatArray, H: FloatArray, R: FloatArray, gate_sigma: float) -> UpdateResult:
    """Fuse ``z`` (column vector) into filterpy filter ``kf`` unless an axis exceeds ``gate_sigma``.

    ``S = H P Hᵀ + R`` is formed once here for the test; filterpy forms it again inside ``update``
    (the price of using its update unchanged).
    """
    y = z - H @ kf.x
    S = H @ kf.P @ H.T + R
    innovation = tuple(y[:, 0].tolist())
    ratio = 0.0
    for i, yi in enumerate(innovation):
        s_ii = float(S[i, i])
        r = abs(yi) / math.sqrt(s_ii) if s_ii > 0.0 else math.inf
        ratio = max(ratio, r)
    if not ratio <= gate_sigma:
        return UpdateResult(False, innovation, ratio)
    kf.update(z, R=R, H=H)
    return UpdateResult(True, innovation, ratio)
