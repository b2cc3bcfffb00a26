"""One case of ``tools/bench_telemetry.py``: autopilot, ground clients, plant; the measured figures.

See ``bench_telemetry.py`` for what is measured and how. The plant and the autopilot are those of one
:class:`benchlib.Tree`; the ground clients are always this checkout's (``bench_telemetry.py
--mavsdk-client``/``--gcs-client``) or MAVProxy. Children are run by ``sitl.supervisor``.
"""

from __future__ import annotations

import contextlib
import importlib.util
import json
import os
import re
import selectors
import socket
import sys
import threading
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, cast

from benchlib import REPO, BenchError, Tree, cpu_delta_s, descendants, last_truth_alt, proc_table, read_json

from sitl import placement
from sitl.supervisor import Child, ChildError, Mark, children, python_command

SCRIPT_PATH = Path(__file__).resolve().parent / "bench_telemetry.py"  # runs the clients
RATE_HZ = 250
STEP_US = 1_000_000 // RATE_HZ
SCRIPT = "0:0,0,5"
START_MARK = "controller at"  # plant stderr, first HEARTBEAT from the autopilot: stepping starts
END_MARK = "exit ("  # autopilot stderr: duration reached, before the logs are written
STARTUP_TIMEOUT_S = 60.0  # interpreter start + imports of one process
CONNECT_TIMEOUT_S = 60.0  # a client: start-up + discovery of the autopilot
PARAMS_TIMEOUT_S = 30.0  # MAVProxy's parameter download after it detected the vehicle
LOOP_START_TIMEOUT_S = 10.0  # plant listening → its first HEARTBEAT from the autopilot (1 Hz)
STOP_TIMEOUT_S = 10.0  # each step of stopping a child
LINE_TIMEOUT_S = 5.0  # an exited child's last lines still in the pipe
REPLY_TIMEOUT_S = 5.0  # the MAVSDK client answering a count request
PLANT_MARGIN_S = 10.0  # the plant's --duration beyond the autopilot's
CASES = ("none", "mavsdk", "mavsdk+mavproxy")
CASE_TITLES = {
    "no-links": "(0) --no-mavlink",
    "none": "(a) no client",
    "mavsdk": "(b) MAVSDK",
    "mavsdk+mavproxy": "(c) MAVSDK+MAVProxy",
}


class Sinks:
    """UDP sockets on 127.0.0.1 standing in for the links' configured outputs, drained and counted."""

    def __init__(self, names: Sequence[str]) -> None:
        self._sel = selectors.DefaultSelector()
        self.ports: dict[str, int] = {}
        self.counts: dict[str, int] = dict.fromkeys(names, 0)
        self._socks: list[socket.socket] = []
        for name in names:
            sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            sock.bind(("127.0.0.1", 0))
            sock.setblocking(False)
            self._socks.append(sock)
            self.ports[name] = int(sock.getsockname()[1])
            self._sel.register(sock, selectors.EVENT_READ, name)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._drain, daemon=True)
        self._thread.start()

    def _drain(self) -> None:
        while not self._stop.is_set():
            for key, _ in self._sel.select(0.2):
                sock = cast("socket.socket", key.fileobj)
                with contextlib.suppress(BlockingIOError, OSError):
                    while True:
                        sock.recv(65536)
                        self.counts[key.data] += 1

    def close(self) -> None:
        """Stop draining and close the sockets."""
        self._stop.set()
        self._thread.join(2.0)
        for sock in self._socks:
            sock.close()
        self._sel.close()


def reserve_udp_port() -> int:
    """A free UDP port on 127.0.0.1 (bound to port 0, read, released) for the plant to bind next."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


@dataclass(frozen=True, slots=True)
class CaseResult:
    """One plant + autopilot (+ clients) run, measured over the control loop's life."""

    case: str
    duration_s: float
    window_wall_s: float
    sim_s: float
    loop_health: dict[str, Any]
    cpu: dict[str, float]
    final_alt_m: float
    sink_datagrams_per_s: dict[str, float]
    mavsdk_rates_hz: dict[str, float]
    mavproxy: str
    mavproxy_params: bool
    exit_reason: str
    plant: dict[str, Any]


def mavproxy_available() -> bool:
    """True if MAVProxy can be imported by ``sys.executable``."""
    return importlib.util.find_spec("MAVProxy") is not None


def autopilot_command(
    case: str, frame: str, sim_port: int, duration_s: float, log_dir: Path, sinks: dict[str, int]
) -> list[str]:
    """``python -m autopilot.cli …`` of ``case`` (ground links on ephemeral ports, outputs to ``sinks``)."""
    cmd = python_command(
        "autopilot.cli", "--frame", frame, "--sim", f"127.0.0.1:{sim_port}", "--clock", "wall",
        "--rate", str(RATE_HZ), "--script", SCRIPT, "--duration", f"{duration_s:g}",
        "--log-dir", str(log_dir),
    )  # fmt: skip
    if case == "no-links":
        return [*cmd, "--no-mavlink"]
    return [
        *cmd, "--gcs-port", "0", "--api-port", "0",
        "--gcs-remote", f"127.0.0.1:{sinks['gcs']}", "--api-remote", f"127.0.0.1:{sinks['api']}",
    ]  # fmt: skip


