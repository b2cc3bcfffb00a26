"""The example scripts in tools/ fly the real SITL vehicle."""

from __future__ import annotations

from pathlib import Path

import pytest

from sitl.supervisor import Child
from tests.sitl.procs import REPO, spawn, start_autopilot, start_plant

pytestmark = pytest.mark.sitl


def _vehicle(tmp_path: Path) -> tuple[Child, Child, int, int]:
    plant, port = start_plant(tmp_path, "--speed-factor", "2")
    ap = start_autopilot(port, tmp_path, "--gcs-port", "0", "--api-port", "0")
    _, gcs = ap.wait_line(r"gcs link on 127\.0\.0\.1:\d+", 60.0)
    _, api = ap.wait_line(r"api link on 127\.0\.0\.1:\d+", 60.0)
    return plant, ap, _port(gcs), _port(api)


def _port(line: str) -> int:
    return int(line.split("127.0.0.1:")[1].split(",", maxsplit=1)[0])


@pytest.mark.parametrize(
    ("script", "link", "expected"),
    [
        (
            "example_mavsdk_takeoff_land.py",
            "api",
            ["health all ok", r"at (4\.[7-9]|5\.[0-3])\d m", "landed and disarmed"],
        ),
        (
            "example_pymavlink.py",
            "gcs",
            [
                "heartbeat from system 1",
                "MIS_TAKEOFF_ALT = 4",
                "arm: result 0",
                "takeoff: result 0",
                "land: result 0",
                "disarmed",
            ],
        ),
    ],
)
def test_example_script_flies(tmp_path: Path, script: str, link: str, expected: list[str]) -> None:
    plant, ap, gcs_port, api_port = _vehicle(tmp_path)
    url = f"udpout://127.0.0.1:{api_port}" if link == "api" else f"udpout:127.0.0.1:{gcs_port}"
    example = spawn([str(REPO / "tools" / script), url], script)
    try:
        assert example.exit_code(240.0) == 0, example.text()
        for text in expected:
            example.wait_line(text, 1.0, stream="out")
    finally:
        example.kill()
        ap.kill()
        plant.kill()
