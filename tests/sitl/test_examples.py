"""The example scripts in tools/ fly the real SITL vehicle."""

from __future__ import annotations

from collections.abc import Callable

import pytest

from sitl.testing import SitlVehicle
from tests.sitl.procs import REPO, spawn

pytestmark = pytest.mark.sitl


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
def test_example_script_flies(
    sitl_vehicle: Callable[..., SitlVehicle], script: str, link: str, expected: list[str]
) -> None:
    vehicle = sitl_vehicle(speed_factor=2.0)  # the examples wait in wall time: twice real time
    url = vehicle.mavsdk_url if link == "api" else f"udpout:127.0.0.1:{vehicle.gcs_port}"
    example = spawn([str(REPO / "tools" / script), url], script)
    try:
        assert example.exit_code(240.0) == 0, example.text()
        for text in expected:
            example.wait_line(text, 1.0, stream="out")
    finally:
        example.kill()
