"""Flight metrics and pass criteria (sitl.metrics) on hand-made truth samples."""

from __future__ import annotations

import math

import pytest

from autopilot.messages import GroundTruth
from sitl.metrics import judge, measure, tilt_deg
from sitl.scenario import Criteria


def _truth(t_s: float, pos: tuple[float, float, float], roll_deg: float = 0.0) -> GroundTruth:
    h = math.radians(roll_deg) / 2
    return GroundTruth(
        timestamp_us=round(t_s * 1e6), lat_deg=0.0, lon_deg=0.0, alt_amsl_m=0.0, pos_enu_m=pos,
        vel_enu_m_s=(0.0, 0.0, 0.0), q_enu_flu=(math.cos(h), math.sin(h), 0.0, 0.0),
        rate_flu_rad_s=(0.0, 0.0, 0.0), accel_flu_m_s2=(0.0, 0.0, 9.81),
    )  # fmt: skip


def test_tilt_of_roll_pitch_and_yaw() -> None:
    assert tilt_deg((1.0, 0.0, 0.0, 0.0)) == 0.0
    half = math.radians(30.0) / 2
    assert tilt_deg((math.cos(half), math.sin(half), 0.0, 0.0)) == pytest.approx(30.0)  # roll
    assert tilt_deg((math.cos(half), 0.0, math.sin(half), 0.0)) == pytest.approx(30.0)  # pitch
    assert tilt_deg((math.cos(half), 0.0, 0.0, math.sin(half))) == pytest.approx(0.0, abs=1e-6)  # yaw only
    assert tilt_deg((2.0, 0.0, 0.0, 0.0)) == 0.0  # not normalised: still an angle


def test_measure_tracking_tilt_landing() -> None:
    samples = [_truth(0.0, (0.0, 0.0, 0.0)), _truth(1.0, (0.0, 0.3, 5.0), 12.0), _truth(2.0, (0.0, 0.4, 5.0)),
               _truth(3.0, (3.0, 4.0, 0.1), 4.0)]  # fmt: skip
    m = measure(samples, reference=lambda t: (0.0, 0.0, 5.0), window_s=(1.0, 2.0))
    assert m.tracking_rmse_m == pytest.approx(math.sqrt((0.09 + 0.16) / 2))
    assert (m.duration_s, m.landing_distance_m, m.final_alt_m) == (3.0, 5.0, 0.1)
    assert m.max_tilt_deg == pytest.approx(12.0)
    assert measure(samples).tracking_rmse_m is None
    assert measure(samples, lambda t: (0.0, 0.0, 0.0), (10.0, 20.0)).tracking_rmse_m is None  # none inside
    with pytest.raises(ValueError, match="no ground-truth samples"):
        measure([])


def test_judge_names_every_criterion_missed() -> None:
    samples = [_truth(0.0, (0.0, 0.0, 0.0)), _truth(100.0, (3.0, 4.0, 0.0), 40.0)]
    m = measure(samples, lambda t: (0.0, 0.0, 0.0))
    strict = Criteria(tracking_rmse_m=1.0, max_tilt_deg=35.0, landing_distance_m=2.0, time_limit_s=60.0,
                      failsafe="gps lost")  # fmt: skip
    why = judge(m, strict, ["Failsafe: data link lost: hold"])
    assert why == [
        f"tracking RMSE {m.tracking_rmse_m:.3f} m > 1 m",
        "tilt 40.0° > 35°",
        "landed 5.00 m from home > 2 m",
        "took 100.0 s > 60 s",
        "no failsafe 'gps lost'",
    ]
    loose = Criteria(tracking_rmse_m=10.0, max_tilt_deg=45.0, landing_distance_m=6.0, time_limit_s=120.0,
                     failsafe="GPS LOST")  # fmt: skip
    assert judge(m, loose, ["Failsafe: gps lost: hold"]) == []
    assert judge(m, Criteria()) == []
    assert judge(measure(samples), Criteria(tracking_rmse_m=1.0)) == [
        "tracking RMSE no samples to track > 1 m"
    ]