def plant_command(frame: str, sim_port: int, duration_s: float, summary_json: Path) -> list[str]:
    """``python -m sitl.cli plant …`` in real time on ``sim_port``."""
    return python_command(
        "sitl.cli", "plant", "--frame", frame, "--port", str(sim_port), "--speed-factor", "1",
        "--step-us", str(STEP_US), "--duration", f"{duration_s + PLANT_MARGIN_S:g}",
        "--summary-json", str(summary_json),
    )  # fmt: skip


def _link_port(autopilot: Child, mark: Mark, name: str) -> int:
    autopilot.wait_mark(mark, STARTUP_TIMEOUT_S)
    # "<name> link on 127.0.0.1:PORT, outputs ..."
    where = mark.line.partition(f"{name} link on ")[2].partition(",")[0]
    host, _, port = where.rpartition(":")
    if host != "127.0.0.1" or not port.isdigit():
        raise BenchError(f"autopilot: {name} link not on 127.0.0.1: {mark.line!r}")
    return int(port)


def _client(kind: str, port: int, marks: Sequence[Mark], cwd: Path, **env: str) -> Child:
    """This checkout's client ``--mavsdk-client`` or ``--gcs-client`` (whatever the tree measured)."""
    cmd = [sys.executable, str(SCRIPT_PATH), f"--{kind}-client", str(port)]
    return Child(
        kind, cmd, cwd=cwd, env=dict(os.environ, PYTHONPATH=str(REPO), **env), stdin_pipe=True, marks=marks
    )


