"""tools/run_mavsdk_examples.py end to end: a folder of small MAVSDK 3.x scripts, each against a fresh
``sitl run`` in real time, classified and tabulated. (The official examples are not part of this
repository; the tool runs them from a MAVSDK-Python checkout, see its docstring.)"""

from __future__ import annotations

import os
import re
import shutil
from pathlib import Path

import pytest

from tests.sitl.procs import REPO, spawn

pytestmark = pytest.mark.sitl

# small scripts in the examples' style: the 3.x API, the examples' fixed port
CONNECT = """import asyncio
from mavsdk import System


async def connected():
    drone = System()
    await drone.connect(system_address="udpin://0.0.0.0:14540")
    async for state in drone.core.connection_state():
        if state.is_connected:
            return drone
"""
SCRIPTS = {
    "reads_version.py": CONNECT
    + """

async def run():
    drone = await connected()
    print(await drone.info.get_version())


asyncio.run(run())
""",
    "broken.py": CONNECT + '\nraise RuntimeError("boom, on purpose")\n',
    # named like the official streaming example: it runs until stopped
    "telemetry_flight_mode.py": CONNECT
    + """

async def run():
    drone = await connected()
    async for flight_mode in drone.telemetry.flight_mode():
        print("FlightMode:", flight_mode)


asyncio.run(run())
""",
}
# a network namespace of its own where we may (root): other vehicles on this machine send to 14540
ISOLATE = ("--isolate",) if os.geteuid() == 0 and shutil.which("unshare") and shutil.which("ip") else ()


def test_the_tool_runs_classifies_and_counts(tmp_path: Path, mavsdk3_python: Path) -> None:
    examples = tmp_path / "examples"
    examples.mkdir()
    for name, text in SCRIPTS.items():
        (examples / name).write_text(text, encoding="utf-8")
    out = tmp_path / "out"
    tool = spawn(
        [
            str(REPO / "tools" / "run_mavsdk_examples.py"),
            str(examples),
            "--python",
            str(mavsdk3_python),
            "--timeout",
            "60",
            "--stream-s",
            "8",
            "--out",
            str(out),
            *ISOLATE,
        ],
        "run_mavsdk_examples",
        env={"PYTHONWARNINGS": "ignore::FutureWarning"},
    )
    try:
        assert tool.exit_code(240.0) == 1, tool.text()  # 1: not every example passed
    finally:
        tool.kill()
    text = tool.text()
    assert "sitl run at real time" in text
    rows = {m.group(1): m.group(2) for m in re.finditer(r"^\[out\] \| (\S+) \| (\S+) \|", text, re.MULTILINE)}
    rows.pop("example")  # the header
    assert rows == {"broken.py": "FAIL", "reads_version.py": "PASS", "telemetry_flight_mode.py": "PASS"}
    assert re.search(r"\| broken\.py \| FAIL \| \d+ \| RuntimeError: boom, on purpose \|", text)
    assert re.search(r"\| telemetry_flight_mode\.py \| PASS \| \d+ \| streamed until stopped \|", text)
    assert (
        "2 passed of 3 examples (2 of the 3 this vehicle can fly); 0 need what it does not have, 1 failed"
        in text
    )
    # a fresh vehicle per example, each with its logs
    for name in SCRIPTS:
        assert (out / name / "vehicle.log").exists()
        assert (out / name / "gcs.tlog").exists()
    assert "flight_sw_major: 1, flight_sw_minor: 15" in (out / "reads_version.py" / "example.log").read_text()
