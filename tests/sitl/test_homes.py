"""Homes anywhere on Earth, flown by the real processes: ``sitl run``, ``sitl demo``, ``autopilot --home``.

Each quadrant of the globe (and a pole) is flown in lockstep with a short scripted flight through
``sitl run`` and with the MAVSDK survey of ``sitl demo``, in the spellings a user types
(``--home -33.87,151.21,40``, ``--home=…``, ``PX4_HOME_LAT/LON/ALT``). Each checks that the flight
lands where it should, that the estimator's origin is the home, and that what the vehicle reports
(GLOBAL_POSITION_INT in the ground link's tlog, MAVSDK's HOME_POSITION) is at the home's latitude
and longitude. Bad homes and children that fail to start get one line, never a traceback.
"""

from __future__ import annotations

import os
import re
import socket
from pathlib import Path

import pymap3d
import pytest
from pymavlink import mavutil

from tests.sitl.procs import fly, read_csv, read_json, spawn

pytestmark = pytest.mark.sitl

Lla = tuple[float, float, float]
HOMES: dict[str, Lla] = {
    "NE-Zurich": (47.397742, 8.545594, 488.0),
    "SE-Sydney": (-33.87, 151.21, 40.0),
    "SW-Santiago": (-33.45, -70.67, 570.0),
    "NW-Seattle": (47.61, -122.33, 50.0),
    "N-pole": (90.0, 0.0, 0.0),
}
# take off to 3 m, fly 8 m east and 6 m north, land there
SCRIPT = "0:0,0,3;3:8,6,3;6:8,6,0"
DURATION_S = 12.0
TARGET_ENU = (8.0, 6.0)
EPHEMERAL = ("--autopilot-arg=--gcs-port=0", "--autopilot-arg=--api-port=0")


def home_words(spelling: str, home: Lla) -> tuple[list[str], dict[str, str]]:
    """Command-line words and environment of one spelling of ``home``."""
    text = ",".join(repr(v) for v in home)
    if spelling == "two words":
        return ["--home", text], {}
    if spelling == "one word":
        return [f"--home={text}"], {}
    return [], dict(zip(("PX4_HOME_LAT", "PX4_HOME_LON", "PX4_HOME_ALT"), text.split(","), strict=True))


def last_global_position(tlog: Path) -> tuple[float, float, float]:
    """(lat [deg], lon [deg], alt [m AMSL]) of the last GLOBAL_POSITION_INT the vehicle sent."""
    log = mavutil.mavlink_connection(str(tlog), dialect="common")
    last = None
    while (msg := log.recv_match(type="GLOBAL_POSITION_INT")) is not None:
        last = msg
    assert last is not None, f"no GLOBAL_POSITION_INT in {tlog}"
    return last.lat * 1e-7, last.lon * 1e-7, last.alt * 1e-3


def horizontal_m(lat: float, lon: float, home: Lla, expected_enu: tuple[float, float]) -> float:
    e, n, _ = pymap3d.geodetic2enu(lat, lon, home[2], *home)
    return float(((e - expected_enu[0]) ** 2 + (n - expected_enu[1]) ** 2) ** 0.5)


@pytest.mark.parametrize(
    ("place", "spelling"),
    [
        ("NE-Zurich", "two words"),
        ("SE-Sydney", "two words"),  # the spelling argparse refused
        ("SW-Santiago", "one word"),  # the spelling sitl run used to hand on as two words
        ("NW-Seattle", "environment"),
        ("N-pole", "one word"),
    ],
)
def test_sitl_run_flies_and_lands_at_the_home(tmp_path: Path, place: str, spelling: str) -> None:
    home = HOMES[place]
    words, env = home_words(spelling, home)
    run = spawn(
        [
            "-m",
            "sitl.cli",
            "run",
            *words,
            "--script",
            SCRIPT,
            "--duration",
            str(DURATION_S),
            "--log-dir",
            str(tmp_path),
            *EPHEMERAL,
        ],
        f"sitl run {place}",
        env=env,
    )
    try:
        assert run.exit_code(120.0) == 0, run.text()
    finally:
        run.kill()
    assert "Traceback" not in run.text()
    # the plant's truth (ENU about its home): landed at the target
    truth = read_csv(tmp_path / "truth.csv")
    assert truth["x_enu_m"][-1] == pytest.approx(TARGET_ENU[0], abs=0.3)
    assert truth["y_enu_m"][-1] == pytest.approx(TARGET_ENU[1], abs=0.3)
    assert truth["z_enu_m"][-1] == pytest.approx(0.0, abs=0.2)
    # the autopilot's estimator origin is the home, exactly (sitl run handed it on)
    summary = read_json(tmp_path / "summary.json")
    assert summary["exit_reason"] == "duration reached"
    assert tuple(summary["estimator_origin"]) == home
    # the telemetry reports the vehicle at the home's latitude and longitude plus the flight
    lat, lon, alt = last_global_position(tmp_path / "gcs.tlog")
    assert horizontal_m(lat, lon, home, TARGET_ENU) < 0.5, (lat, lon)
    assert alt == pytest.approx(home[2], abs=3.5)  # near the ground at the end of the descent


