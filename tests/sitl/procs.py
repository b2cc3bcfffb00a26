"""Start the real plant and autopilot processes for integration tests, and watch their output.

The processes are :class:`sitl.supervisor.Child` (the supervisor the tools and benchmarks use too).
Every wait is for a condition with a timeout (a line on stderr, a process exit), never a fixed sleep.
All sockets are on 127.0.0.1; the plant binds an ephemeral port and tells us which.
"""

from __future__ import annotations

import csv
import json
import math
import os
import sys
from pathlib import Path
from typing import Any

from sitl import placement
from sitl.supervisor import Child

PYTHON = sys.executable
REPO = Path(__file__).resolve().parents[2]


def spawn(args: list[str], name: str, env: dict[str, str] | None = None) -> Child:
    """Start ``python args…`` from the repository root, its output collected by the shared supervisor
    (``env``: variables added to this environment)."""
    return Child(name, [PYTHON, *args], cwd=REPO, env=dict(os.environ, **(env or {})))


def stop_pair(autopilot: Child, plant: Child, timeout_s: float = 20.0) -> None:
    """SIGTERM to both (so each writes its logs), then wait for each with a timeout, SIGKILL after it."""
    autopilot.terminate()
    plant.terminate()
    for proc in (autopilot, plant):
        try:
            proc.wait(timeout_s)
        finally:
            proc.kill()


# Plant and autopilot share one CPU, as `sitl run` does in lockstep (sitl.placement explains why);
# the test process, MAVSDK and MAVProxy keep the other CPUs.
PAIR_CPU = placement.lockstep_cpu()


def wall_client_params(out_dir: Path, **overrides: float) -> tuple[str, ...]:
    """``--params`` for an autopilot that a wall-clock client (MAVSDK, MAVProxy, a test) commands in lockstep.

    Such a client waits in wall time (an armed state arrives with the 1 Hz heartbeat, MAVProxy reads its
    stdin) while lockstep runs ~15-30x faster, so PX4's 10 s preflight auto-disarm (COM_DISARM_PRFLT)
    would be a fraction of a second of the client's time. A minute of simulated time is given instead.
    Likewise MAVSDK streams offboard setpoints at 20 Hz of wall time, 0.75-1.25 s of simulated time
    apart at 15-25x: the 1 s offboard loss timeout (COM_OF_LOSS_T) gets 10 s. ``overrides`` are further
    parameter values (a test pacing the plant to real time may put COM_OF_LOSS_T back).
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / "wall-client-params.toml"
    values = {"COM_DISARM_PRFLT": 60.0, "COM_OF_LOSS_T": 10.0, **overrides}
    path.write_text("".join(f"{k} = {v}\n" for k, v in values.items()), encoding="utf-8")
    return ("--params", str(path))


def start_plant(
    out_dir: Path, *extra: str, frame: str = "x", cpu: int | None = PAIR_CPU
) -> tuple[Child, int]:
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
) -> Child:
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
) -> tuple[Child, Child]:
    """Run plant + autopilot in lockstep until the autopilot's duration ends; both exit cleanly."""
    plant, port = start_plant(
        out_dir, "--seed", str(seed), "--duration", str(duration_s + 1.0), *plant_args, frame=frame
    )
    try:
        ap = start_autopilot(
            port, out_dir, "--script", script, "--duration", str(duration_s), *autopilot_args, frame=frame
        )
        try:
            assert ap.exit_code(timeout_s) == 0, ap.text()
        finally:
            ap.kill()
        assert plant.exit_code(60.0) == 0, plant.text()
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
