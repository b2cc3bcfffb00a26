"""Flight metrics from ground truth, and a scenario's pass criteria applied to them (pure functions).

Inputs are the plant's truth samples (:class:`autopilot.messages.GroundTruth`, ``pos_enu_m`` about the
home) and, for tracking, the reference the vehicle was asked to follow (a function of simulated time,
e.g. :meth:`autopilot.trajectories.ReferenceTrajectory.reference`). Tilt is the angle between the body z
axis and the world's up (seed: the thrust direction, third column of R): cos θ = 1 − 2(q_x² + q_y²).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from autopilot.messages import GroundTruth
from autopilot.rotation import Vec3
from sitl.scenario import Criteria


@dataclass(frozen=True, slots=True)
class FlightMetrics:
    """What a flight measured.

    Attributes:
        duration_s: simulated time from the first to the last sample [s].
        tracking_rmse_m: RMS of the 3-D distance to the reference over the tracking window [m]
            (None: no reference, or no sample in the window).
        max_tilt_deg: largest tilt of the body z axis from vertical [deg].
        landing_distance_m: horizontal distance of the last sample from home [m].
        final_alt_m: height of the last sample above home [m].
    """

    duration_s: float
    tracking_rmse_m: float | None
    max_tilt_deg: float
    landing_distance_m: float
    final_alt_m: float


def tilt_deg(q_enu_flu: tuple[float, float, float, float]) -> float:
    """Tilt [deg] of a body→ENU attitude (Hamilton, w first): the body z axis against up."""
    _, x, y, _ = q_enu_flu
    norm = sum(c * c for c in q_enu_flu)
    cos_tilt = 1.0 - 2.0 * (x * x + y * y) / norm
    return math.degrees(math.acos(max(-1.0, min(1.0, cos_tilt))))


def measure(
    samples: Sequence[GroundTruth],
    reference: Callable[[float], Vec3] | None = None,
    window_s: tuple[float, float] | None = None,
) -> FlightMetrics:
    """The metrics of ``samples`` (at least one); tracking against ``reference(t_s)`` over
    ``window_s`` (simulated seconds, both ends included; None: every sample).

    Raises:
        ValueError: no samples.
    """
    if not samples:
        raise ValueError("no ground-truth samples to measure")
    errors: list[float] = []
    if reference is not None:
        lo, hi = window_s if window_s is not None else (-math.inf, math.inf)
        for s in samples:
            t = s.timestamp_us / 1e6
            if lo <= t <= hi:
                errors.append(math.dist(s.pos_enu_m, reference(t)))
    last = samples[-1]
    return FlightMetrics(
        duration_s=(last.timestamp_us - samples[0].timestamp_us) / 1e6,
        tracking_rmse_m=math.sqrt(sum(e * e for e in errors) / len(errors)) if errors else None,
        max_tilt_deg=max(tilt_deg(s.q_enu_flu) for s in samples),
        landing_distance_m=math.hypot(last.pos_enu_m[0], last.pos_enu_m[1]),
        final_alt_m=last.pos_enu_m[2],
    )


def judge(metrics: FlightMetrics, criteria: Criteria, texts: Sequence[str] = ()) -> list[str]:
    """Why the flight fails ``criteria`` (empty: it passes); ``texts``: the vehicle's STATUSTEXTs or
    log lines, searched for the expected failsafe."""
    why = []
    rmse = metrics.tracking_rmse_m
    if criteria.tracking_rmse_m is not None and (rmse is None or rmse > criteria.tracking_rmse_m):
        shown = "no samples to track" if rmse is None else f"{rmse:.3f} m"
        why.append(f"tracking RMSE {shown} > {criteria.tracking_rmse_m:g} m")
    if criteria.max_tilt_deg is not None and metrics.max_tilt_deg > criteria.max_tilt_deg:
        why.append(f"tilt {metrics.max_tilt_deg:.1f}° > {criteria.max_tilt_deg:g}°")
    if criteria.landing_distance_m is not None and metrics.landing_distance_m > criteria.landing_distance_m:
        why.append(f"landed {metrics.landing_distance_m:.2f} m from home > {criteria.landing_distance_m:g} m")
    if criteria.time_limit_s is not None and metrics.duration_s > criteria.time_limit_s:
        why.append(f"took {metrics.duration_s:.1f} s > {criteria.time_limit_s:g} s")
    if criteria.failsafe is not None and not any(criteria.failsafe.lower() in t.lower() for t in texts):
        why.append(f"no failsafe {criteria.failsafe!r}")
    return why
