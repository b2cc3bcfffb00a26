"""What ``tools/run_mavsdk_examples.py`` expects of each example, and how it judges a run.

* :data:`EXPECTATIONS`: what an example needs beyond a flying quadcopter (hardware, a feature), which
  examples print until stopped (and what they must have printed by then), their arguments, their own
  timeouts;
* :func:`classify`: an example's exit status and output → PASS, N/A, FAIL or TIMEOUT, with the reason;
* :func:`table` and :func:`summary`: the results as a Markdown table and one line of counts.

Pure functions of their inputs; the running is in ``mavsdk_examples_runs.py``.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

_TRACEBACK = "Traceback (most recent call last)"
_TELLING = re.compile(
    r"(Error|error|ERROR|Exception|UNSUPPORTED|DENIED|NO_SYSTEM|TIMEOUT|not supported|No module named)"
)
_MISSING_MODULE = re.compile(r"No module named '([\w.]+)'")


@dataclass(frozen=True)
class Expectation:
    """What an example needs beyond a flying quadcopter.

    Attributes:
        needs: hardware or a feature the vehicle lacks (the example is N/A unless it passes anyway).
        stream: markers (regexes) of an example that prints until stopped: it passes when it is still
            running after the stream window with each marker seen.
        args: command-line arguments it requires (``{params}``: a parameter file this tool writes).
        timeout_s: its own timeout instead of ``--timeout``.
    """

    needs: str = ""
    stream: tuple[str, ...] | None = None
    args: tuple[str, ...] = ()
    timeout_s: float | None = None


EXPECTATIONS: dict[str, Expectation] = {
    "calibration.py": Expectation(
        "sensor calibration (MAV_CMD_PREFLIGHT_CALIBRATION); SITL sensors need none"
    ),
    "camera.py": Expectation("a MAVLink camera component (camera protocol)"),
    "camera_params.py": Expectation("a MAVLink camera component, and keyboard input"),
    "failure_injection.py": Expectation("failure injection (SYS_FAILURE_EN, MAV_CMD_INJECT_FAILURE)"),
    "follow_me_example.py": Expectation("PX4's follow-target mode (AUTO.FOLLOW_TARGET)"),
    "ftp_download_file.py": Expectation("MAVLink FTP, and a serial link (/dev/ttyACM0 is hard-coded)"),
    "ftp_list_dir.py": Expectation("MAVLink FTP, and a serial link (/dev/ttyACM0 is hard-coded)"),
    "gimbal.py": Expectation("a gimbal (gimbal protocol v2)"),
    "gripper.py": Expectation("a gripper (MAV_CMD_DO_GRIPPER)"),
    "logfile_download.py": Expectation("on-board log files (LOG_REQUEST_LIST / ULog download)"),
    "manual_control.py": Expectation("manual flight from MANUAL_CONTROL (PX4 POSCTL/ALTCTL sticks)"),
    "px4_ev_automation.py": Expectation("external-vision fusion (ODOMETRY / VISION_POSITION_ESTIMATE)"),
    "px4_ev_automation_keyboard.py": Expectation("external-vision fusion, and keyboard input"),
    "rtcm.py": Expectation("an RTK GPS to take GPS_RTCM_DATA corrections"),
    "rtk_base_ublox.py": Expectation("a u-blox RTK base station on a serial port"),
    "shell.py": Expectation("a MAVLink shell (SERIAL_CONTROL), and keyboard input"),
    "transponder.py": Expectation("an ADS-B transponder (ADSB_VEHICLE)", stream=(r"icao_address",)),
    "tune.py": Expectation("a buzzer (PLAY_TUNE_V2)"),
    "winch.py": Expectation("a winch (MAV_CMD_DO_WINCH)"),
    "do_orbit.py": Expectation("PX4's orbit mode (MAV_CMD_DO_ORBIT)"),
    # flies its goto, then prints this every second until Ctrl-C
    "goto.py": Expectation(stream=(r"^Staying connected, press Ctrl-C to exit",)),
    "highres_imu.py": Expectation("a HIGHRES_IMU stream", stream=(r"HIGHRES_IMU \(105\)", r"X Acceleration")),
    "mavlink_direct_receive.py": Expectation(stream=(r"ATTITUDE",)),
    "telemetry.py": Expectation(stream=(r"^Battery: ", r"^GPS info: ", r"^In air: ", r"latitude_deg")),
    "telemetry_flight_mode.py": Expectation(stream=(r"FlightMode: ",)),
    "telemetry_is_armed_is_in_air.py": Expectation(stream=(r"Is_armed: ", r"Is_in_air: ")),
    # a STATUSTEXT only comes with an event (arming, a mode change …): none may come while it listens
    "telemetry_status_text.py": Expectation(stream=()),
    "upload_params.py": Expectation(args=("udpin://0.0.0.0:14540", "{params}")),
    # flies its CSV trajectory in real time: 147 s here
    "offboard_from_csv.py": Expectation(timeout_s=300.0),
}
# what upload_params.py uploads (QGroundControl's .params format: sysid, compid, name, value, type)
PARAMS_FILE = (
    "# written by tools/run_mavsdk_examples.py\n1\t1\tMIS_TAKEOFF_ALT\t4.5\t9\n1\t1\tMPC_XY_CRUISE\t4\t9\n"
)


@dataclass
class Outcome:
    """One example's result."""

    example: str
    result: str  # PASS, N/A, FAIL, TIMEOUT
    seconds: float
    detail: str = ""
    exit_status: int | None = None
    log: str = ""


