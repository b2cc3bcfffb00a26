"""How ``tools/run_mavsdk_examples.py`` runs things, every child by :mod:`sitl.supervisor`:

* the examples of a folder (:func:`examples_in`) and the Python with ``mavsdk`` 3.x to run them
  (:func:`check_python`, :func:`default_python`: ``tools/bootstrap_mavsdk3.sh``);
* a fresh ``sitl run`` per example (:func:`start_vehicle`, :func:`stop_vehicle`), its output in
  ``vehicle.log``;
* the example (:func:`run_example`): in a session of its own, so that the ``mavsdk_server`` it starts
  is in its process group, stopped with it by SIGINT (as Ctrl-C would), then SIGKILL; its stdout and
  stderr together, as one stream, in ``example.log``;
* :func:`run_one`: the three together, and the verdict (``mavsdk_examples_rules.py``).
"""

from __future__ import annotations

import argparse
import os
import re
import signal
import time
from dataclasses import dataclass
from pathlib import Path
from typing import IO

from mavsdk_examples_rules import EXPECTATIONS, PARAMS_FILE, Expectation, Outcome, classify

from sitl.supervisor import Child, ChildError, python_command

REPO = Path(__file__).resolve().parents[1]
_READY = re.compile(r"^autopilot: GCS link 127\.0\.0\.1:\d+, API link 127\.0\.0\.1:\d+")
_LOCKSTEP_PARAMS = "COM_DISARM_PRFLT = 60.0\nCOM_OF_LOSS_T = 10.0\n"
VEHICLE_START_TIMEOUT_S = 120.0  # sitl run up: interpreter start, imports, numba's kernel cache
VEHICLE_STOP_TIMEOUT_S = 30.0  # SIGTERM → exit (it stops its plant and autopilot, writes their logs)
EXAMPLE_STOP_TIMEOUT_S = 5.0  # each of SIGINT → group empty, SIGKILL → group empty
EXAMPLE_EOF_TIMEOUT_S = 5.0  # an example that exited: the rest of its output through the pipe
PROBE_TIMEOUT_S = 60.0  # `python -c "import mavsdk"`
BOOTSTRAP_TIMEOUT_S = 600.0  # tools/bootstrap_mavsdk3.sh: a venv and a pip install


class ToolError(Exception):
    """Bad input or a broken setup; printed as one line."""


@dataclass
class Vehicle:
    """A running ``sitl run`` and its log file (its stdout and stderr, line by line as they come)."""

    child: Child
    log: IO[str]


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
        (log_dir / "upload.params").write_text(PARAMS_FILE, encoding="utf-8")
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
