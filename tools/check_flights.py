"""Do two checkouts fly the same? A fixed set of lockstep SITL flights, compared bit for bit.

Run: ``python tools/check_flights.py [--against REF] [--only NAME,...] [--json FILE] [--keep DIR]``

Each flight runs the real plant (``python -m sitl.cli plant``) and autopilot (``python -m
autopilot.cli``) in lockstep, with sensor noise from a fixed seed, and yields the SHA-256 of the
plant's ground-truth log (``truth.csv``) and of the autopilot's flight log (``flight.csv``: its
estimate, the paired truth and its setpoints), plus the answers it gave to the commands it got. With
``--against REF`` the same flights also run in a temporary worktree of git revision ``REF`` (its
processes are started from there, so they import that checkout's code; this script, the flights and
the interpreter are the same for both) and the table says, per flight, whether the two agree. Exit
status 0 when every flight agrees (or no ``--against``), 1 when one differs, 2 on a failed run.

The set covers both airframes, both attitude laws (``ATT_LAW`` 0 and 1), a few seeds, the 500 Hz
loop and the ground-truth mode, flown two ways:

* ``script`` — the autopilot's ``--script`` (offboard position setpoints: climb, moves, yaw turns);
* ``modes`` — MAVLink commands on the API link at fixed simulated times: arm, NAV_TAKEOFF,
  DO_CHANGE_SPEED, DO_REPOSITION, a mission upload and AUTO.MISSION, RTL to the landing.

**Commands at exact simulated times.** A ground client runs on wall time, so a command reaching a
lockstep vehicle lands at an arbitrary simulated time. Here this script sits between plant and
autopilot on the simulator link (the autopilot's ``--sim`` points at it; it forwards both ways). When
the plant's next ``HIL_SENSOR`` is at or past a command's time, that datagram (and what follows it) is
held back; the command goes to the API link and the script waits for its answer (COMMAND_ACK, the
mission handshake's MISSION_ACK). The autopilot, waiting for the held sample, handles the command
between the same two control periods in every run. Only then is the sample released.
"""

from __future__ import annotations

import argparse
import contextlib
import hashlib
import json
import math
import selectors
import shutil
import socket
import sys
import tempfile
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import common as m2

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from benchlib import BenchError, worktree  # noqa: E402 - after the path set-up

from autopilot.geodesy import LocalFrame  # noqa: E402
from sitl.supervisor import Child, ChildError, children, python_command  # noqa: E402

HOME = (47.397742, 8.545594, 488.0)  # the plant's default home (sitl.sensors.DEFAULT_HOME)
REPLY_TIMEOUT_S = 10.0
RUN_TIMEOUT_S = 600.0
_HIL_SENSOR = m2.MAVLINK_MSG_ID_HIL_SENSOR


@dataclass(frozen=True, slots=True)
class Action:
    """Something sent to the vehicle at simulated time ``t_s``: a COMMAND_LONG or a mission upload."""

    t_s: float
    command: int = 0
    params: tuple[float, ...] = (0.0,) * 7
    mission: tuple[tuple[float, float, float, float], ...] = ()  # (east, north, up, hold) per waypoint


@dataclass(frozen=True, slots=True)
class Flight:
    """One flight of the fixed set."""

    name: str
    frame: str
    seed: int
    duration_s: float
    att_law: int = 0
    script: str = ""
    actions: tuple[Action, ...] = ()
    autopilot_args: tuple[str, ...] = ()
    plant_args: tuple[str, ...] = ()


def _geodetic(east_m: float, north_m: float) -> tuple[float, float]:
    lat, lon, _ = LocalFrame(*HOME).enu_to_geodetic(east_m, north_m, 0.0)
    return lat, lon


def _modes_actions() -> tuple[Action, ...]:
    nan = math.nan
    lat, lon = _geodetic(15.0, 10.0)
    custom = float(m2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED)
    return (
        Action(5.0, m2.MAV_CMD_COMPONENT_ARM_DISARM, (1.0, 0, 0, 0, 0, 0, 0)),
        Action(5.2, m2.MAV_CMD_NAV_TAKEOFF, (nan, 0, 0, nan, nan, nan, nan)),
        Action(18.0, m2.MAV_CMD_DO_CHANGE_SPEED, (1.0, 3.0, -1.0, 0, 0, 0, 0)),
        Action(18.1, m2.MAV_CMD_DO_REPOSITION, (-1.0, 1.0, 0, nan, lat, lon, nan)),
        Action(32.0, mission=((0.0, 20.0, 10.0, 0.0), (20.0, 20.0, 12.0, 2.0), (20.0, 0.0, 9.0, 0.0))),
        Action(32.5, m2.MAV_CMD_DO_SET_MODE, (custom, 4.0, 4.0, 0, 0, 0, 0)),  # PX4 AUTO.MISSION
        Action(75.0, m2.MAV_CMD_NAV_RETURN_TO_LAUNCH),
    )


