"""Scenario files (sitl.scenario): what a full file gives, how a sweep expands, and that every mistake
names the file, the key and what was expected."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from autopilot.trajectories import ReferenceTrajectory
from sitl.scenario import Criteria, ScenarioError, load

FULL = """
name = "circle in a breeze"
[vehicle]
frame = "+"
home = [-33.87, 151.21, 40.0]
[environment]
wind_enu_m_s = [3.0, 0.0, 0.0]
gust_m_s = 1.5
noise_scale = 2.0
seed = 7
[params]
MPC_XY_VEL_MAX = 8.0
[[faults]]
at_s = 30.0
fault = "gps_off"
[[faults]]
at_s = 12.5
fault = "motor2_off"
[fly]
trajectory = { kind = "circle", radius_m = 1.0, freq_hz = 0.2, alt_m = 5.0, duration_s = 30.0 }
[criteria]
tracking_rmse_m = 0.5
max_tilt_deg = 35.0
failsafe = "gps lost"
"""


def _write(tmp_path: Path, text: str, name: str = "case.toml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def test_a_full_scenario(tmp_path: Path) -> None:
    [case] = load(_write(tmp_path, FULL))
    assert (case.name, case.frame, case.home, case.seed) == (
        "circle in a breeze",
        "+",
        (-33.87, 151.21, 40.0),
        7,
    )
    assert (case.wind_enu_m_s, case.gust_m_s, case.noise_scale) == ((3.0, 0.0, 0.0), 1.5, 2.0)
    assert case.params == {"MPC_XY_VEL_MAX": 8.0}
    assert case.faults == ("gps_off@30", "motor2_off@12.5")
    assert case.trajectory == ReferenceTrajectory(
        "circle", alt_m=5.0, duration_s=30.0, radius_m=1.0, freq_hz=0.2
    )
    assert case.criteria == Criteria(tracking_rmse_m=0.5, max_tilt_deg=35.0, failsafe="gps lost")
    assert (case.waypoints, case.plan, case.case) == ((), None, "")


def test_defaults_and_inline_waypoints(tmp_path: Path) -> None:
    [case] = load(_write(tmp_path, "[fly]\nwaypoints = [[0, 0, 10], [10.5, 0, 10]]\n", "square.toml"))
    assert (case.name, case.frame, case.home, case.seed, case.noise_scale) == ("square", "x", None, 0, 1.0)
    assert case.waypoints == ((0.0, 0.0, 10.0), (10.5, 0.0, 10.0))
    assert case.criteria == Criteria()


def test_a_plan_file_is_found_next_to_the_scenario(tmp_path: Path) -> None:
    item = {"type": "SimpleItem", "command": 22, "frame": 3, "params": [0, 0, 0, None, 47.4, 8.5, 10]}
    plan = {"fileType": "Plan", "mission": {"items": [item]}}
    (tmp_path / "survey.plan").write_text(json.dumps(plan), encoding="utf-8")
    [case] = load(_write(tmp_path, '[fly]\nplan = "survey.plan"\n'))
    assert case.plan == tmp_path / "survey.plan"
    (tmp_path / "survey.plan").write_text('{"fileType": "Plan", "mission": {"items": []}}', encoding="utf-8")
    with pytest.raises(
        ScenarioError, match=r"case\.toml: fly\.plan: expected a usable mission \(.*at least one"
    ):
        load(tmp_path / "case.toml")


def test_a_sweep_expands_into_the_grid(tmp_path: Path) -> None:
    text = FULL + '[sweep]\nseeds = [1, 2, 3]\n"params.PC_X_P" = [0.8, 0.95]\n'
    cases = load(_write(tmp_path, text))
    assert [c.case for c in cases] == [f"seed={s} PC_X_P={p}" for s in (1, 2, 3) for p in ("0.8", "0.95")]
    assert [(c.seed, c.params["PC_X_P"]) for c in cases][:2] == [(1, 0.8), (1, 0.95)]
    assert all(c.params["MPC_XY_VEL_MAX"] == 8.0 for c in cases)  # the base values stay


def test_wind_gusts_and_faults_sweep_too(tmp_path: Path) -> None:
    text = FULL + (
        '[sweep]\n"environment.wind_enu_m_s" = [[0, 0, 0], [3, -1, 0]]\n"environment.gust_m_s" = [0.5]\n'
        'faults = ["", "motor2_off@20"]\n'
    )
    cases = load(_write(tmp_path, text))
    assert [c.case for c in cases] == [
        "wind=0/0/0 gust=0.5 fault=none", "wind=0/0/0 gust=0.5 fault=motor2_off@20",
        "wind=3/-1/0 gust=0.5 fault=none", "wind=3/-1/0 gust=0.5 fault=motor2_off@20",
    ]  # fmt: skip
    base = load(_write(tmp_path, FULL))[0]
    assert cases[3].wind_enu_m_s == (3.0, -1.0, 0.0) and cases[3].gust_m_s == 0.5
    assert cases[0].faults == base.faults and cases[1].faults == (*base.faults, "motor2_off@20")


@pytest.mark.parametrize(
    ("text", "key", "expected"),
    [
        ("colour = 1\n", "colour", "one of the keys"),
        ('[vehicle]\nframe = "h"\n[fly]\nwaypoints = [[0,0,1]]\n', "vehicle.frame", 'expected "x" or "+"'),
        ("[vehicle]\nhome = [95, 0, 0]\n[fly]\nwaypoints = [[0,0,1]]\n", "vehicle.home", "lat in -90..90"),
        ("[environment]\nseed = -1\n[fly]\nwaypoints = [[0,0,1]]\n", "environment.seed", "an integer >= 0"),
        ("[environment]\nwind_enu_m_s = [1, 2]\n[fly]\nwaypoints = [[0,0,1]]\n", "environment.wind_enu_m_s",
         "three numbers"),
        ("[params]\nNO_SUCH = 1\n[fly]\nwaypoints = [[0,0,1]]\n", "params.NO_SUCH", "unknown parameter"),
        ('[params]\nMPC_XY_VEL_MAX = "fast"\n[fly]\nwaypoints = [[0,0,1]]\n', "params.MPC_XY_VEL_MAX",
         "a number"),
        ('[[faults]]\nat_s = 3\nfault = "gps_melted"\n[fly]\nwaypoints = [[0,0,1]]\n', "faults[0].fault",
         "a fault sitl plant --fault knows"),
        ('[[faults]]\nfault = "gps_off"\n[fly]\nwaypoints = [[0,0,1]]\n', "faults[0].at_s", "a value"),
        ("[fly]\n", "fly.", "exactly one of waypoints, plan, trajectory"),
        ('[fly]\nwaypoints = [[0,0,1]]\nplan = "a.plan"\n', "fly.", "exactly one of"),
        ("[fly]\nwaypoints = []\n", "fly.waypoints", "a non-empty array"),
        ('[fly]\nplan = "missing.plan"\n', "fly.plan", "a QGroundControl .plan file"),
        ('[fly]\ntrajectory = { kind = "spiral" }\n', "fly.trajectory.kind",
         "one of hover, step, circle, figure8"),
        ('[fly]\ntrajectory = { kind = "hover", alt_m = 0.1 }\n', "fly.trajectory.alt_m", "a number in [0.5"),
        ('[fly]\ntrajectory = { kind = "step", step_enu_m = [0, 0, -9] }\n', "fly.trajectory.step_enu_m",
         "ends at least 0.5 m above home"),
        ("[criteria]\nmax_tilt_deg = 200\n[fly]\nwaypoints = [[0,0,1]]\n", "criteria.max_tilt_deg",
         "[0, 180]"),
        ("[fly]\nwaypoints = [[0,0,1]]\n[sweep]\nseeds = [1, -2]\n", "sweep.seeds", "integers >= 0"),
        ('[fly]\nwaypoints = [[0,0,1]]\n[sweep]\n"params.MPC_XY_VEL_MAX" = [5, 1e9]\n',
         "sweep.params.MPC_XY_VEL_MAX", "outside"),
        ("[fly]\nwaypoints = [[0,0,1]]\n[sweep]\ngains = [1]\n", "sweep.gains",
         'seeds, "params.NAME", "environment.wind_enu_m_s", "environment.gust_m_s" or faults'),
        ('[fly]\nwaypoints = [[0,0,1]]\n[sweep]\n"environment.wind_enu_m_s" = [[1, 0]]\n',
         "sweep.environment.wind_enu_m_s", "[east, north, up] winds"),
        ('[fly]\nwaypoints = [[0,0,1]]\n[sweep]\n"environment.gust_m_s" = [1, 31]\n',
         "sweep.environment.gust_m_s", "numbers in [0, 30]"),
        ('[fly]\nwaypoints = [[0,0,1]]\n[sweep]\nfaults = ["gps_off@3", "gps_melted@4"]\n', "sweep.faults",
         "faults sitl plant --fault knows"),
        ("[fly]\nwaypoints = [[0,0,1]]\n[sweep]\nfaults = [3]\n", "sweep.faults",
         'fault texts "KIND@SECONDS"'),
    ],
)  # fmt: skip
def test_every_mistake_names_the_file_and_the_key(tmp_path: Path, text: str, key: str, expected: str) -> None:
    path = _write(tmp_path, text)
    with pytest.raises(ScenarioError) as err:
        load(path)
    message = str(err.value)
    assert message.startswith(f"{path}: {key}"), message
    assert expected in message, message


def test_a_missing_or_broken_file(tmp_path: Path) -> None:
    with pytest.raises(ScenarioError, match=r"nope\.toml: cannot be read"):
        load(tmp_path / "nope.toml")
    with pytest.raises(ScenarioError, match=r"bad\.toml: not TOML"):
        load(_write(tmp_path, "[fly\n", "bad.toml"))