def run_case(tree: Tree, case: str, frame: str, duration_s: float, log_dir: Path) -> CaseResult:
    """Autopilot first, then the clients of ``case``, then the plant; return the measured figures."""
    log_dir.mkdir(parents=True, exist_ok=True)
    plant_json = log_dir / "plant.json"
    sim_port = reserve_udp_port()
    sinks = Sinks(("gcs", "api"))
    pids: dict[str, int] = {}
    mavsdk: Child | None = None

    def probe(tag: str) -> dict[str, Any]:  # in the reader thread, as the line arrives
        sample = {"procs": proc_table(), "sinks": dict(sinks.counts), "steal": placement.host_steal_s()}
        if mavsdk is not None:
            mavsdk.send_line(tag)  # it answers "counts <tag> {...}"
        return sample

    ap_cmd = autopilot_command(case, frame, sim_port, duration_s, log_dir, sinks.ports)
    mavproxy_kind = "-"
    params_seen = False
    try:
        with children() as kids:
            gcs_mark, api_mark = Mark("gcs link on "), Mark("api link on ")
            end = Mark(re.escape(END_MARK), sample=lambda: probe("end"))
            marks = (gcs_mark, api_mark, end)
            autopilot = Child("autopilot", ap_cmd, cwd=tree.path, env=tree.env(), marks=marks)
            kids.append(autopilot)
            pids["autopilot"] = autopilot.pid
            if case != "no-links":
                gcs_port = _link_port(autopilot, gcs_mark, "gcs")
                api_port = _link_port(autopilot, api_mark, "api")

            pending: list[tuple[Child, Mark, float]] = []
            params: Mark | None = None
            if case in ("mavsdk", "mavsdk+mavproxy"):
                ready = Mark("mavsdk-client connected")
                mavsdk = _client("mavsdk", api_port, (ready,), REPO)
                kids.append(mavsdk)
                pids["mavsdk"] = mavsdk.pid
                pending.append((mavsdk, ready, CONNECT_TIMEOUT_S))
            if case == "mavsdk+mavproxy":
                mp_dir = log_dir / "mavproxy"
                mp_dir.mkdir()
                detected = Mark("Detected vehicle")
                if mavproxy_available():
                    mavproxy_kind = "MAVProxy"
                    params = Mark(r"Received \d+ parameters")  # also "... (ftp)"
                    mp_cmd = python_command(
                        "MAVProxy.mavproxy",
                        f"--master=udpout:127.0.0.1:{gcs_port}",
                        f"--state-basedir={mp_dir}",
                    )
                    env = dict(os.environ, HOME=str(mp_dir))
                    mp_marks = (detected, params)
                    mavproxy = Child("mavproxy", mp_cmd, cwd=mp_dir, env=env, stdin_pipe=True, marks=mp_marks)
                else:
                    mavproxy_kind = "pymavlink stand-in"
                    mavproxy = _client("gcs", gcs_port, (detected,), mp_dir, HOME=str(mp_dir))
                kids.append(mavproxy)
                pids["mavproxy"] = mavproxy.pid
                pending.append((mavproxy, detected, CONNECT_TIMEOUT_S))
                if params is not None:
                    pending.append((mavproxy, params, CONNECT_TIMEOUT_S + PARAMS_TIMEOUT_S))
            for kid, mark, timeout_s in pending:  # started together, waited for in turn
                kid.wait_mark(mark, timeout_s)
            params_seen = params is not None and params.seen.is_set()
            if not autopilot.running:
                raise BenchError(f"autopilot exited during the clients' start-up\n{autopilot.tail()}")

            start = Mark(re.escape(START_MARK), sample=lambda: probe("start"))
            plant_cmd = plant_command(frame, sim_port, duration_s, plant_json)
            plant = Child("plant", plant_cmd, cwd=tree.path, env=tree.env(), marks=(start,))
            kids.append(plant)
            pids["plant"] = plant.pid
            try:  # a pattern matching anything: the first line on stdout
                _, first = plant.wait_line("", STARTUP_TIMEOUT_S, stream="out")
            except ChildError:
                raise BenchError(
                    f"plant: no 'listening' line within {STARTUP_TIMEOUT_S:g} s\n{plant.tail()}"
                ) from None
            if first != f"plant listening on 127.0.0.1:{sim_port}":
                plant.wait(STOP_TIMEOUT_S)
                raise BenchError(f"plant: unexpected first line {first!r}\n{plant.tail()}")
            plant.wait_mark(start, LOOP_START_TIMEOUT_S)

            flight_timeout_s = 30.0 + 1.5 * duration_s
            if not autopilot.wait(flight_timeout_s):
                raise BenchError(
                    f"autopilot still running {flight_timeout_s:g} s after the plant started\n"
                    f"{autopilot.tail()}\n{plant.tail()}"
                )
            with contextlib.suppress(ChildError):  # the line may still be in the pipe
                autopilot.wait_mark(end, LINE_TIMEOUT_S)
            if autopilot.returncode != 0 or not end.seen.is_set():
                raise BenchError(
                    f"autopilot exited with status {autopilot.returncode} "
                    f"(exit line seen: {end.seen.is_set()})\n{autopilot.tail()}\n{plant.tail()}"
                )
            summary = read_json(log_dir / "summary.json", autopilot)
            rates: dict[str, float] = {}
            if mavsdk is not None:
                rates = _mavsdk_rates(mavsdk)
            for kid in kids[1:]:
                if not kid.running:
                    raise BenchError(f"{kid.name} exited during the window\n{kid.tail()}")
            plant.terminate()
            if not plant.wait(STOP_TIMEOUT_S):
                raise BenchError(f"plant ignored SIGTERM for {STOP_TIMEOUT_S:g} s\n{plant.tail()}")
            plant_summary = read_json(plant_json, plant)
    finally:
        sinks.close()

    wall_s = end.t_s - start.t_s
    s0, s1 = start.sampled, end.sampled
    t0, t1 = s0["procs"], s1["procs"]
    ours = {name: descendants(t1, pid) for name, pid in pids.items()} | {"bench": {os.getpid()}}
    cpu = {name: cpu_delta_s(t0, t1, group) / wall_s for name, group in ours.items()}
    mine = set().union(*ours.values())
    cpu["others"] = cpu_delta_s(t0, t1, set(t1) - mine) / wall_s
    cpu["steal"] = (s1["steal"] - s0["steal"]) / wall_s
    sink_rates = {name: (s1["sinks"][name] - s0["sinks"][name]) / wall_s for name in sinks.counts}
    exit_reason = str(summary.get("exit_reason", "?"))
    if exit_reason != "duration reached":
        raise BenchError(f"autopilot exit reason {exit_reason!r}")
    return CaseResult(
        case=case,
        duration_s=duration_s,
        window_wall_s=wall_s,
        sim_s=float(summary["sim_time_s"]),
        loop_health=dict(summary["loop_health"]),
        cpu=cpu,
        final_alt_m=last_truth_alt(log_dir / "flight.csv"),
        sink_datagrams_per_s=sink_rates,
        mavsdk_rates_hz=rates,
        mavproxy=mavproxy_kind,
        mavproxy_params=params_seen,
        exit_reason=exit_reason,
        plant=plant_summary,
    )


def _mavsdk_rates(mavsdk: Child) -> dict[str, float]:
    """Messages per second the MAVSDK client received between its two count replies (start, end)."""
    got: list[dict[str, Any]] = []
    for tag in ("start", "end"):
        try:
            _, line = mavsdk.wait_line(rf"^counts {tag} ", REPLY_TIMEOUT_S, stream="out")
        except ChildError:
            raise BenchError(f"mavsdk client did not answer a count request\n{mavsdk.tail()}") from None
        got.append(json.loads(line.removeprefix(f"counts {tag} ")))
    dt = float(got[1]["t"]) - float(got[0]["t"])
    return {k: (got[1][k] - got[0][k]) / dt for k in got[0] if k != "t"} if dt > 0 else {}