@pytest.mark.parametrize("ground_truth", [False, True], ids=["estimator", "ground-truth"])
def test_autopilot_home_is_the_origin_of_its_frame(tmp_path: Path, ground_truth: bool) -> None:
    """``autopilot --home B`` against a plant at home A, B 20 m east of A: the vehicle starts at
    (−20, 0, 0) of the autopilot's frame, climbs there and flies to its (0, 0, 3), which is 20 m east of
    the plant's origin, with the estimator and with the ground truth alike."""
    plant_home = HOMES["SW-Santiago"]
    lat, lon, alt = pymap3d.enu2geodetic(20.0, 0.0, 0.0, *plant_home)
    origin = f"{float(lat)!r},{float(lon)!r},{float(alt)!r}"
    fly(
        tmp_path,
        "0:-20,0,3;3:0,0,3",
        12.0,
        plant_args=("--home", ",".join(repr(v) for v in plant_home)),
        autopilot_args=("--home", origin, *(("--ground-truth",) if ground_truth else ())),
    )
    truth = read_csv(tmp_path / "truth.csv")
    # the plant outlives the autopilot by a second (procs.fly): the state when the autopilot stopped
    k = max(i for i, t in enumerate(truth["time_us"]) if t <= 12.0e6)
    assert truth["x_enu_m"][k] == pytest.approx(20.0, abs=0.3)
    assert truth["y_enu_m"][k] == pytest.approx(0.0, abs=0.3)
    assert truth["z_enu_m"][k] == pytest.approx(3.0, abs=0.3)
    summary = read_json(tmp_path / "summary.json")
    assert summary["ground_truth_mode"] is ground_truth
    if not ground_truth:
        assert summary["estimator_origin"] == [float(lat), float(lon), float(alt)]


def _figure(text: str, label: str) -> float:
    m = re.search(rf"^\[out\]\s+{label}\s+([-0-9.]+)", text, re.MULTILINE)
    assert m is not None, f"no '{label}' line in the summary:\n{text}"
    return float(m.group(1))


@pytest.mark.parametrize(
    ("place", "spelling"),
    [
        ("NE-Zurich", "one word"),
        ("SE-Sydney", "two words"),
        ("SW-Santiago", "environment"),
        ("NW-Seattle", "two words"),
    ],
)
def test_demo_flies_the_survey_at_the_home(tmp_path: Path, place: str, spelling: str) -> None:
    home = HOMES[place]
    words, env = home_words(spelling, home)
    demo = spawn(
        ["-m", "sitl.cli", "demo", *words, "--log-dir", str(tmp_path)], f"sitl demo {place}", env=env
    )
    try:
        assert demo.exit_code(300.0) == 0, demo.text()
    finally:
        demo.kill()
    text = demo.text()
    assert "waypoint 5/5 reached" in text
    assert "landed and disarmed" in text
    assert _figure(text, "landing error") < 1.0
    # MAVSDK's HOME_POSITION (where the vehicle armed) is at the home
    m = re.search(r"^\[out\]\s+home\s+([-0-9.]+), ([-0-9.]+), ([-0-9.]+) m", text, re.MULTILINE)
    assert m is not None, text
    lat, lon, alt = (float(v) for v in m.groups())
    assert horizontal_m(lat, lon, home, (0.0, 0.0)) < 1.0, (lat, lon)
    assert alt == pytest.approx(home[2], abs=1.0)
    # and the plant's truth: back on the ground at its home
    truth = read_csv(tmp_path / "truth.csv")
    assert max(abs(truth["x_enu_m"][-1]), abs(truth["y_enu_m"][-1])) < 1.0
    assert max(truth["y_enu_m"]) > 25.0  # the survey went 30 m north of the home


@pytest.mark.parametrize(
    ("args", "env", "message"),
    [
        (
            ["plant", "--home", "-95,0,0"],
            {},
            "sitl: error: --home '-95,0,0': latitude -95 is outside -90..90",
        ),
        (["run", "--home=0,-200,0"], {}, "sitl: error: --home '0,-200,0': longitude -200 is outside"),
        (["demo", "--home", "-1,1,nan"], {}, "sitl demo: error: --home '-1,1,nan': altitude nan is not"),
        (["run"], {"PX4_HOME_LAT": "-33.87"}, "sitl: error: PX4_HOME_LAT set without PX4_HOME_LON"),
        (["demo"], {"PX4_HOME_LAT": "1", "PX4_HOME_LON": "x", "PX4_HOME_ALT": "1"}, "PX4_HOME_LON='x'"),
        (
            ["run", "--vehicle", "/nonexistent.toml", "--duration", "1"],
            {},
            "sitl: error: plant did not start: /nonexistent.toml: cannot read vehicle file",
        ),
    ],
    ids=["plant-lat", "run-lon", "demo-alt", "run-env-partial", "demo-env-nan", "run-plant-fails"],
)
def test_bad_homes_and_failed_children_are_one_line(
    args: list[str], env: dict[str, str], message: str
) -> None:
    proc = spawn(["-m", "sitl.cli", *args], " ".join(args[:2]), env=env)
    try:
        code = proc.exit_code(60.0)
        proc.wait_line(re.escape(message), 5.0, stream="err")
    finally:
        proc.kill()
    assert code in (1, 2), proc.text()
    assert "Traceback" not in proc.text()


def test_autopilot_that_cannot_bind_is_one_line(tmp_path: Path) -> None:
    """A second vehicle on one instance: ``sitl run`` says in one line why its autopilot did not start."""
    instance = 100 + os.getpid() % 90
    taken = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        taken.bind(("127.0.0.1", 18570 + instance))
        run = spawn(
            ["-m", "sitl.cli", "run", "--instance", str(instance), "--log-dir", str(tmp_path)], "sitl run"
        )
        try:
            assert run.exit_code(120.0) == 1, run.text()
            port = 18570 + instance
            line = rf"^sitl: error: autopilot did not start: gcs link cannot bind UDP 127\.0\.0\.1:{port}"
            run.wait_line(line, 5.0, stream="err")
        finally:
            run.kill()
    finally:
        taken.close()
    assert "Traceback" not in run.text()
