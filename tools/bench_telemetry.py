"""Benchmark of the real-time control loop under MAVLink telemetry load, with and without ground clients.

Run: ``python tools/bench_telemetry.py [--seconds D] [--frame x|+] [--json FILE] [--baseline]
[--against REF [--pairs N]]``

Three cases, run one after the other in one invocation and printed side by side, each a fresh pair of
the real console programs talking UDP on 127.0.0.1: the plant ``python -m sitl.cli plant
--speed-factor 1`` (real time, one step per 4 ms control period) and the autopilot ``python -m
autopilot.cli --clock wall --rate 250 --script 0:0,0,5`` (take off and hover at 5 m) with its two
ground links on ephemeral ports (``--gcs-port 0 --api-port 0``) and every default telemetry stream on
(``autopilot.mavlink.telemetry.DEFAULT_STREAMS_HZ``, on each link):

(0) with ``--baseline`` only, first: **no links** (``--no-mavlink``): the loop without any telemetry, the
    reference the three cases below are compared to;
(a) **no client**: nobody talks to the ground links; the streams still go to the links' outputs;
(b) **MAVSDK**: a MAVSDK-Python client in its own process (this file re-run with ``--mavsdk-client``),
    connected with ``udpout://`` to the API link, consuming the position, attitude (Euler) and
    attitude-quaternion streams and counting what arrives;
(c) **MAVSDK + MAVProxy**: as (b), plus MAVProxy, interactive (its stdin is a pipe kept open), on the
    GCS link with ``--master=udpout:127.0.0.1:<gcs_port>``, its ``--state-basedir``, working directory
    and ``HOME`` in a temporary directory, so nothing is written into the repository. Should MAVProxy
    not be importable, a pymavlink stand-in (1 Hz GCS heartbeat, reads everything) takes its place and
    the output says so.

**The measured window excludes start-up by construction.** The autopilot is started *before* the
plant, with ``--sim`` pointing at a free port reserved for the plant (bound to 127.0.0.1:0 by this
script and released just before the plant binds it; should anything take it in between, the plant
fails to bind and the run stops with its error). It opens its ground links and idles (its control
loop waits for the first HIL_SENSOR), so the clients connect and finish their start-up traffic while
the loop is not running yet: MAVSDK until ``first_autopilot`` returns, MAVProxy until it has printed
``Detected vehicle`` and ``Received N parameters`` (its parameter download). Only then is the plant
started; it begins stepping on the autopilot's next HEARTBEAT, and the autopilot's control loop starts
with the first HIL_SENSOR and ends after ``--duration D`` simulated (= wall, at speed factor 1)
seconds. The autopilot's ``summary.json`` ``loop_health`` (p50/p99/max lateness, overruns, stalls)
therefore covers exactly the control loop's life, all of it with the clients connected and no
interpreter start-up or connection handshake inside. That window does contain the vehicle's own
start (estimator alignment, arming, the climb to 5 m), identically in all three cases.

**CPU use** of each process is (user + system CPU seconds) / wall seconds between two stderr lines
stamped with ``time.monotonic()`` by reader threads the moment they arrive: the plant's ``controller
at …`` (logged on the first HEARTBEAT, i.e. when it starts stepping: the start of the loop) and the
autopilot's ``exit (…)`` (logged when the duration is reached, before it writes its logs). At each of
the two lines ``/proc/*/stat`` is read for every process on the host; a process is charged with its
descendants, reaped ones included (a client that forks helpers pays for them). 1.00 = one core
fully busy. This script's own CPU ("bench": pipe readers and the output sinks) is shown too, and so
is "others": the CPU every other process on the host used over the same window (reaped children
included), i.e. load this benchmark does not control, which competes for the same cores and must be
read next to the lateness. (The host total of ``/proc/stat`` is not used: it is sampled at the kernel
tick, and on a ``CONFIG_HZ=250`` kernel with tick accounting it misses much of the work of 250 Hz
loops woken in step with that tick; per-process times come from the scheduler's precise run time.)
"steal" is the exception, read from ``/proc/stat`` all the same (tick-sampled, so approximate): CPU
time this guest wanted while the hypervisor ran other guests, a contention no process here can see.

The links' configured outputs (``--gcs-remote``/``--api-remote``, by default 127.0.0.1:14550 and
:14540) are pointed at two UDP sockets this script holds and drains, so the run neither depends on nor
disturbs whatever else on the host listens at the PX4 default ports; the datagrams they receive per
second show that the streams ran. Tlogs are written as the autopilot does by default with ``--log-dir``.

**Old code against new** (``--against REF``): every case is run with this checkout's plant and autopilot
and with those of a temporary git worktree of revision ``REF`` (``benchlib.worktree``), alternately
(here, there, here …, ``--pairs N`` times, default 1), and the table shows the two side by side with the
ratio new/old of the p99 lateness, and the host steal of every run. The ground clients are the same for
both: this script's MAVSDK client and stand-in, and MAVProxy; only the plant and the autopilot have
their ``cwd`` and ``PYTHONPATH`` in ``REF``'s tree. The options given to the two programs are first
looked up in ``REF``'s ``--help``: a missing one stops the benchmark in one line. Before anything is
measured, each tree flies one short unmeasured lockstep flight (``benchlib.warm_up``): the plant's numba
kernels are compiled on first use and cached next to their sources, and a fresh worktree would otherwise
compile them inside its first measured window.

Children are run by ``sitl.supervisor``; ``benchlib.py`` has what this benchmark shares with
``bench_sitl.py`` and ``check_flights.py``.

Every child is started with ``sys.executable`` from the root of its tree, every wait is bounded (no
fixed sleeps for synchronisation), and every child is stopped (stdin closed, SIGTERM, SIGKILL) in
``finally``. The target is printed next to each figure: the 250 Hz loop's p99 lateness must stay at or
below 500 µs with telemetry load.
"""

