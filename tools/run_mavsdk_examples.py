#!/usr/bin/env python3
"""Run MAVSDK-Python's official examples, unmodified, against this project's SITL, and tabulate them.

    python tools/run_mavsdk_examples.py PATH/TO/MAVSDK-Python/examples [--python VENV/bin/python]

Each example gets a fresh ``sitl run`` (plant + autopilot; by default in real time, ``--speed-factor 1``,
as a PX4 user runs them against PX4 SITL; the API link sends to 127.0.0.1:14540, where the examples
listen) and then runs with a timeout, its working folder its own (``mission_import.py`` reads
``example-mission.plan`` from there), standard input closed. The examples import ``from mavsdk import
System``: the MAVSDK-Python 3.x (gRPC) API, so ``--python`` must be a Python with ``mavsdk`` 3.x
(default: ``.venv-mavsdk3`` from ``tools/bootstrap_mavsdk3.sh``). A few examples import more
(``aioconsole``, ``anyio``, ``tqdm``, ``pyserial``); without them they are reported as needing that
package.

Results:

* ``PASS`` — exit status 0 and no traceback; for the examples that run until stopped (telemetry …, and
  ``goto.py``, which waits for Ctrl-C once its goto is under way),
  still running without a traceback after ``--stream-s`` seconds, with the output they exist to print.
* ``N/A`` — the example needs hardware or a feature this vehicle does not have (a camera, a gimbal,
  MAVLink FTP, an RTK base, a winch …); the reason is given with the line the example printed.
* ``FAIL`` / ``TIMEOUT`` — anything else, with the example's last telling line.

With lockstep (``--speed-factor 0``) the autopilot gets ``COM_DISARM_PRFLT = 60`` and ``COM_OF_LOSS_T
= 10`` (wall-clock clients, see the README). ``--isolate`` runs everything in a network namespace of
its own (root; ``unshare`` and ``ip``), so other vehicles on this machine that send to port 14540 do
not mix in. Logs of every run (the vehicle's and the example's output) go to ``--out``.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import signal
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import IO, NoReturn

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))  # this checkout's packages (sitl.supervisor)

from sitl.supervisor import Child, ChildError, python_command  # noqa: E402 - after the path set-up

_ISOLATED_ENV = "RUN_MAVSDK_EXAMPLES_ISOLATED"
_READY = re.compile(r"^autopilot: GCS link 127\.0\.0\.1:\d+, API link 127\.0\.0\.1:\d+")
_TRACEBACK = "Traceback (most recent call last)"
_TELLING = re.compile(
    r"(Error|error|ERROR|Exception|UNSUPPORTED|DENIED|NO_SYSTEM|TIMEOUT|not supported|No module named)"
)
_MISSING_MODULE = re.compile(r"No module named '([\w.]+)'")
_LOCKSTEP_PARAMS = "COM_DISARM_PRFLT = 60.0\nCOM_OF_LOSS_T = 10.0\n"
VEHICLE_START_TIMEOUT_S = 120.0  # sitl run up: interpreter start, imports, numba's kernel cache
VEHICLE_STOP_TIMEOUT_S = 30.0  # SIGTERM → exit (it stops its plant and autopilot, writes their logs)
EXAMPLE_STOP_TIMEOUT_S = 5.0  # each of SIGINT → group empty, SIGKILL → group empty
EXAMPLE_EOF_TIMEOUT_S = 5.0  # an example that exited: the rest of its output through the pipe
PROBE_TIMEOUT_S = 60.0  # `python -c "import mavsdk"`
BOOTSTRAP_TIMEOUT_S = 600.0  # tools/bootstrap_mavsdk3.sh: a venv and a pip install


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
_PARAMS_FILE = (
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


@dataclass
class Vehicle:
    """A running ``sitl run`` and its log file (its stdout and stderr, line by line as they come)."""

    child: Child
    log: IO[str]


class ToolError(Exception):
    """Bad input or a broken setup; printed as one line."""


def examples_in(folder: Path) -> list[Path]:
    """The example scripts: ``*.py`` in the folder and in its sub-folders one level down."""
    if not folder.is_dir():
        raise ToolError(f"{folder}: not a folder (give MAVSDK-Python's examples folder)")
    found = sorted(folder.glob("*.py")) + sorted(folder.glob("*/*.py"))
    scripts = [p for p in found if not p.name.startswith("_")]
    if not scripts:
        raise ToolError(f"{folder}: no *.py examples in it")
    return scripts


def _run_to_end(name: str, cmd: list[str], timeout_s: float) -> tuple[int, str, str]:
    """Run ``cmd`` to its end: (exit status, stdout, stderr)."""
    kid = Child(name, cmd)
    try:
        code = kid.exit_code(timeout_s)
        kid.wait_eof(timeout_s)
        return code, kid.output("out"), kid.output("err")
    except ChildError as exc:
        raise ToolError(f"{name}: no end within {timeout_s:g} s") from exc
    finally:
        kid.stop()


def check_python(python: Path) -> str:
    """The ``mavsdk`` version that ``python`` imports; it must be 3.x (the examples' API)."""
    if not os.access(python, os.X_OK):
        raise ToolError(f"--python {python}: not an executable")
    probe = "import importlib.metadata as m, mavsdk; print(m.version('mavsdk'))"
    code, out, err = _run_to_end(
        f"--python {python}", [str(python), "-W", "ignore", "-c", probe], PROBE_TIMEOUT_S
    )
    if code != 0:
        raise ToolError(f"--python {python}: cannot import mavsdk ({_last_line(err)})")
    version = out.strip()
    if not version.startswith("3."):
        raise ToolError(
            f"--python {python}: mavsdk {version}; the examples use the 3.x API (`from mavsdk import System`)"
        )
    return version


def default_python() -> Path:
    script = REPO / "tools" / "bootstrap_mavsdk3.sh"
    code, out, err = _run_to_end("tools/bootstrap_mavsdk3.sh", ["bash", str(script)], BOOTSTRAP_TIMEOUT_S)
    if code != 0:
        raise ToolError(f"tools/bootstrap_mavsdk3.sh failed: {_last_line(err)}")
    return Path(out.strip().splitlines()[-1])


def _last_line(text: str) -> str:
    lines = [line.strip() for line in text.splitlines() if line.strip()]
    return lines[-1] if lines else "no output"


def start_vehicle(log_dir: Path, speed_factor: float, seed: int) -> Vehicle:
    """A fresh ``sitl run``; returns once the autopilot's links are up."""
    log_dir.mkdir(parents=True, exist_ok=True)
    cmd = python_command("sitl.cli", "run", "--speed-factor", f"{speed_factor:g}", "--seed", str(seed))
    cmd += ["--log-dir", str(log_dir)]
    if speed_factor == 0.0:
        params = log_dir / "wall-client-params.toml"
        params.write_text(_LOCKSTEP_PARAMS, encoding="utf-8")
        cmd.append(f"--autopilot-arg=--params={params}")
    log = (log_dir / "vehicle.log").open("w", encoding="utf-8")
    try:
        vehicle = Vehicle(Child("sitl run", cmd, cwd=REPO, log=log), log)
    except BaseException:
        log.close()
        raise
    try:
        # sitl run's few stdout lines: its endpoints at the start, "done" at the end
        vehicle.child.wait_match(_READY.pattern, VEHICLE_START_TIMEOUT_S, stream="out")
        if vehicle.child.running:
            return vehicle
    except ChildError:
        pass  # ended, or no such line in time
    except BaseException:
        stop_vehicle(vehicle)
        raise
    stop_vehicle(vehicle)
    raise ToolError(f"sitl run did not start: {_last_line((log_dir / 'vehicle.log').read_text())}")


def stop_vehicle(vehicle: Vehicle) -> None:
    try:
        vehicle.child.stop(VEHICLE_STOP_TIMEOUT_S)
    finally:
        vehicle.log.close()


def run_example(
    script: Path, python: Path, log_dir: Path, timeout_s: float, expectation: Expectation
) -> tuple[int | None, str, float, bool]:
    """Run one example: (exit status or None if it was stopped, output, seconds, timed out)."""
    args = [a.replace("{params}", str(log_dir / "upload.params")) for a in expectation.args]
    if "{params}" in "".join(expectation.args):
        (log_dir / "upload.params").write_text(_PARAMS_FILE, encoding="utf-8")
    t0 = time.monotonic()
    with (log_dir / "example.log").open("w", encoding="utf-8") as log:
        example = Child(
            script.name,
            [str(python), str(script), *args],
            cwd=script.parent,
            env=_example_env(),
            new_session=True,  # its own process group: mavsdk_server goes with it
            merge_stderr=True,
            log=log,
        )
        try:
            exited = example.wait(timeout_s)
            seconds = time.monotonic() - t0
            if exited:
                example.wait_eof(EXAMPLE_EOF_TIMEOUT_S)  # what is still in the pipe
            # what it printed by itself: the KeyboardInterrupt traceback of being stopped is not its own
            output = example.output()
        finally:
            # a stopped example, an exited one's mavsdk_server, or we were stopped
            example.stop(EXAMPLE_STOP_TIMEOUT_S, sig=signal.SIGINT)
    return (example.returncode if exited else None), output, seconds, not exited


def _example_env() -> dict[str, str]:
    """The environment of an example: unbuffered output, and without mavsdk 3.17.4's import-time
    FutureWarning (the package's rename notice, many lines long), unless PYTHONWARNINGS says otherwise."""
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    env.setdefault("PYTHONWARNINGS", "ignore::FutureWarning")
    return env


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


def run_one(script: Path, args: argparse.Namespace, python: Path) -> Outcome:
    """A fresh vehicle, the example, the vehicle stopped; the example's outcome."""
    name = script.relative_to(args.examples).as_posix()
    expectation = EXPECTATIONS.get(script.name, Expectation())
    log_dir = (args.out / name.replace("/", "__")).resolve()
    try:
        vehicle = start_vehicle(log_dir, args.speed_factor, args.seed)
    except ToolError as exc:
        return Outcome(name, "FAIL", 0.0, f"vehicle: {exc}")
    try:
        timeout_s = expectation.timeout_s or args.timeout
        if expectation.stream is not None:
            timeout_s = args.stream_s
        elif expectation.needs:  # what it needs is not there: it fails soon, or waits for it forever
            timeout_s = min(timeout_s, args.needs_timeout)
        code, output, seconds, timed_out = run_example(script, python, log_dir, timeout_s, expectation)
    finally:
        stop_vehicle(vehicle)
    outcome = classify(name, expectation, code, output, seconds, timed_out)
    outcome.log = str(log_dir)
    return outcome


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="run_mavsdk_examples.py", description=__doc__.splitlines()[1] if __doc__ else None
    )
    ap.add_argument("examples", type=Path, help="MAVSDK-Python's examples folder")
    ap.add_argument(
        "--python", type=Path, help="Python with mavsdk 3.x (default: .venv-mavsdk3, made if missing)"
    )
    ap.add_argument(
        "--speed-factor", type=float, default=1.0, help="sitl run's speed factor (default 1: real time)"
    )
    ap.add_argument("--timeout", type=float, default=150.0, help="seconds per example (default 150)")
    ap.add_argument(
        "--needs-timeout",
        type=float,
        default=60.0,
        help="seconds for an example that needs what the vehicle lacks (default 60)",
    )
    ap.add_argument(
        "--stream-s", type=float, default=20.0, help="seconds a streaming example runs (default 20)"
    )
    ap.add_argument("--only", action="append", default=[], help="run only this example (repeatable)")
    ap.add_argument(
        "--out", type=Path, default=Path("logs/mavsdk-examples"), help="logs and results.json here"
    )
    ap.add_argument("--seed", type=int, default=1, help="sensor-noise seed of every run")
    ap.add_argument("--isolate", action="store_true", help="run in a network namespace of its own (root)")
    return ap


