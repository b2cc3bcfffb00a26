"""``sitl campaign``: scenario files flown with the real processes on a process pool, judged, reported.

Four cases from three files, two at a time: a circle swept over two seeds, a waypoint mission uploaded
with the MAVLink mission protocol that returns and lands, and a circle held to an impossible RMSE. The
exit status, the JSON lines, the JUnit XML and the summary say which passed; a bad file is refused with
its key before anything flies.
"""

from __future__ import annotations

import json
import os
import secrets
import shutil
import socket
import subprocess
import sys
import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from sitl.flight_data import load as load_flight
from sitl.flight_plot import PANELS, render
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


def _campaign(
    tmp_path: Path, *files: str, options: tuple[str, ...] = ("--jobs", "2"), out: str = "out",
    env: dict[str, str] | None = None,
) -> subprocess.CompletedProcess[str]:  # fmt: skip
    paths = []
    for i, text in enumerate(files):
        path = tmp_path / f"s{i}.toml"
        path.write_text(text, encoding="utf-8")
        paths.append(str(path))
    return subprocess.run(
        [sys.executable, "-m", "sitl.cli", "campaign", *paths, *options, "--out", str(tmp_path / out)],
        capture_output=True, text=True, timeout=600, cwd=REPO, check=False, env=env,
    )  # fmt: skip


def _results(folder: Path) -> dict[tuple[str, str], dict]:
    lines = [json.loads(line) for line in (folder / "results.jsonl").read_text().splitlines()]
    return {(r["name"], r["case"]): r for r in lines}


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
    # the failed case's flight is drawn in its folder (and named in the output); the passed ones' not
    assert (Path(strict["log_dir"]) / "flight.png").exists()
    assert f"plot of too strict: {Path(strict['log_dir']) / 'flight.png'}" in proc.stdout
    assert not (Path(by_title[("circle", "seed=1")]["log_dir"]) / "flight.png").exists()
    # the ground station's telemetry log of a real run plots too (frames converted, outputs in wire order)
    tlog = load_flight(Path(strict["log_dir"]) / "gcs.tlog")
    assert len(tlog.euler) > 5 and len(tlog.position) > 5 and tlog.outputs_wire_order
    assert [ax.get_title() for ax in render(tlog).axes] == list(PANELS)

    # the same files in one process: the same verdicts, the same flights to a few centimetres
    proc = _campaign(tmp_path, CIRCLE, MISSION, STRICT, options=("--transport", "inprocess"), out="inproc")
    assert proc.returncode == 1, proc.stdout + proc.stderr
    inproc = _results(tmp_path / "inproc")
    assert {k: r["passed"] for k, r in inproc.items()} == {k: r["passed"] for k, r in by_title.items()}
    for seed in ("seed=1", "seed=2"):
        udp_rmse = by_title[("circle", seed)]["metrics"]["tracking_rmse_m"]
        assert abs(inproc[("circle", seed)]["metrics"]["tracking_rmse_m"] - udp_rmse) < 0.03, (
            inproc,
            udp_rmse,
        )
    assert (Path(inproc[("too strict", "")]["log_dir"]) / "flight.png").exists()


def test_a_bad_scenario_file_is_refused_before_anything_flies(tmp_path: Path) -> None:
    proc = _campaign(tmp_path, CIRCLE.replace('kind = "circle"', 'kind = "spiral"'))
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert "s0.toml: fly.trajectory.kind: expected one of hover, step, circle, figure8" in proc.stderr
    assert not (tmp_path / "out").exists()


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.mark.slow
def test_a_campaign_runs_on_a_local_ray_cluster(tmp_path: Path) -> None:
    """A Ray head this test starts (token authentication, as Ray 2.5x defaults to), the cases as its
    tasks; the cluster is stopped whatever happens."""
    ray = Path(sys.executable).with_name("ray")
    token = tmp_path / "ray-token"
    token.write_text(secrets.token_hex(32), encoding="utf-8")
    temp = Path(tempfile.mkdtemp(prefix="ray-"))  # short: Ray's socket paths must fit 107 bytes
    env = {**os.environ, "RAY_AUTH_TOKEN_PATH": str(token), "RAY_USAGE_STATS_ENABLED": "0"}
    port = _free_port()
    head = [str(ray), "start", "--head", f"--port={port}", "--num-cpus=2", "--include-dashboard=false",
            "--disable-usage-stats", f"--temp-dir={temp}", "--node-ip-address=127.0.0.1"]  # fmt: skip
    started = subprocess.run(head, capture_output=True, text=True, timeout=180, env=env, check=False)
    try:
        assert started.returncode == 0, started.stdout + started.stderr
        proc = _campaign(tmp_path, CIRCLE, STRICT, env=env,
                         options=("--transport", "inprocess", "--ray", f"127.0.0.1:{port}"))  # fmt: skip
        out = proc.stdout + proc.stderr
        assert proc.returncode == 1, out
        assert "on Ray at 127.0.0.1:" in proc.stdout and "(2 CPUs)" in proc.stdout, out
        results = _results(tmp_path / "out")
        assert sorted(results) == [("circle", "seed=1"), ("circle", "seed=2"), ("too strict", "")]
        assert results[("circle", "seed=1")]["passed"] and results[("circle", "seed=2")]["passed"]
        assert not results[("too strict", "")]["passed"]
        assert (Path(results[("too strict", "")]["log_dir"]) / "flight.png").exists()
        root = ET.parse(tmp_path / "out" / "junit.xml").getroot()
        assert (root.get("tests"), root.get("failures")) == ("3", "1")
    finally:
        subprocess.run([str(ray), "stop", "--force"], capture_output=True, timeout=120, env=env, check=False)
        shutil.rmtree(temp, ignore_errors=True)


def test_an_unreachable_ray_cluster_is_an_error_before_anything_flies(tmp_path: Path) -> None:
    env = {**os.environ, "RAY_AUTH_MODE": "disabled"}
    proc = _campaign(tmp_path, CIRCLE, env=env, options=("--ray", f"127.0.0.1:{_free_port()}"))
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert "sitl campaign: error: --ray 127.0.0.1:" in proc.stderr