from __future__ import annotations

import argparse
import asyncio
import collections
import contextlib
import importlib.util
import json
import os
import re
import selectors
import signal
import socket
import sys
import tempfile
import threading
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, cast

TOOLS = Path(__file__).resolve().parent
REPO = TOOLS.parent
sys.path[:0] = [str(REPO), str(TOOLS)]  # this checkout's packages; benchlib (also when loaded by path)

import benchlib  # noqa: E402 - after the path set-up
from benchlib import BenchError, Column, Tree, print_side_by_side, ratio, tree_legend  # noqa: E402

from autopilot import runtime  # noqa: E402
from sitl.supervisor import Child, ChildError, Mark, children, python_command  # noqa: E402

SCRIPT_PATH = Path(__file__).resolve()  # runs the clients
RATE_HZ = 250
STEP_US = 1_000_000 // RATE_HZ
TARGET_P99_US = 500.0  # tick lateness p99 of the 250 Hz loop in real time, with telemetry load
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
_CLK_TCK = os.sysconf("SC_CLK_TCK")
OTHERS_WARN_CORES = 0.25  # foreign CPU load in a window above which the figures are flagged
STEAL_WARN_CORES = 0.05  # hypervisor steal in a window above which the figures are flagged
CASES = ("none", "mavsdk", "mavsdk+mavproxy")
CASE_TITLES = {
    "no-links": "(0) --no-mavlink",
    "none": "(a) no client",
    "mavsdk": "(b) MAVSDK",
    "mavsdk+mavproxy": "(c) MAVSDK+MAVProxy",
}


# --- /proc ------------------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class ProcSample:
    """One process in ``/proc/<pid>/stat``: parent, start time, CPU seconds of its own and of its reaped
    children (user + system; the kernel derives them from the precise per-task run time)."""

    ppid: int
    start_ticks: int
    own_s: float
    reaped_s: float


ProcTable = dict[int, ProcSample]


def _proc_sample(pid: int) -> ProcSample | None:
    try:
        text = Path(f"/proc/{pid}/stat").read_text(encoding="ascii", errors="replace")
    except OSError:
        return None
    f = text.rpartition(")")[2].split()  # f[0] is field 3 (state); field n is f[n - 3]
    try:
        return ProcSample(
            ppid=int(f[1]),
            start_ticks=int(f[19]),
            own_s=(int(f[11]) + int(f[12])) / _CLK_TCK,  # utime, stime
            reaped_s=(int(f[13]) + int(f[14])) / _CLK_TCK,  # cutime, cstime
        )
    except (IndexError, ValueError):
        return None


def proc_table() -> ProcTable:
    """Every process on the host, now."""
    table: ProcTable = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            sample = _proc_sample(int(entry))
            if sample is not None:
                table[int(entry)] = sample
    return table