def _isolate(argv: list[str]) -> NoReturn:
    """Become this tool again in a new network namespace with only the loopback, up.

    unshare execs sh, which execs python, in this very process: the tool itself, with its output, its
    exit status, and every signal sent to it (Ctrl-C, SIGTERM), with no parent left in between.
    """
    if os.geteuid() != 0 or shutil.which("unshare") is None or shutil.which("ip") is None:
        raise ToolError("--isolate needs root, unshare and ip")
    rest = [a for a in argv if a != "--isolate"]
    cmd = [
        "unshare",
        "--net",
        "--",
        "sh",
        "-c",
        'ip link set lo up && exec "$0" "$@"',
        sys.executable,
        __file__,
    ]
    sys.stdout.flush()
    sys.stderr.flush()
    try:
        os.execvpe("unshare", [*cmd, *rest], dict(os.environ, **{_ISOLATED_ENV: "1"}))
    except OSError as exc:
        raise ToolError(f"--isolate: {exc}") from exc


def _stopped(signum: int, frame: object) -> None:  # noqa: ARG001 - the signal handler's signature
    raise KeyboardInterrupt  # SIGTERM: the finally blocks stop the running example and vehicle


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    signal.signal(signal.SIGTERM, _stopped)
    args = build_parser().parse_args(argv)
    try:
        if args.isolate and not os.environ.get(_ISOLATED_ENV):
            _isolate(argv)
        if not args.speed_factor >= 0.0:
            raise ToolError("--speed-factor must be >= 0")
        if not (args.timeout > 0 and args.stream_s > 0 and args.needs_timeout > 0):
            raise ToolError("--timeout, --needs-timeout and --stream-s must be > 0")
        scripts = examples_in(args.examples)
        if args.only:
            unknown = sorted(set(args.only) - {p.name for p in scripts})
            if unknown:
                raise ToolError(f"--only: no example named {', '.join(unknown)} in {args.examples}")
            scripts = [p for p in scripts if p.name in args.only]
        python = args.python or default_python()
        version = check_python(python)
    except ToolError as exc:
        print(f"run_mavsdk_examples: error: {exc}", file=sys.stderr)
        return 2
    mode = "real time" if args.speed_factor == 1.0 else f"speed factor {args.speed_factor:g}"
    print(f"{len(scripts)} examples, mavsdk {version} ({python}), sitl run at {mode}", flush=True)
    outcomes: list[Outcome] = []
    interrupted = False
    try:
        for script in scripts:
            outcome = run_one(script, args, python)
            outcomes.append(outcome)
            print(
                f"{outcome.result:7} {outcome.example} ({outcome.seconds:.0f} s) {outcome.detail}", flush=True
            )
    except KeyboardInterrupt:
        interrupted = True
        print("stopped: the examples run so far", flush=True)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "results.json").write_text(
        json.dumps([asdict(o) for o in outcomes], indent=1), encoding="utf-8"
    )
    print()
    print(table(outcomes))
    print()
    print(summary(outcomes))
    if interrupted:
        return 130
    return 0 if all(o.result in ("PASS", "N/A") for o in outcomes) else 1


if __name__ == "__main__":
    sys.exit(main())
