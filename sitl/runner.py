"""Start and stop the plant and the autopilot as two child processes (``sitl run``, ``sitl demo``).

A home (``--home`` or ``PX4_HOME_LAT/LON/ALT``, see :mod:`autopilot.home`) goes to both children as
``--home=LAT,LON,ALT``: the plant's ENU origin and the autopilot's estimator origin (PX4's
``commander set_ekf_origin``) are then the same point, as they are when both read the environment
variables. Without one, the plant uses its default home and the autopilot the first GPS fix.

A child that exits before it is up is reported as :class:`ChildStartError` with its last line of
output (``plant did not start: …``), never as a traceback of the parent.
"""

from __future__ import annotations

import asyncio
import contextlib
import ctypes
import re
import signal
import sys
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from autopilot.home import ENV_VARS, Lla, format_home
from sitl.sensors import DEFAULT_HOME


def _die_with_parent() -> None:
    """In the forked child: ask Linux for SIGTERM when ``sitl run`` dies, however it dies.

    Ctrl-C and SIGTERM stop the children in order; a SIGKILL of ``sitl run`` (a test's cleanup, the OOM
    killer) would otherwise leave them flying under init, holding their fixed ports (PR_SET_PDEATHSIG).
    """
    libc = ctypes.CDLL(None, use_errno=True)
    libc.prctl(_PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)


_PR_SET_PDEATHSIG = 1
_DIE_WITH_PARENT = _die_with_parent if sys.platform == "linux" else None

HOME_HELP = (
    "LAT,LON,ALT [deg, deg, m AMSL] of the home, anywhere on Earth (--home=-33.87,151.21,40 and "
    "--home -33.87,151.21,40 both work); sitl run and sitl demo give it to the plant (its ENU origin) "
    f"and to the autopilot (its estimator origin). Default: {'/'.join(ENV_VARS)} if set, else PX4's "
    f"Zurich home {DEFAULT_HOME.lat_deg},{DEFAULT_HOME.lon_deg},{DEFAULT_HOME.alt_amsl_m:g}"
)
_START_TIMEOUT_S = 120.0
_ERROR_PREFIX = re.compile(r"^[\w .-]+: error: ")  # "sitl plant: error: ", "autopilot: error: "


class ChildStartError(RuntimeError):
    """A child process exited (or never answered) before it was up; the message is one line."""