def _tree(table: ProcTable, root: int) -> set[int]:
    kids: dict[int, list[int]] = collections.defaultdict(list)
    for pid, sample in table.items():
        kids[sample.ppid].append(pid)
    out: set[int] = set()
    todo = [root] if root in table else []
    while todo:
        pid = todo.pop()
        out.add(pid)
        todo.extend(kids.get(pid, ()))
    return out


def cpu_delta_s(t0: ProcTable, t1: ProcTable, pids: set[int]) -> float:
    """CPU seconds ``pids`` (as found in ``t1``) used between the two tables, reaped children included.

    A process absent from ``t0`` (or a reused pid, told by its start time) counts from zero. One that
    ended in between is counted through its parent's reaped-children time, less what it had used by
    ``t0`` (exact when its parent reaped it; a reparented orphan may be missed or misattributed, which
    only concerns processes that are not ours). What is taken off a parent is capped at the growth of
    its reaped-children time: a parent that ignores SIGCHLD never collects its children's time, and
    without the cap their part before ``t0`` would be taken off twice, down to a negative figure.
    """

    def same(pid: int) -> bool:
        a, b = t0.get(pid), t1.get(pid)
        return a is not None and b is not None and a.start_ticks == b.start_ticks

    total = 0.0
    for pid in pids:
        now = t1.get(pid)
        if now is None:
            continue
        then = t0[pid] if same(pid) else None
        total += now.own_s + now.reaped_s - (then.own_s + then.reaped_s if then is not None else 0.0)
    ended: dict[int, float] = {}  # per parent: the part before t0 of its children that ended since
    for pid, then in t0.items():
        if not same(pid) and then.ppid in pids and same(then.ppid):
            ended[then.ppid] = ended.get(then.ppid, 0.0) + then.own_s + then.reaped_s
    for ppid, before_s in ended.items():
        reaped_growth_s = t1[ppid].reaped_s - t0[ppid].reaped_s
        total -= min(before_s, max(0.0, reaped_growth_s))  # ended in the window: only the part after t0
    return total


# --- one case ---------------------------------------------------------------------------------------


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


def _last_truth_alt(flight_csv: Path) -> float:
    try:
        lines = flight_csv.read_text(encoding="utf-8").splitlines()
        header = lines[0].split(",")
        return float(lines[-1].split(",")[header.index("truth_z_enu_m")])
    except (OSError, IndexError, ValueError):
        return float("nan")


def _read_json(path: Path, who: Child) -> dict[str, Any]:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise BenchError(f"{who.name}: no readable {path.name} ({exc})\n{who.tail()}") from exc
    if not isinstance(data, dict):
        raise BenchError(f"{who.name}: {path.name} is not a JSON object")
    return data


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
        sample = {"procs": proc_table(), "sinks": dict(sinks.counts), "steal": runtime.host_steal_s()}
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
            summary = _read_json(log_dir / "summary.json", autopilot)
            rates: dict[str, float] = {}
            if mavsdk is not None:
                rates = _mavsdk_rates(mavsdk)
            for kid in kids[1:]:
                if not kid.running:
                    raise BenchError(f"{kid.name} exited during the window\n{kid.tail()}")
            plant.terminate()
            if not plant.wait(STOP_TIMEOUT_S):
                raise BenchError(f"plant ignored SIGTERM for {STOP_TIMEOUT_S:g} s\n{plant.tail()}")
            plant_summary = _read_json(plant_json, plant)
    finally:
        sinks.close()

    wall_s = end.t_s - start.t_s
    s0, s1 = start.sampled, end.sampled
    t0, t1 = s0["procs"], s1["procs"]
    ours = {name: _tree(t1, pid) for name, pid in pids.items()} | {"bench": {os.getpid()}}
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
        final_alt_m=_last_truth_alt(log_dir / "flight.csv"),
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


# --- the clients (run as child processes of this script) --------------------------------------------


