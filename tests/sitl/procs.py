"""Start the real plant and autopilot processes for integration tests, and watch their output.

Every wait is for a condition with a timeout (a line on stderr, a process exit), never a fixed sleep.
All sockets are on 127.0.0.1; the plant binds an ephemeral port and tells us which.
"""

from __future__ import annotations

import csv
import json
import math
import os
import re
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

from autopilot import runtime

PYTHON = sys.executable
REPO = Path(__file__).resolve().parents[2]


@dataclass
class Proc:
    """A child process whose stdout/stderr lines are collected with arrival times (monotonic)."""

    popen: subprocess.Popen[str]
    name: str
    lines: list[tuple[float, str, str]] = field(default_factory=list)  # (t, stream, text)
    cond: threading.Condition = field(default_factory=threading.Condition)

    def _drain(self, stream: IO[str], label: str) -> None:
        for line in stream:
            with self.cond:
                self.lines.append((time.monotonic(), label, line.rstrip("\n")))
                self.cond.notify_all()
        with self.cond:
            self.cond.notify_all()

    def start_readers(self) -> None:
        assert self.popen.stdout is not None
        assert self.popen.stderr is not None
        for stream, label in ((self.popen.stdout, "out"), (self.popen.stderr, "err")):
            threading.Thread(target=self._drain, args=(stream, label), daemon=True).start()

    def wait_line(self, pattern: str, timeout_s: float, stream: str | None = None) -> tuple[float, str]:
        """First collected line matching ``pattern`` (regex); raises AssertionError on timeout or exit."""
        regex = re.compile(pattern)
        deadline = time.monotonic() + timeout_s
        seen = 0
        with self.cond:
            while True:
                for t, label, text in self.lines[seen:]:
                    if (stream is None or label == stream) and regex.search(text):
                        return t, text
                seen = len(self.lines)
                remaining = deadline - time.monotonic()
                if remaining <= 0 or (self.popen.poll() is not None and seen == len(self.lines)):
                    # one last look after exit: readers may still be flushing
                    if self.popen.poll() is not None and remaining > 0:
                        self.cond.wait(min(0.5, remaining))
                        if len(self.lines) > seen:
                            continue
                    raise AssertionError(f"{self.name}: no line matching {pattern!r}; output:\n{self.text()}")
                self.cond.wait(remaining)

    def text(self) -> str:
        with self.cond:
            return "\n".join(f"[{label}] {text}" for _, label, text in self.lines)

    def wait(self, timeout_s: float) -> int:
        return self.popen.wait(timeout=timeout_s)

    def kill(self) -> None:
        if self.popen.poll() is None:
            self.popen.kill()
            self.popen.wait(timeout=10)

    def terminate(self) -> None:
        if self.popen.poll() is None:
            self.popen.send_signal(signal.SIGTERM)