def error_line(output: str) -> str:
    """The last non-empty line of a child's output without its ``PROG: error:`` prefix."""
    lines = [line.strip() for line in output.splitlines() if line.strip()]
    if not lines:
        return "no output"
    return _ERROR_PREFIX.sub("", lines[-1])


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
    stream: asyncio.StreamReader,
    prefix: str,
    quiet: bool,
    found: dict[str, asyncio.Future[str]],
    tail: deque[str] | None = None,
) -> None:
    while line := await stream.readline():
        text = line.decode(errors="replace")
        for pattern, fut in found.items():
            if not fut.done() and re.search(pattern, text):
                fut.set_result(text)
        if tail is not None:
            tail.append(text)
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
    home: Lla | None = None,
    no_noise: bool = False,
    script: str | None = None,
    duration_s: float | None = None,
    autopilot_args: tuple[str, ...] = (),
    quiet: bool = False,
    ephemeral_links: bool = True,
    cpu: int | None = None,
    busy_poll: tuple[int, int, int] | None = None,
    faults: tuple[str, ...] = (),
) -> ProcessPair:
    """Start the plant on a free port, then the autopilot against it; return once both are up.

    ``cpu``: pin both processes to this CPU (what a lockstep pair wants, see :mod:`sitl.placement`).
    ``busy_poll``: (plant CPU, autopilot CPU, µs) — one CPU each, both polling their sockets that long.
    ``home``: the plant's home and the autopilot's origin (None: the children's defaults).
    ``faults``: the plant's ``--fault`` failures (``KIND@T``, :func:`sitl.faults.parse_fault`).

    Raises:
        ChildStartError: a child exited before it was up (the message has its last line of output).
    """
    log_dir.mkdir(parents=True, exist_ok=True)
    common = ["--frame", frame, *(["--vehicle", vehicle] if vehicle else []), "--instance", str(instance)]
    if home is not None:
        # one word with '=': a southern or western home starts with '-' (see autopilot.home)
        common.append(f"--home={format_home(home)}")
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
        "0" if ephemeral_links else str(4560 + instance),  # PX4's simulator port of the instance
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
    if no_noise:
        plant_cmd.append("--no-noise")
    plant_cmd.extend(f"--fault={fault}" for fault in faults)
    if duration_s:
        plant_cmd += ["--duration", str(duration_s + 1.0)]  # the plant outlives the controller's duration
    plant = await asyncio.create_subprocess_exec(
        *plant_cmd,
        stdout=asyncio.subprocess.PIPE,
        stderr=asyncio.subprocess.PIPE,
        preexec_fn=_DIE_WITH_PARENT,
    )
    assert plant.stdout is not None
    assert plant.stderr is not None
    try:
        first = (await asyncio.wait_for(plant.stdout.readline(), _START_TIMEOUT_S)).decode().strip()
    except TimeoutError:
        await _kill(plant)
        raise ChildStartError(f"plant did not start within {_START_TIMEOUT_S:g} s") from None
    if not first.startswith("plant listening on "):
        await _kill(plant)
        raise ChildStartError("plant did not start: " + error_line((await plant.stderr.read()).decode()))
    endpoint = first.removeprefix("plant listening on ")
    ap_cmd = [sys.executable, "-m", "autopilot.cli", *common, "--sim", endpoint, "--log-dir", str(log_dir)]
    if ephemeral_links:
        ap_cmd += ["--gcs-port", "0", "--api-port", "0"]
    if script:
        ap_cmd += ["--script", script]
    if duration_s:
        ap_cmd += ["--duration", str(duration_s)]
    if speed_factor > 0.0:
        ap_cmd += ["--pace-factor", str(speed_factor)]  # a lockstep autopilot's lateness vs real time
    ap_cmd += ap_extra + list(autopilot_args)
    autopilot = await asyncio.create_subprocess_exec(
        *ap_cmd, stderr=asyncio.subprocess.PIPE, preexec_fn=_DIE_WITH_PARENT
    )
    assert autopilot.stderr is not None
    loop = asyncio.get_running_loop()
    found: dict[str, asyncio.Future[str]] = {
        r"api link on 127\.0\.0\.1:\d+": loop.create_future(),
        r"gcs link on 127\.0\.0\.1:\d+": loop.create_future(),
    }
    tail: deque[str] = deque(maxlen=20)
    forwards = [
        asyncio.create_task(_forward(plant.stderr, "plant", quiet, {})),
        asyncio.create_task(_forward(autopilot.stderr, "autopilot", quiet, found, tail)),
    ]
    pair = ProcessPair(plant, autopilot, endpoint, 0, 0, forwards)
    links: asyncio.Future[list[str]] = asyncio.ensure_future(asyncio.gather(*found.values()))
    exited: asyncio.Future[int] = asyncio.ensure_future(autopilot.wait())
    waiting: set[asyncio.Future[Any]] = {links, exited}
    done, _ = await asyncio.wait(waiting, timeout=_START_TIMEOUT_S, return_when=asyncio.FIRST_COMPLETED)
    if links in done:
        exited.cancel()
        pair.api_port, pair.gcs_port = (
            int(re.findall(r"127\.0\.0\.1:(\d+)", text)[0]) for text in links.result()
        )
    elif exited in done and autopilot.returncode != 0:
        _discard(links)
        await pair.stop()  # the plant; the autopilot's output is read to its end
        raise ChildStartError("autopilot did not start: " + error_line("".join(tail)))
    else:
        _discard(links)  # --no-mavlink (or a run already over): the caller sees port 0
        exited.cancel()
    return pair


def _discard(fut: asyncio.Future[Any]) -> None:
    """Cancel a gathering future and retrieve its outcome (no 'exception was never retrieved' log)."""
    fut.cancel()
    fut.add_done_callback(lambda f: f.cancelled() or f.exception())


async def _kill(proc: asyncio.subprocess.Process) -> None:
    if proc.returncode is None:
        with contextlib.suppress(ProcessLookupError):
            proc.kill()
    await proc.wait()