async def _mavsdk_client(api_port: int) -> int:
    """Connect to the API link, consume position and attitude streams, answer count requests on stdin.

    Each request line (a tag: ``start``, ``end``) is answered with ``counts <tag> {json}``: the
    monotonic time and the messages received so far per stream; EOF ends the client.
    """
    # imported here: only the client process loads MAVSDK's native library, never the bench
    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk  # noqa: PLC0415
    from mavsdk.asyncio.plugins.telemetry import TelemetryAsync  # noqa: PLC0415

    counts = {"position": 0, "attitude_euler": 0, "attitude_quaternion": 0}
    config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(config) as m:
        await m.add_any_connection(f"udpout://127.0.0.1:{api_port}")
        system = await m.first_autopilot(timeout_s=20)
        if system is None:
            print("mavsdk-client: no autopilot within 20 s", file=sys.stderr, flush=True)
            return 1
        telemetry = TelemetryAsync(system)

        async def consume(name: str, stream: Any) -> None:
            async for _ in stream:
                counts[name] += 1

        tasks = [
            asyncio.create_task(consume("position", telemetry.subscribe_position())),
            asyncio.create_task(consume("attitude_euler", telemetry.subscribe_attitude_euler())),
            asyncio.create_task(consume("attitude_quaternion", telemetry.subscribe_attitude_quaternion())),
        ]
        print("mavsdk-client connected", flush=True)
        loop = asyncio.get_running_loop()
        reader = asyncio.StreamReader()
        await loop.connect_read_pipe(lambda: asyncio.StreamReaderProtocol(reader), sys.stdin)
        while request := await reader.readline():  # one reply per request line
            tag = request.decode(errors="replace").strip()
            print(f"counts {tag} " + json.dumps({"t": time.monotonic(), **counts}), flush=True)
        for task in tasks:
            task.cancel()
        await asyncio.gather(*tasks, return_exceptions=True)
    return 0


def _gcs_client(gcs_port: int) -> int:
    """The MAVProxy stand-in: pymavlink udpout client, 1 Hz GCS heartbeat, reads everything."""
    from pymavlink import mavutil  # noqa: PLC0415 - only the stand-in client process needs it

    conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{gcs_port}", source_system=255)
    done = threading.Event()

    def wait_eof() -> None:
        sys.stdin.read()
        done.set()

    threading.Thread(target=wait_eof, daemon=True).start()
    detected, next_hb = False, 0.0
    while not done.is_set():
        now = time.monotonic()
        if now >= next_hb:
            conn.mav.heartbeat_send(
                mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0
            )
            next_hb = now + 1.0
        msg = conn.recv_match(blocking=True, timeout=0.2)
        if msg is not None and not detected and msg.get_type() == "HEARTBEAT":
            print(f"Detected vehicle {msg.get_srcSystem()}:{msg.get_srcComponent()}", flush=True)
            detected = True
    return 0


# --- report -----------------------------------------------------------------------------------------


def _verdict(p99: float) -> str:
    ok = "meets" if p99 <= TARGET_P99_US else "MISSES"
    return f"p99 ≤ {TARGET_P99_US:g} µs, ratio {p99 / TARGET_P99_US:.2f}  {ok}"


def _cpu_cell(r: CaseResult, name: str) -> str:
    return f"{r.cpu[name]:.2f}" if name in r.cpu else "-"


