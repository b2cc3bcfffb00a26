"""Start and stop the plant and the autopilot as two child processes (``sitl run``, ``sitl demo``)."""

from __future__ import annotations

import asyncio
import contextlib
import re
import signal
import sys
from dataclasses import dataclass, field
from pathlib import Path


@dataclass
class ProcessPair:
    """The two children and what they told us.

    Attributes:
        plant: the plant process.
        autopilot: the autopilot process.
        plant_endpoint: ``127.0.0.1:PORT`` the plant listens on.
        api_port: the autopilot's API-link port (MAVSDK connects with ``udpout://127.0.0.1:PORT``).
        gcs_port: the autopilot's GCS-link port.
    """

    plant: asyncio.subprocess.Process
    autopilot: asyncio.subprocess.Process
    plant_endpoint: str
    api_port: int
    gcs_port: int
    forwards: list[asyncio.Task[None]] = field(default_factory=list)

    async def stop(self, timeout_s: float = 10.0) -> None:
        """SIGTERM both (autopilot first so it writes its logs), then SIGKILL what is left."""
        for proc in (self.autopilot, self.plant):
            if proc.returncode is None:
                with contextlib.suppress(ProcessLookupError):
                    proc.send_signal(signal.SIGTERM)
        for proc in (self.autopilot, self.plant):
            try:
                await asyncio.wait_for(proc.wait(), timeout_s)
            except TimeoutError:
                proc.kill()
                await proc.wait()
        await asyncio.gather(*self.forwards, return_exceptions=True)


async def _forward(
    stream: asyncio.StreamReader, prefix: str, quiet: bool, found: dict[str, asyncio.Future[str]]
) -> None:
    while line := await stream.readline():
        text = line.decode(errors="replace")
        for pattern, fut in found.items():
            if not fut.done() and re.search(pattern, text):
                fut.set_result(text)
        if not quiet:
            sys.stderr.write(f"[{prefix}] {text}")


async def start_pair(
    log_dir: Path,
    *,
    frame: str = "x",
    vehicle: str | None = None,
    instance: int = 0,
    seed: int = 0,
    speed_factor: float = 0.0,
    home: str | None = None,
    no_noise: bool = False,
    script: str | None = None,
    duration_s: float | None = None,
    autopilot_args: tuple[str, ...] = (),
    quiet: bool = False,
    ephemeral_links: bool = True,
    cpu: int | None = None,
    busy_poll: tuple[int, int, int] | None = None,
) -> ProcessPair:
    """Start the plant on a free port, then the autopilot against it; return once both are up.

    ``cpu``: pin both processes to this CPU (what a lockstep pair wants, see :mod:`sitl.placement`).
    ``busy_poll``: (plant CPU, autopilot CPU, µs) — one CPU each, both polling their sockets that long.
    """
    log_dir.mkdir(parents=True, exist_ok=True)
    common = ["--frame", frame, *(["--vehicle", vehicle] if vehicle else []), "--instance", str(instance)]
    if cpu is not None:
        common += ["--cpu", str(cpu)]
    plant_extra: list[str] = []
    ap_extra: list[str] = []
    if busy_poll is not None:
        plant_cpu, ap_cpu, budget_us = busy_poll
        plant_extra = ["--cpu", str(plant_cpu), "--busy-poll-us", str(budget_us)]
        ap_extra = ["--cpu", str(ap_cpu), "--busy-poll-us", str(budget_us)]
    plant_cmd = [
        sys.executable,
        "-m",
        "sitl.cli",
        "plant",
        *common,
        "--port",
        "0",
        "--seed",
        str(seed),
        "--speed-factor",
        str(speed_factor),
        "--truth-log",
        str(log_dir / "truth.csv"),
        "--summary-json",
        str(log_dir / "plant.json"),
        *plant_extra,
    ]
    if home:
        plant_cmd += ["--home", home]
    if no_noise:
        plant_cmd.append("--no-noise")
    if duration_s:
        plant_cmd += ["--duration", str(duration_s + 1.0)]  # the plant outlives the controller's duration
    plant = await asyncio.create_subprocess_exec(
        *plant_cmd, stdout=asyncio.subprocess.PIPE, stderr=asyncio.subprocess.PIPE
    )
    assert plant.stdout is not None
    assert plant.stderr is not None
    first = (await asyncio.wait_for(plant.stdout.readline(), 120.0)).decode().strip()
    if not first.startswith("plant listening on "):
        await plant.wait()
        raise RuntimeError("plant did not start: " + (await plant.stderr.read()).decode())
    endpoint = first.removeprefix("plant listening on ")
    ap_cmd = [sys.executable, "-m", "autopilot.cli", *common, "--sim", endpoint, "--log-dir", str(log_dir)]
    if ephemeral_links:
        ap_cmd += ["--gcs-port", "0", "--api-port", "0"]
    if script:
        ap_cmd += ["--script", script]
    if duration_s:
        ap_cmd += ["--duration", str(duration_s)]
    ap_cmd += ap_extra + list(autopilot_args)
    autopilot = await asyncio.create_subprocess_exec(*ap_cmd, stderr=asyncio.subprocess.PIPE)
    assert autopilot.stderr is not None
    loop = asyncio.get_running_loop()
    found: dict[str, asyncio.Future[str]] = {
        r"api link on 127\.0\.0\.1:\d+": loop.create_future(),
        r"gcs link on 127\.0\.0\.1:\d+": loop.create_future(),
    }
    forwards = [
        asyncio.create_task(_forward(plant.stderr, "plant", quiet, {})),
        asyncio.create_task(_forward(autopilot.stderr, "autopilot", quiet, found)),
    ]
    ports: list[int] = []
    try:
        for fut in found.values():
            text = await asyncio.wait_for(fut, 120.0)
            ports.append(int(re.findall(r"127\.0\.0\.1:(\d+)", text)[0]))
    except TimeoutError:
        ports = [0, 0]  # --no-mavlink or a failure: the caller sees port 0
    return ProcessPair(plant, autopilot, endpoint, ports[0], ports[1], forwards)