def spawn(args: list[str], name: str) -> Proc:
    """Start ``python -m ...`` with unbuffered output."""
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    popen = subprocess.Popen(
        [PYTHON, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=REPO, env=env
    )
    proc = Proc(popen, name)
    proc.start_readers()
    return proc


# Plant and autopilot share one CPU, as `sitl run` does in lockstep (autopilot.runtime explains why);
# the test process, MAVSDK and MAVProxy keep the other CPUs.
PAIR_CPU = runtime.lockstep_cpu()


def wall_client_params(out_dir: Path) -> tuple[str, ...]:
    """``--params`` for an autopilot that a wall-clock client (MAVSDK, MAVProxy, a test) commands in lockstep.

    Such a client waits in wall time (an armed state arrives with the 1 Hz heartbeat, MAVProxy reads its
    stdin) while lockstep runs ~15-30x faster, so PX4's 10 s preflight auto-disarm (COM_DISARM_PRFLT)
    would be a fraction of a second of the client's time. A minute of simulated time is given instead.
    Likewise MAVSDK streams offboard setpoints at 20 Hz of wall time, 0.75-1.25 s of simulated time
    apart at 15-25x: the 1 s offboard loss timeout (COM_OF_LOSS_T) gets 10 s.
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / "wall-client-params.toml"
    path.write_text("COM_DISARM_PRFLT = 60.0\nCOM_OF_LOSS_T = 10.0\n", encoding="utf-8")
    return ("--params", str(path))


def start_plant(out_dir: Path, *extra: str, frame: str = "x", cpu: int | None = PAIR_CPU) -> tuple[Proc, int]:
    """Plant on an ephemeral port with truth log and summary in ``out_dir``; returns (process, port)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    pin = ("--cpu", str(cpu)) if cpu is not None else ()
    proc = spawn(
        [
            "-m",
            "sitl.cli",
            "plant",
            "--frame",
            frame,
            "--port",
            "0",
            "--truth-log",
            str(out_dir / "truth.csv"),
            "--summary-json",
            str(out_dir / "plant.json"),
            *pin,
            *extra,
        ],
        "plant",
    )
    _, line = proc.wait_line(r"^plant listening on 127\.0\.0\.1:\d+$", 60.0, stream="out")
    return proc, int(line.rsplit(":", 1)[1])


def start_autopilot(
    port: int, out_dir: Path, *extra: str, frame: str = "x", cpu: int | None = PAIR_CPU
) -> Proc:
    """Autopilot talking to the plant at ``port``, logging into ``out_dir``; its ground links bind
    ephemeral ports unless ``extra`` says otherwise (tests must not collide with another SITL)."""
    pin = ("--cpu", str(cpu)) if cpu is not None else ()
    if "--gcs-port" not in extra and "--no-mavlink" not in extra:
        extra = ("--gcs-port", "0", "--api-port", "0", *extra)
    return spawn(
        [
            "-m",
            "autopilot.cli",
            "--frame",
            frame,
            "--sim",
            f"127.0.0.1:{port}",
            "--log-dir",
            str(out_dir),
            *pin,
            *extra,
        ],
        "autopilot",
    )


def fly(
    out_dir: Path,
    script: str,
    duration_s: float,
    *,
    frame: str = "x",
    seed: int = 0,
    plant_args: tuple[str, ...] = (),
    autopilot_args: tuple[str, ...] = (),
    timeout_s: float = 240.0,
) -> tuple[Proc, Proc]:
    """Run plant + autopilot in lockstep until the autopilot's duration ends; both exit cleanly."""
    plant, port = start_plant(
        out_dir, "--seed", str(seed), "--duration", str(duration_s + 1.0), *plant_args, frame=frame
    )
    try:
        ap = start_autopilot(
            port, out_dir, "--script", script, "--duration", str(duration_s), *autopilot_args, frame=frame
        )
        try:
            assert ap.wait(timeout_s) == 0, ap.text()
        finally:
            ap.kill()
        assert plant.wait(60.0) == 0, plant.text()
    finally:
        plant.kill()
    return plant, ap


def read_csv(path: Path) -> dict[str, list[float]]:
    """Columns of a CSV file as float lists."""
    with path.open(newline="", encoding="utf-8") as f:
        rows = list(csv.reader(f))
    header, data = rows[0], rows[1:]
    return {name: [float(r[i]) for r in data] for i, name in enumerate(header)}


def read_json(path: Path) -> dict[str, Any]:
    data: dict[str, Any] = json.loads(path.read_text(encoding="utf-8"))
    return data


def yaw_enu(qw: float, qx: float, qy: float, qz: float) -> float:
    """z-y-x yaw of a body→ENU quaternion [rad]."""
    return math.atan2(2.0 * (qx * qy + qw * qz), 1.0 - 2.0 * (qy * qy + qz * qz))


def attitude_error_deg(a: tuple[float, ...], b: tuple[float, ...]) -> float:
    """Angle of the rotation between two unit quaternions [deg]."""
    dot = abs(sum(x * y for x, y in zip(a, b, strict=True)))
    return math.degrees(2.0 * math.acos(min(1.0, dot)))
