"""Several vehicles in one SITL: ``sitl run --count 3`` with PX4's instance layout (sitl.fleet).

One ground-station socket (an ephemeral port, given to every autopilot as its GCS link's remote, as
QGroundControl's 14550 would be) sees all three: system ids 1, 2, 3, each flying its script from its
own home on the 5 m grid. Ctrl-C stops all six processes, and each vehicle has its own log folder.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import signal
import socket
import time
from pathlib import Path

import pytest

from autopilot.geodesy import LocalFrame
from autopilot.mavlink.codec import MavlinkCodec
from sitl.fleet import grid_homes, read_homes
from tests.sitl.procs import spawn

pytestmark = pytest.mark.sitl


def _descendants(pid: int) -> list[int]:
    path = Path(f"/proc/{pid}/task/{pid}/children")
    kids = [int(c) for c in path.read_text().split()] if path.exists() else []
    return kids + [g for k in kids for g in _descendants(k)]


def _alive(pid: int) -> bool:
    status = Path(f"/proc/{pid}/status")
    return status.exists() and "zombie" not in status.read_text().lower()


def test_three_vehicles_fly_seen_by_one_ground_station_and_stop_together(tmp_path: Path) -> None:
    gcs = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    gcs.bind(("127.0.0.1", 0))
    gcs.settimeout(0.5)
    port = gcs.getsockname()[1]
    codec = MavlinkCodec(255, 190)
    run = spawn(
        ["-m", "sitl.cli", "run", "--count", "3", "--log-dir", str(tmp_path), "--script", "0:0,0,3",
         f"--autopilot-arg=--gcs-remote=127.0.0.1:{port}"],
        "sitl run --count 3",
    )  # fmt: skip
    try:
        for i in range(3):
            links = rf"GCS link 127\.0\.0\.1:{18570 + i}, API link 127\.0\.0\.1:{14580 + i}"
            run.wait_line(rf"^\[{i}\] autopilot: {links}", 90.0, stream="out")
        children = _descendants(run.pid)
        assert len(children) == 6, children
        # every vehicle streams to the one ground station; wait until each is up at 3 m
        up: dict[int, tuple[float, float]] = {}
        deadline = time.monotonic() + 120.0
        while len(up) < 3 and time.monotonic() < deadline:
            try:
                data = gcs.recv(65535)
            except TimeoutError:
                continue
            for msg in codec.decode_datagram(data):
                if msg.get_type() == "GLOBAL_POSITION_INT" and msg.relative_alt > 2500:
                    up[msg.get_srcSystem()] = (msg.lat / 1e7, msg.lon / 1e7)
        assert sorted(up) == [1, 2, 3], up
        # each from its own home: neighbours on the grid are 5 m apart (the vehicles hover near them)
        frame = LocalFrame(*up[1], 0.0)
        for a in (1, 2, 3):
            for b in range(a + 1, 4):
                ea, na, _ = frame.geodetic_to_enu(*up[a], 0.0)
                eb, nb, _ = frame.geodetic_to_enu(*up[b], 0.0)
                assert math.hypot(ea - eb, na - nb) > 3.0, (a, b, up)
        run.signal(signal.SIGINT)  # Ctrl-C
        assert run.exit_code(60.0) == 0, run.text()[-3000:]
    finally:
        run.kill()
        gcs.close()
    assert not [pid for pid in children if _alive(pid)]
    for i in range(3):
        summary = json.loads((tmp_path / f"vehicle-{i}" / "summary.json").read_text(encoding="utf-8"))
        assert summary["pace_health"] is None  # lockstep as fast as it goes: no real-time schedule
        assert (tmp_path / f"vehicle-{i}" / "truth.csv").exists(), i


def test_a_lockstep_vehicle_at_real_time_reports_its_ticks_against_the_wall_clock(tmp_path: Path) -> None:
    """At --speed-factor 1 the lockstep autopilot gets --pace-factor 1: summary.json's pace_health
    covers every tick of its loop, against the real-time schedule (what bench_fleet judges); SIGUSR1
    starts the *_window figures, which cover the ticks from then on."""
    run = spawn(
        ["-m", "sitl.cli", "run", "--speed-factor", "1", "--duration", "4", "--script", "0:0,0,2",
         "--log-dir", str(tmp_path)],
        "sitl run --speed-factor 1",
    )  # fmt: skip
    try:
        run.wait_line(r"autopilot: INFO status t=1\.", 60.0)  # a second of ticks behind it
        autopilots = [
            p for p in _descendants(run.pid) if b"autopilot.cli" in Path(f"/proc/{p}/cmdline").read_bytes()
        ]
        assert len(autopilots) == 1, autopilots
        os.kill(autopilots[0], signal.SIGUSR1)
        run.wait_line(r"lateness window started", 10.0)
        assert run.exit_code(60.0) == 0, run.text()[-3000:]
    finally:
        run.kill()
    summary = json.loads((tmp_path / "summary.json").read_text(encoding="utf-8"))
    pace, loop = summary["pace_health"], summary["loop_health"]
    assert pace["ticks"] == loop["ticks"] >= 990, (pace, loop)  # 4 s at 250 Hz
    assert (loop["late_max_us"], pace["period_us"]) == (0.0, 4000)  # never late on its own clock
    assert 0.0 <= pace["late_p50_us"] <= pace["late_p99_us"] <= pace["late_max_us"], pace
    window, pace_window = summary["loop_health_window"], summary["pace_health_window"]
    assert 0 < window["ticks"] == pace_window["ticks"] < loop["ticks"], (window, pace_window, loop)
    assert pace_window["late_max_us"] <= pace["late_max_us"], (pace_window, pace)


def test_grid_and_file_homes(tmp_path: Path) -> None:
    homes = grid_homes((47.397742, 8.545594, 488.0), 5)
    assert homes[0] == pytest.approx((47.397742, 8.545594, 488.0))
    # three columns: instance 1 is 5 m east, instance 3 is 5 m north of instance 0
    assert (homes[1][1] - homes[0][1]) * 111_320.0 * math.cos(math.radians(47.4)) == pytest.approx(
        5.0, abs=0.01
    )
    assert (homes[3][0] - homes[0][0]) * 111_132.0 == pytest.approx(5.0, abs=0.05)
    path = tmp_path / "homes.txt"
    path.write_text("# fleet\n-33.87,151.21,40\n\n47.0,8.0,500  # second\n", encoding="utf-8")
    assert read_homes(path, 2) == [(-33.87, 151.21, 40.0), (47.0, 8.0, 500.0)]
    with pytest.raises(ValueError, match="2 homes for --count 3"):
        read_homes(path, 3)
    path.write_text("47.0,8.0\n", encoding="utf-8")
    with pytest.raises(ValueError, match="line 1"):
        read_homes(path, 1)


def test_vehicle_processes_die_with_a_killed_sitl_run(tmp_path: Path) -> None:
    """SIGKILL of ``sitl run`` (no chance to stop its children) still ends the plant and the autopilot."""
    args = ["-m", "sitl.cli", "run", "--instance", "50", "--speed-factor", "1", "--log-dir", str(tmp_path)]
    run = spawn(args, "sitl run")
    children: list[int] = []
    try:
        run.wait_line(r"^autopilot: GCS link", 60.0, stream="out")
        children = _descendants(run.pid)
        assert len(children) == 2, children
        run.signal(signal.SIGKILL)
        deadline = time.monotonic() + 20.0
        while [pid for pid in children if _alive(pid)] and time.monotonic() < deadline:
            time.sleep(0.05)  # polling a condition (the processes' exits) with a deadline
        assert not [pid for pid in children if _alive(pid)]
    finally:
        run.kill()
        for pid in children:
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)
