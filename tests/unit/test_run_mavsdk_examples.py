"""How tools/run_mavsdk_examples.py classifies an example's run (its pure parts, on real outputs).

The outputs are excerpts of what MAVSDK-Python 3.17.4's examples printed against this vehicle; the
tool itself runs end to end in ``tests/sitl/test_run_mavsdk_examples.py``.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

import pytest

_PATH = Path(__file__).resolve().parents[2] / "tools" / "run_mavsdk_examples.py"

TRACEBACK = (
    "Waiting for drone to connect...\n"
    "-- Connected to drone!\n"
    "Traceback (most recent call last):\n"
    '  File "/x/firmware_version.py", line 27, in <module>\n'
    "    asyncio.run(run())\n"
    "mavsdk.info.InfoError: INFORMATION_NOT_RECEIVED_YET: 'Information Not Received Yet'; "
    "origin: get_version(); params: ()\n"
)


@pytest.fixture(scope="module")
def tool() -> ModuleType:
    spec = importlib.util.spec_from_file_location("run_mavsdk_examples", _PATH)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules["run_mavsdk_examples"] = module  # dataclasses resolve their module by name
    spec.loader.exec_module(module)
    return module


def test_exit_0_without_a_traceback_passes(tool: ModuleType) -> None:
    plain = tool.Expectation()
    assert (
        tool.classify("takeoff_and_land.py", plain, 0, "-- Arming\n-- Landing\n", 15.0, False).result
        == "PASS"
    )
    # exit 0 but a traceback printed (an exception in a task the example never awaited): not a pass
    outcome = tool.classify("x.py", plain, 0, TRACEBACK, 2.0, False)
    assert (outcome.result, outcome.detail) == ("FAIL", TRACEBACK.splitlines()[-1][:200])


def test_a_failure_is_reported_with_its_telling_line(tool: ModuleType) -> None:
    outcome = tool.classify("firmware_version.py", tool.Expectation(), 1, TRACEBACK, 1.0, False)
    assert outcome.result == "FAIL"
    assert outcome.detail.startswith("mavsdk.info.InfoError: INFORMATION_NOT_RECEIVED_YET")
    assert outcome.exit_status == 1
    timeout = tool.classify("mission.py", tool.Expectation(), None, "-- Starting mission\n", 150.0, True)
    assert (timeout.result, timeout.detail) == ("TIMEOUT", "-- Starting mission")
    # the exception ended its task and the program waited on: a failure, not a slow example
    hung = tool.classify("geofence.py", tool.Expectation(), None, TRACEBACK, 150.0, True)
    assert hung.result == "FAIL"
    assert hung.detail.endswith("params: () (then it hung until the timeout)")


def test_what_the_vehicle_lacks_is_na_with_the_reason_and_evidence(tool: ModuleType) -> None:
    gimbal = tool.EXPECTATIONS["gimbal.py"]
    output = (
        "Taking control of gimbal\nmavsdk.gimbal.GimbalError: TIMEOUT: 'Timeout'; origin: take_control()\n"
    )
    outcome = tool.classify("gimbal.py", gimbal, 1, output, 3.0, False)
    assert outcome.result == "N/A"
    assert outcome.detail == (
        "needs a gimbal (gimbal protocol v2) "
        "(fail: mavsdk.gimbal.GimbalError: TIMEOUT: 'Timeout'; origin: take_control())"
    )
    # an example that needs something but works anyway passes
    assert tool.classify("gimbal.py", gimbal, 0, "done\n", 3.0, False).result == "PASS"


def test_a_missing_python_package_is_named(tool: ModuleType) -> None:
    output = "Traceback (most recent call last):\nModuleNotFoundError: No module named 'aioconsole'\n"
    outcome = tool.classify("camera_params.py", tool.EXPECTATIONS["camera_params.py"], 1, output, 1.0, False)
    assert (outcome.result, outcome.detail) == ("N/A", "needs the Python package 'aioconsole' in its venv")


def test_streaming_examples_pass_when_they_stream(tool: ModuleType) -> None:
    telemetry = tool.EXPECTATIONS["telemetry.py"]
    streamed = "Battery: 1.0\nGPS info: GpsInfo\nIn air: False\nPosition: [latitude_deg: 47.39]\n"
    assert tool.classify("telemetry.py", telemetry, None, streamed, 20.0, True).result == "PASS"
    silent = tool.classify("telemetry.py", telemetry, None, "Battery: 1.0\n", 20.0, True)
    assert silent.result == "FAIL"
    assert "GPS info" in silent.detail
    # one that needs what is not there and printed nothing
    imu = tool.classify(
        "highres_imu.py", tool.EXPECTATIONS["highres_imu.py"], None, "Fetching IMU\n", 20.0, True
    )
    assert (imu.result, imu.detail) == ("N/A", "needs a HIGHRES_IMU stream: nothing came")
    # a stream that ended by itself is judged like any other run
    ended = tool.classify("telemetry.py", telemetry, 1, TRACEBACK, 3.0, False)
    assert ended.result == "FAIL"


def test_table_and_pass_count(tool: ModuleType) -> None:
    outcomes = [
        tool.Outcome("a.py", "PASS", 1.0),
        tool.Outcome("b.py", "N/A", 2.0, "needs a winch | really"),
        tool.Outcome("c.py", "FAIL", 3.0, "boom"),
        tool.Outcome("d.py", "TIMEOUT", 4.0, "waiting"),
    ]
    lines = tool.table(outcomes).splitlines()
    assert lines[0] == "| example | result | s | detail |"
    assert lines[3] == "| b.py | N/A | 2 | needs a winch / really |"
    assert tool.summary(outcomes) == (
        "1 passed of 4 examples (1 of the 3 this vehicle can fly); 1 need what it does not have, "
        "1 failed, 1 timed out"
    )


def test_examples_in_a_folder(tool: ModuleType, tmp_path: Path) -> None:
    (tmp_path / "b.py").write_text("")
    (tmp_path / "a.py").write_text("")
    (tmp_path / "_helper.py").write_text("")
    (tmp_path / "plan.json").write_text("{}")
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "c.py").write_text("")
    assert [p.relative_to(tmp_path).as_posix() for p in tool.examples_in(tmp_path)] == [
        "a.py",
        "b.py",
        "sub/c.py",
    ]
    with pytest.raises(tool.ToolError, match="not a folder"):
        tool.examples_in(tmp_path / "missing")
    (tmp_path / "empty").mkdir()
    with pytest.raises(tool.ToolError, match=r"no \*\.py examples"):
        tool.examples_in(tmp_path / "empty")