def print_report(results: Sequence[CaseResult], duration_s: float) -> None:
    """The table, one row per case, target next to the p99 figure."""
    print()
    print(
        f"real time: plant speed factor 1, autopilot wall clock {RATE_HZ} Hz, hover at 5 m, all default "
        f"streams on both links; window = the control loop's life ({duration_s:g} s), clients connected first"
    )
    print(
        f"{'case':21s} {'ticks':>6s} {'p50 µs':>7s} {'p99 µs':>7s} {'max µs':>8s} {'overruns':>8s} "
        f"{'stalls':>6s} {'CPU ap':>6s} {'plant':>6s} {'mavsdk':>6s} {'mavproxy':>8s} {'bench':>6s} "
        f"{'others':>6s} {'steal':>6s} {'alt m':>6s}  target"
    )
    for r in results:
        h = r.loop_health
        print(
            f"{CASE_TITLES[r.case]:21s} {h['ticks']:6d} {h['late_p50_us']:7.0f} {h['late_p99_us']:7.0f} "
            f"{h['late_max_us']:8.0f} {h['overruns']:8d} {h['stalls']:6d} "
            f"{_cpu_cell(r, 'autopilot'):>6s} {_cpu_cell(r, 'plant'):>6s} {_cpu_cell(r, 'mavsdk'):>6s} "
            f"{_cpu_cell(r, 'mavproxy'):>8s} {_cpu_cell(r, 'bench'):>6s} {_cpu_cell(r, 'others'):>6s} "
            f"{_cpu_cell(r, 'steal'):>6s} {r.final_alt_m:6.2f}  "
            f"{_verdict(h['late_p99_us'])}"
        )
    print()
    print("telemetry in the window (datagrams/s at the links' configured outputs; messages/s at MAVSDK):")
    for r in results:
        sinks = ", ".join(f"{k} output {v:.1f}/s" for k, v in r.sink_datagrams_per_s.items())
        line = f"  {CASE_TITLES[r.case]:21s} {sinks}"
        if r.mavsdk_rates_hz:
            line += "; MAVSDK " + ", ".join(f"{k} {v:.1f}/s" for k, v in r.mavsdk_rates_hz.items())
        if r.mavproxy != "-":
            line += f"; GCS client: {r.mavproxy}"
            if r.mavproxy == "MAVProxy":
                line += " (parameters downloaded before the window)" if r.mavproxy_params else ""
        print(line)
    if any(r.mavproxy == "pymavlink stand-in" for r in results):
        print(
            "NOTE: MAVProxy is not importable here; case (c) used a pymavlink udpout stand-in "
            "(1 Hz GCS heartbeat, reads everything) in its place"
        )
    print(
        "CPU = (user + sys CPU s) / wall s from the plant's first step to the autopilot's exit line, "
        "each process with its descendants; 1.00 = one core"
    )
    print(
        f"others = CPU of every other process on the host ({os.cpu_count()} cores, /proc/*/stat) over the "
        "same window: load this benchmark does not control"
    )
    print(
        "steal = CPU the hypervisor gave to other guests while this one wanted to run (/proc/stat), in cores"
    )
    print(
        "lateness = the autopilot's loop_health over its whole control loop, which starts only after the "
        "clients are connected"
    )
    busy = [
        CASE_TITLES[r.case]
        for r in results
        if r.cpu.get("others", 0.0) > OTHERS_WARN_CORES or r.cpu.get("steal", 0.0) > STEAL_WARN_CORES
    ]
    if busy:
        print(
            f"WARNING: other processes used more than {OTHERS_WARN_CORES:g} core, or the host stole more "
            f"than {STEAL_WARN_CORES:g}, during {', '.join(busy)}: "
            "the lateness there measures host contention as much as the autopilot; re-run on a quiet host"
        )
    print(f"load average at the end: {os.getloadavg()[0]:.2f}")


def report_json(results: Sequence[CaseResult]) -> dict[str, Any]:
    """The JSON of one tree: every case, with its target."""
    return {
        "rate_hz": RATE_HZ,
        "target_p99_us": TARGET_P99_US,
        "cases": {
            r.case: asdict(r)
            | {
                "ratio": r.loop_health["late_p99_us"] / TARGET_P99_US,
                "meets_target": r.loop_health["late_p99_us"] <= TARGET_P99_US,
            }
            for r in results
        },
    }


# --- two trees --------------------------------------------------------------------------------------

Pairs = dict[str, list[CaseResult]]  # "new"/"old" → one result per pair


def _late(key: str) -> Any:
    return lambda r: float(r.loop_health[key])


def _cpu(name: str) -> Any:
    return lambda r: r.cpu.get(name, float("nan"))


def print_comparison(tree_list: Sequence[Tree], by_case: dict[str, Pairs], duration_s: float) -> None:
    """Two trees measured alternately: per case and pair, new beside old and their p99 ratio."""
    print()
    print(tree_legend(tree_list))
    print(
        f"real time: plant speed factor 1, autopilot wall clock {RATE_HZ} Hz, hover at 5 m, all default "
        f"streams on both links; window = the control loop's life ({duration_s:g} s)"
    )
    print_side_by_side(
        21,
        [(CASE_TITLES[case], pairs) for case, pairs in by_case.items()],
        Column("p99 µs", 6, ".0f", _late("late_p99_us")),
        [
            Column("p50 µs", 5, ".0f", _late("late_p50_us")),
            Column("max µs", 6, ".0f", _late("late_max_us")),
            Column("CPU ap", 5, ".2f", _cpu("autopilot")),
            Column("others", 5, ".2f", _cpu("others")),
            Column("steal", 5, ".2f", _cpu("steal")),
        ],
    )
    print(f"new/old < 1: the new tree's loop is less late; target p99 ≤ {TARGET_P99_US:g} µs")
    print(
        "CPU = (user + sys CPU s) / wall s from the plant's first step to the autopilot's exit line; "
        "others = every other process on the host; steal = hypervisor steal (/proc/stat); in cores"
    )
    print(f"load average at the end: {os.getloadavg()[0]:.2f}")