def telling_line(output: str) -> str:
    """The line that says most: the last error-looking line, else the last line."""
    lines = [line.strip() for line in output.splitlines() if line.strip()]
    for line in reversed(lines):
        if _TELLING.search(line) and not line.startswith("File "):
            return line[:200]
    return lines[-1][:200] if lines else "no output"


def classify(
    name: str, expectation: Expectation, code: int | None, output: str, seconds: float, timed_out: bool
) -> Outcome:
    """PASS, N/A, FAIL or TIMEOUT, with the reason."""
    traceback = _TRACEBACK in output
    missing = _MISSING_MODULE.search(output)
    if missing is not None:
        module = missing.group(1).split(".")[0]
        return Outcome(name, "N/A", seconds, f"needs the Python package {module!r} in its venv", code)
    if expectation.stream is not None and timed_out and not traceback:
        absent = [m for m in expectation.stream if not re.search(m, output, re.MULTILINE)]
        if not absent:
            shown = (
                "streamed until stopped" if expectation.stream else "listened until stopped (nothing came)"
            )
            return Outcome(name, "PASS", seconds, shown, code)
        if expectation.needs:
            return Outcome(name, "N/A", seconds, f"needs {expectation.needs}: nothing came", code)
        return Outcome(name, "FAIL", seconds, f"no {absent[0]!r} in its output: {telling_line(output)}", code)
    if code == 0 and not traceback:
        return Outcome(name, "PASS", seconds, "", code)
    # a traceback and then no exit (the exception ended a task, the program waits on): it failed
    result = "TIMEOUT" if timed_out and not traceback else "FAIL"
    detail = telling_line(output)
    if timed_out and traceback:
        detail += " (then it hung until the timeout)"
    if expectation.needs:
        return Outcome(name, "N/A", seconds, f"needs {expectation.needs} ({result.lower()}: {detail})", code)
    return Outcome(name, result, seconds, detail, code)


def table(outcomes: list[Outcome]) -> str:
    rows = ["| example | result | s | detail |", "|---|---|---:|---|"]
    rows += [
        f"| {o.example} | {o.result} | {o.seconds:.0f} | {o.detail.replace('|', '/')} |" for o in outcomes
    ]
    return "\n".join(rows)


def summary(outcomes: list[Outcome]) -> str:
    count = {r: sum(o.result == r for o in outcomes) for r in ("PASS", "N/A", "FAIL", "TIMEOUT")}
    runnable = len(outcomes) - count["N/A"]
    return (
        f"{count['PASS']} passed of {len(outcomes)} examples ({count['PASS']} of the {runnable} this vehicle "
        f"can fly); {count['N/A']} need what it does not have, {count['FAIL']} failed, "
        f"{count['TIMEOUT']} timed out"
    )