SCRIPT = "0:0,0,8;12:12,0,8;22:12,10,11,180;32:0,0,8,-90"


def flights() -> list[Flight]:
    """The fixed set (names are stable: they key the comparison)."""
    out: list[Flight] = []
    for frame in ("x", "+"):
        for law in (0, 1):
            tag = f"{'x' if frame == 'x' else 'plus'}-law{law}"
            out.append(Flight(f"script-{tag}", frame, 1 + law, 42.0, law, script=SCRIPT))
            out.append(Flight(f"modes-{tag}", frame, 3 + law, 130.0, law, actions=_modes_actions()))
    # 500 Hz in lockstep: the plant steps at the loop's period
    rate = ("--rate", "500")
    step = ("--step-us", "2000")
    out.append(Flight("script-x-500hz", "x", 5, 30.0, script=SCRIPT, autopilot_args=rate, plant_args=step))
    out.append(
        Flight(
            "modes-x-truth", "x", 6, 130.0, 0, actions=_modes_actions(), autopilot_args=("--ground-truth",)
        )
    )
    return out


# --- the simulator-link proxy ---------------------------------------------------------------------


def _udp() -> socket.socket:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.setblocking(False)
    return sock


@dataclass
class Proxy:
    """Forwards the simulator link both ways and holds plant datagrams back while a command is handled."""

    plant_addr: tuple[str, int]
    sim: socket.socket = field(default_factory=_udp)  # the autopilot's "simulator"
    ctrl: socket.socket = field(default_factory=_udp)  # the plant's "controller"
    gcs: socket.socket = field(default_factory=_udp)  # a ground client on the API link
    autopilot_sim_addr: tuple[str, int] | None = None
    api_addr: tuple[str, int] | None = None
    due_us: int | None = None  # hold the first sensor datagram at or after this time
    held: deque[bytes] = field(default_factory=deque)
    inbox: list[Any] = field(default_factory=list)  # messages received on the API link
    last_sensor_us: int = -1

    def __post_init__(self) -> None:
        self._sel = selectors.DefaultSelector()
        for sock in (self.sim, self.ctrl, self.gcs):
            self._sel.register(sock, selectors.EVENT_READ)
        self._plant_parser = m2.MAVLink(None)
        self._gcs_parser = m2.MAVLink(None)
        self._plant_parser.robust_parsing = True
        self._gcs_parser.robust_parsing = True
        self.mav = m2.MAVLink(None, srcSystem=255, srcComponent=190)

    @property
    def holding(self) -> bool:
        """A plant datagram is held back."""
        return bool(self.held)

    def pump(self, until: Callable[[], bool], timeout_s: float, what: str) -> None:
        """Forward and collect until ``until()`` holds; raises TimeoutError after ``timeout_s``."""
        deadline = time.monotonic() + timeout_s
        while not until():
            if time.monotonic() > deadline:
                raise TimeoutError(f"proxy: {what} within {timeout_s:g} s")
            for key, _ in self._sel.select(0.05):
                sock = key.fileobj
                assert isinstance(sock, socket.socket)
                while True:
                    try:
                        data, addr = sock.recvfrom(65536)
                    except BlockingIOError:
                        break
                    self._on(sock, data, addr)

    def _on(self, sock: socket.socket, data: bytes, addr: tuple[str, int]) -> None:
        if sock is self.sim:
            self.autopilot_sim_addr = addr
            self.ctrl.sendto(data, self.plant_addr)
        elif sock is self.ctrl:
            if not self.held and self.due_us is not None:
                t_us = self._sensor_time(data)
                if t_us is not None and t_us >= self.due_us:
                    self.due_us = None
                    self.held.append(data)
                    return
            if self.held:
                self.held.append(data)
            elif self.autopilot_sim_addr is not None:
                self.sim.sendto(data, self.autopilot_sim_addr)
        else:
            for msg in self._gcs_parser.parse_buffer(data) or []:
                self.inbox.append(msg)

    def _sensor_time(self, data: bytes) -> int | None:
        for msg in self._plant_parser.parse_buffer(data) or []:
            if msg.get_msgId() == _HIL_SENSOR:
                self.last_sensor_us = int(msg.time_usec)
                return self.last_sensor_us
        return None

    def release(self) -> None:
        """Forward what was held back, in order."""
        assert self.autopilot_sim_addr is not None
        while self.held:
            self.sim.sendto(self.held.popleft(), self.autopilot_sim_addr)

    def send(self, msg: Any) -> None:
        """A message to the API link."""
        assert self.api_addr is not None
        self.gcs.sendto(msg.pack(self.mav), self.api_addr)

    def reply(self, match: Callable[[Any], bool], what: str) -> Any:
        """The first message after now on the API link that ``match`` accepts."""
        start = len(self.inbox)
        found: list[Any] = []

        def seen() -> bool:
            found.extend(m for m in self.inbox[start:] if match(m))
            del self.inbox[start:]
            return bool(found)

        self.pump(seen, REPLY_TIMEOUT_S, f"no {what}")
        return found[0]

    def close(self) -> None:
        """Close the sockets."""
        self._sel.close()
        for sock in (self.sim, self.ctrl, self.gcs):
            sock.close()