def comparison_json(tree_list: Sequence[Tree], by_case: dict[str, Pairs]) -> dict[str, Any]:
    """The JSON of two trees: every case of every pair, with the p99 ratio new/old."""
    return {
        "rate_hz": RATE_HZ,
        "target_p99_us": TARGET_P99_US,
        "trees": {t.label: {"desc": t.desc, "path": str(t.path)} for t in tree_list},
        "cases": {
            case: {
                "pairs": [
                    {
                        "new": asdict(n),
                        "old": asdict(o),
                        "ratio_p99": ratio(n.loop_health["late_p99_us"], o.loop_health["late_p99_us"]),
                    }
                    for n, o in zip(pairs["new"], pairs["old"], strict=True)
                ]
            }
            for case, pairs in by_case.items()
        },
    }


def _check_against(tree: Tree, frame: str, work: Path) -> None:
    """Fail at once, in one line, if a program of ``tree`` lacks an option the cases give it."""
    sinks = {"gcs": 9, "api": 9}
    cmds = [autopilot_command(case, frame, 9, 1.0, work, sinks) for case in ("no-links", "none")]
    benchlib.check_options(tree, [*cmds, plant_command(frame, 9, 1.0, work / "plant.json")])


def main(argv: list[str] | None = None) -> int:
    """Run the three cases, print the table, optionally write JSON."""
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("--seconds", type=float, default=20.0, help="wall s of each measured window (default 20)")
    ap.add_argument("--frame", choices=["x", "+"], default="x")
    ap.add_argument("--json", type=Path, help="also write the figures to this JSON file")
    ap.add_argument(
        "--baseline",
        action="store_true",
        help="first a reference run without ground links (--no-mavlink): the loop without telemetry",
    )
    ap.add_argument("--against", metavar="REF", help="also run git revision REF, alternately, side by side")
    ap.add_argument("--pairs", type=int, default=1, help="with --against: new/old pairs per case (default 1)")
    ap.add_argument("--mavsdk-client", type=int, metavar="API_PORT", help=argparse.SUPPRESS)
    ap.add_argument("--gcs-client", type=int, metavar="GCS_PORT", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.mavsdk_client is not None:
        return asyncio.run(_mavsdk_client(args.mavsdk_client))
    if args.gcs_client is not None:
        return _gcs_client(args.gcs_client)
    if not args.seconds > 0:
        ap.error("--seconds must be > 0")
    if args.pairs < 1 or (args.pairs != 1 and args.against is None):
        ap.error("--pairs N needs --against and N >= 1")
    signal.signal(signal.SIGTERM, benchlib.on_sigterm)
    duration_s = float(args.seconds)
    version = sys.version.split()[0]
    print(
        f"telemetry benchmark, frame {args.frame}, python {version}, {os.cpu_count()} CPUs, "
        f"load {os.getloadavg()[0]:.2f}, GCS client: "
        f"{'MAVProxy' if mavproxy_available() else 'pymavlink stand-in (MAVProxy not importable)'}",
        flush=True,
    )
    by_case: dict[str, dict[str, list[CaseResult]]] = {}
    try:
        with (
            tempfile.TemporaryDirectory(prefix="bench_telemetry-") as tmp,
            benchlib.trees(args.against, Path(tmp)) as trees,
        ):
            work = Path(tmp)
            if len(trees) > 1:
                _check_against(trees[1], args.frame, work / "check")
                print(benchlib.tree_legend(trees), flush=True)
            for tree in trees:
                benchlib.warm_up(tree)
            for case in ("no-links", *CASES) if args.baseline else CASES:
                by_case[case] = {t.label: [] for t in trees}
                for k in range(args.pairs):
                    for tree in trees:  # here, there, here …
                        log_dir = work / tree.label / f"{case}-{k}"
                        by_case[case][tree.label].append(
                            run_case(tree, case, args.frame, duration_s, log_dir)
                        )
                print(f"  {CASE_TITLES[case]} done", flush=True)
    except (BenchError, ChildError) as exc:
        print(f"bench_telemetry: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("bench_telemetry: interrupted (children stopped)", file=sys.stderr)
        return 130
    meta = {"python": version, "cpus": os.cpu_count(), "frame": args.frame}
    if len(trees) > 1:
        print_comparison(trees, by_case, duration_s)
        data = comparison_json(trees, by_case)
    else:
        results = [pairs["new"][0] for pairs in by_case.values()]
        print_report(results, duration_s)
        data = report_json(results)
    if args.json is not None:
        args.json.write_text(json.dumps(meta | data, indent=2) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
