"""The in-process transport (sitl.closed_loop, sitl.campaign_inprocess): the same plant, failures and
flight core as the two processes, stepped together in one process."""

from __future__ import annotations

from pathlib import Path

import pytest

from autopilot.trajectories import ReferenceTrajectory
from sitl.campaign import run_case
from sitl.campaign_inprocess import build, plant_faults
from sitl.metrics import measure
from sitl.scenario import Criteria, Scenario

HOVER = ReferenceTrajectory(kind="hover", alt_m=3.0, duration_s=4.0, hover_s=4.0)


def _scenario(**kw: object) -> Scenario:
    base = {"name": "t", "source": Path("t.toml"), "trajectory": HOVER, "seed": 2}
    return Scenario(**{**base, **kw})  # type: ignore[arg-type]


def test_the_same_case_flies_the_same_flight_bit_for_bit() -> None:
    flights = []
    for _ in range(2):
        v = build(_scenario())
        v.run_until(lambda: False, 3.0)
        flights.append([(s.pos_enu_m, s.q_enu_flu) for s in v.truth])
    assert flights[0] == flights[1]
    assert len(flights[0]) == 750  # one truth sample per 4 ms step
    v = build(_scenario(seed=3))
    v.run_until(lambda: False, 3.0)
    assert [(s.pos_enu_m, s.q_enu_flu) for s in v.truth] != flights[0]  # the seed reaches the sensors


def test_a_motor_failure_acts_in_the_plant() -> None:
    calm, failed = build(_scenario()), build(_scenario(faults=("motor1_off@6",)))
    for v in (calm, failed):
        v.run_until(lambda: False, 8.0)
    assert abs(calm.truth[-1].pos_enu_m[2] - 3.0) < 0.3
    assert measure(failed.truth).max_tilt_deg > 45.0  # one rotor gone: it cannot hold its attitude
    assert measure(calm.truth).max_tilt_deg < 10.0


def test_link_faults_need_the_udp_transport(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="need the UDP transport"):
        plant_faults(_scenario(faults=("link_loss@5",)))
    result = run_case(_scenario(faults=("link_loss@5",)), tmp_path, "inprocess")
    assert result.error is not None and "need the UDP transport" in result.error and not result.passed


def test_a_mission_case_arms_flies_and_lands_and_writes_the_run_folder(tmp_path: Path) -> None:
    case = _scenario(trajectory=None, waypoints=((0.0, 0.0, 4.0), (5.0, 3.0, 4.0)),
                     criteria=Criteria(landing_distance_m=1.0, time_limit_s=90.0))  # fmt: skip
    result = run_case(case, tmp_path, "inprocess")
    assert result.passed, result
    assert result.metrics is not None and result.metrics.final_alt_m < 0.2
    assert 20.0 < result.sim_s < 90.0  # flew out to (5, 3) and back, then disarmed
    assert {p.name for p in tmp_path.iterdir()} >= {"flight.csv", "truth.csv", "summary.json"}


def test_an_unknown_transport_is_an_error_result(tmp_path: Path) -> None:
    result = run_case(_scenario(), tmp_path, "carrier-pigeon")
    assert result.error is not None and "expected one of udp, inprocess" in result.error