def _port(sock: socket.socket) -> int:
    return int(sock.getsockname()[1])


def _do(proxy: Proxy, action: Action) -> str:
    """Send ``action`` and wait for the vehicle's answer; returns it as text."""
    if action.mission:
        return _upload(proxy, action.mission)
    proxy.send(proxy.mav.command_long_encode(1, 1, action.command, 0, *action.params))
    ack = proxy.reply(
        lambda m: m.get_type() == "COMMAND_ACK" and m.command == action.command, f"ack of {action.command}"
    )
    return f"command {action.command}: result {ack.result}"


def _upload(proxy: Proxy, waypoints: tuple[tuple[float, float, float, float], ...]) -> str:
    mav = proxy.mav
    proxy.send(mav.mission_count_encode(1, 1, len(waypoints), m2.MAV_MISSION_TYPE_MISSION))
    while True:
        msg = proxy.reply(
            lambda m: m.get_type() in ("MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"),
            "mission reply",
        )
        if msg.get_type() == "MISSION_ACK":
            return f"mission upload: result {msg.type}"
        east, north, up, hold = waypoints[msg.seq]
        lat, lon = _geodetic(east, north)
        proxy.send(
            mav.mission_item_int_encode(
                1,
                1,
                msg.seq,
                m2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                m2.MAV_CMD_NAV_WAYPOINT,
                0,
                1,
                hold,
                1.0,
                0.0,
                math.nan,
                round(lat * 1e7),
                round(lon * 1e7),
                up,
                m2.MAV_MISSION_TYPE_MISSION,
            )
        )


# --- one flight -------------------------------------------------------------------------------------


def _sha(path: Path, until_us: int | None = None) -> str:
    """SHA-256 of a CSV log, of its rows up to ``until_us`` (first column) if given: the plant runs on
    for a moment of wall time after the autopilot has finished, so its log's tail is not the flight's."""
    if not path.exists():
        return "missing"
    lines = path.read_text(encoding="utf-8").splitlines()
    if until_us is not None:
        lines = lines[:1] + [ln for ln in lines[1:] if int(ln.split(",", 1)[0]) <= until_us]
    return hashlib.sha256("\n".join(lines).encode()).hexdigest()


