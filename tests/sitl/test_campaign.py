"""``sitl campaign``: scenario files flown with the real processes on a process pool, judged, reported.

Four cases from three files, two at a time: a circle swept over two seeds, a waypoint mission uploaded
with the MAVLink mission protocol that returns and lands, and a circle held to an impossible RMSE. The
exit status, the JSON lines, the JUnit XML and the summary say which passed; a bad file is refused with
its key before anything flies.
"""

from __future__ import annotations

import json
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from tests.sitl.procs import REPO

pytestmark = pytest.mark.sitl

CIRCLE = """
name = "circle"
[environment]
seed = 1
[fly]
trajectory = { kind = "circle", radius_m = 1.0, freq_hz = 0.2, alt_m = 3.0, duration_s = 10.0, hover_s = 8.0 }
[criteria]
tracking_rmse_m = 0.5
max_tilt_deg = 25.0
[sweep]
seeds = [1, 2]
"""

MISSION = """
name = "out and back"
[fly]
waypoints = [[0.0, 0.0, 5.0], [6.0, 4.0, 5.0]]
[criteria]
landing_distance_m = 2.0
max_tilt_deg = 30.0
time_limit_s = 120.0
"""

STRICT = """
name = "too strict"
[fly]
trajectory = { kind = "circle", radius_m = 1.0, freq_hz = 0.2, alt_m = 3.0, duration_s = 6.0, hover_s = 4.0 }
[criteria]
tracking_rmse_m = 0.001
"""


def _campaign(tmp_path: Path, *files: str) -> subprocess.CompletedProcess[str]:
    paths = []
    for i, text in enumerate(files):
        path = tmp_path / f"s{i}.toml"
        path.write_text(text, encoding="utf-8")
        paths.append(str(path))
    return subprocess.run(
        [sys.executable, "-m", "sitl.cli", "campaign", *paths, "--jobs", "2", "--out", str(tmp_path / "out")],
        capture_output=True, text=True, timeout=600, cwd=REPO, check=False,
    )  # fmt: skip


def test_a_campaign_flies_judges_and_reports(tmp_path: Path) -> None:
    proc = _campaign(tmp_path, CIRCLE, MISSION, STRICT)
    out = proc.stdout + proc.stderr
    assert proc.returncode == 1, out  # one case fails its criteria
    print(proc.stdout)
    lines = [json.loads(line) for line in (tmp_path / "out" / "results.jsonl").read_text().splitlines()]
    by_title = {(r["name"], r["case"]): r for r in lines}
    assert sorted(by_title) == [("circle", "seed=1"), ("circle", "seed=2"), ("out and back", ""),
                                ("too strict", "")]  # fmt: skip
    for key in [("circle", "seed=1"), ("circle", "seed=2"), ("out and back", "")]:
        assert by_title[key]["passed"], by_title[key]
    strict = by_title[("too strict", "")]
    assert not strict["passed"] and strict["error"] is None
    assert strict["failures"][0].startswith("tracking RMSE ") and strict["failures"][0].endswith("> 0.001 m")
    circle = by_title[("circle", "seed=1")]["metrics"]
    assert 0.0 < circle["tracking_rmse_m"] < 0.5 and circle["max_tilt_deg"] < 25.0
    mission = by_title[("out and back", "")]["metrics"]
    assert mission["landing_distance_m"] < 2.0 and mission["final_alt_m"] < 0.3, mission  # landed at home
    assert mission["duration_s"] > 10.0  # it flew out to the waypoint and back
    root = ET.parse(tmp_path / "out" / "junit.xml").getroot()
    assert (root.get("tests"), root.get("failures"), root.get("errors")) == ("4", "1", "0")
    summary = (tmp_path / "out" / "summary.txt").read_text(encoding="utf-8")
    assert summary.endswith("3 of 4 cases passed\n"), summary
    assert all((Path(r["log_dir"]) / "truth.csv").exists() for r in lines)


def test_a_bad_scenario_file_is_refused_before_anything_flies(tmp_path: Path) -> None:
    proc = _campaign(tmp_path, CIRCLE.replace('kind = "circle"', 'kind = "spiral"'))
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert "s0.toml: fly.trajectory.kind: expected one of hover, step, circle, figure8" in proc.stderr
    assert not (tmp_path / "out").exists()