def fly(flight: Flight, tree: Path, out_dir: Path) -> dict[str, Any]:
    """Fly ``flight`` with the programs of checkout ``tree``; the digests and answers."""
    out_dir.mkdir(parents=True, exist_ok=True)
    params = out_dir / "params.toml"
    params.write_text(f"ATT_LAW = {flight.att_law}\nCOM_DISARM_PRFLT = 60.0\n", encoding="utf-8")
    answers: list[str] = []
    t0 = time.monotonic()
    with children() as kids:
        plant_cmd = python_command(
            "sitl.cli", "plant", "--frame", flight.frame, "--port", "0", "--seed", str(flight.seed),
            "--duration", str(flight.duration_s + 5.0), "--truth-log", str(out_dir / "truth.csv"),
            *flight.plant_args,
        )  # fmt: skip
        plant = Child("plant", plant_cmd, cwd=tree)
        kids.append(plant)
        _, line = plant.wait_line(r"^plant listening on 127\.0\.0\.1:\d+$", 60.0, stream="out")
        proxy = Proxy(("127.0.0.1", int(line.rsplit(":", 1)[1])))
        try:
            ap_cmd = python_command(
                "autopilot.cli", "--frame", flight.frame, "--sim", f"127.0.0.1:{_port(proxy.sim)}",
                "--duration", str(flight.duration_s), "--log-dir", str(out_dir), "--params", str(params),
                "--gcs-port", "0", "--api-port", "0", "--gcs-remote", f"127.0.0.1:{_port(proxy.gcs)}",
                "--api-remote", f"127.0.0.1:{_port(proxy.gcs)}", "--no-tlog",
                *(("--script", flight.script) if flight.script else ()), *flight.autopilot_args,
            )  # fmt: skip
            autopilot = Child("autopilot", ap_cmd, cwd=tree)
            kids.append(autopilot)
            _, api = autopilot.wait_line(r"api link on 127\.0\.0\.1:\d+", 60.0)
            proxy.api_addr = ("127.0.0.1", int(api.split("127.0.0.1:")[1].split(",")[0].split()[0]))
            for action in flight.actions:
                proxy.due_us = round(action.t_s * 1e6)
                proxy.pump(lambda: proxy.holding, RUN_TIMEOUT_S, f"no sample at {action.t_s} s")
                answers.append(f"{proxy.last_sensor_us}: {_do(proxy, action)}")
                proxy.release()
            proxy.pump(lambda: not autopilot.running, RUN_TIMEOUT_S, "autopilot did not finish")
            code = autopilot.exit_code(10.0)
            if code != 0:
                raise ChildError(f"autopilot exit status {code}\n{autopilot.tail()}")
            texts = [m.text for m in proxy.inbox if m.get_type() == "STATUSTEXT"]
        finally:
            proxy.close()
        plant.terminate()
        plant.exit_code(10.0)
    return {
        "truth_sha256": _sha(out_dir / "truth.csv", round(flight.duration_s * 1e6)),
        # its last row's truth may arrive after the autopilot has stopped listening
        "flight_sha256": _sha(out_dir / "flight.csv", round(flight.duration_s * 1e6) - 1),
        "answers": answers,
        "statustexts": texts,
        "wall_s": round(time.monotonic() - t0, 1),
    }


def _same(a: dict[str, Any], b: dict[str, Any]) -> bool:
    keys = ("truth_sha256", "flight_sha256", "answers", "statustexts")
    return all(a[k] == b[k] for k in keys)


def main(argv: list[str] | None = None) -> int:
    """Fly the set here (and in ``--against``); print the table."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--against", help="git revision to compare with")
    ap.add_argument("--only", help="comma-separated flight names")
    ap.add_argument("--json", type=Path, help="write the results here")
    ap.add_argument("--keep", type=Path, help="keep the flight logs in this folder")
    args = ap.parse_args(argv)
    chosen = flights()
    if args.only:
        names = set(args.only.split(","))
        chosen = [f for f in chosen if f.name in names]
        if not chosen:
            print(f"check_flights: no flight named {args.only}", file=sys.stderr)
            return 2
    work = Path(tempfile.mkdtemp(prefix="check-flights-")) if args.keep is None else args.keep
    results: dict[str, dict[str, Any]] = {}
    differ = 0
    try:
        with contextlib.ExitStack() as stack:
            trees = {"here": REPO}
            if args.against:
                trees["against"] = stack.enter_context(worktree(args.against, work))
            print(
                f"{'flight':18s} {'truth sha256 (here)':20s} {'wall s':>7s}  "
                + ("agrees" if args.against else "")
            )
            for flight in chosen:
                row: dict[str, Any] = {}
                for label, tree in trees.items():
                    row[label] = fly(flight, tree, work / "logs" / label / flight.name)
                results[flight.name] = row
                verdict = ""
                if "against" in row:
                    ok = _same(row["here"], row["against"])
                    differ += not ok
                    verdict = "yes" if ok else "NO"
                here = row["here"]
                print(
                    f"{flight.name:18s} {here['truth_sha256'][:16]:20s} {here['wall_s']:7.1f}  {verdict}",
                    flush=True,
                )
    except (BenchError, ChildError, TimeoutError) as exc:
        print(f"check_flights: run failed: {exc}", file=sys.stderr)
        return 2
    finally:
        if args.keep is None:
            shutil.rmtree(work, ignore_errors=True)
    if args.json:
        args.json.write_text(json.dumps(results, indent=2) + "\n", encoding="utf-8")
    if args.against:
        print(f"{len(chosen) - differ} of {len(chosen)} flights agree with {args.against}")
    return 1 if differ else 0


if __name__ == "__main__":
    sys.exit(main())
