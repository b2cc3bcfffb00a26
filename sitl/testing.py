"""One SITL vehicle for a test: the plant and the autopilot on free ports, and the flight as it happens.

:func:`start_vehicle` starts the two real processes (lockstep by default) with every socket on
127.0.0.1 and ephemeral ports, so any number of tests run side by side (pytest-xdist) without clashing
and without reaching a ground station the user has open. It hands back a :class:`SitlVehicle`:

* ``mavsdk_url``: ``udpout://127.0.0.1:PORT`` of the vehicle's API link (MAVSDK starts the link and the
  vehicle answers the address it hears from, as on PX4's 14580+N);
* :meth:`SitlVehicle.mavlink`: a pymavlink connection to the ground-station link;
* :attr:`SitlVehicle.truth`: the plant's ground truth as it flies (a copy of each step's
  HIL_STATE_QUATERNION, ``sitl plant --truth-out``), with the local ENU position about the home;
* :meth:`SitlVehicle.wait_until`: wait for a condition with a timeout in *simulated* seconds.

The pytest fixture around it is :mod:`sitl.pytest_plugin`. Nothing here sleeps for a fixed time: every
wait is for a line, a sample or an exit, with a timeout.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import os
import socket
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from autopilot.geodesy import LocalFrame
from autopilot.home import Lla, format_home
from autopilot.mavlink.codec import MavlinkCodec
from autopilot.mavlink.hil import HIL_STATE_QUATERNION, HilDecodeError, hil_state_quaternion_truth
from autopilot.messages import GroundTruth
from sitl.sensors import DEFAULT_HOME
from sitl.supervisor import Child, ChildError

START_TIMEOUT_S = 60.0
"""Wall seconds each process gets to come up (interpreter, imports, numba's cached kernels)."""

TRUTH_HISTORY = 250 * 600
"""Ground-truth samples kept (ten minutes at 250 Hz); older ones are forgotten."""

# A client on the wall clock (MAVSDK, pymavlink, a test) commanding a lockstep vehicle that runs 15-30x
# faster: PX4's 10 s preflight auto-disarm and 1 s offboard-loss timeout would be a fraction of a
# second of the client's time, so lockstep vehicles start with these (the test's own params win).
LOCKSTEP_CLIENT_PARAMS: Mapping[str, float] = {"COM_DISARM_PRFLT": 60.0, "COM_OF_LOSS_T": 10.0}


_GCS_HEARTBEAT = MavlinkCodec(255, 190).mav.heartbeat_encode(6, 8, 0, 0, 0)  # MAV_TYPE_GCS, AUTOPILOT_INVALID


@dataclass(frozen=True, slots=True)
class VehicleSpec:
    """What to fly.

    Attributes:
        frame: built-in airframe, ``"x"`` or ``"+"``.
        vehicle: a vehicle TOML file instead (None: the built-in ``frame``).
        home: ``(lat [deg], lon [deg], alt [m AMSL])`` of the plant's origin and the autopilot's
            (None: PX4's Zurich home).
        params: autopilot parameter values (names of :mod:`autopilot.param_table`).
        seed: seed of every noise stream (bit-for-bit reproducible flights).
        speed_factor: 0 = lockstep as fast as it goes; F > 0 = paced to F x real time.
        faults: the plant's failures, ``KIND@T`` as ``sitl plant --fault`` takes them.
        noise: sensor noise on (False: ideal sensors).
        noise_scale: multiplies every sensor-noise sigma (``sitl plant --noise-scale``).
        wind_enu_m_s: a steady wind [m/s, ENU] (``sitl plant --wind``; None: still air).
        gust_m_s: 1-sigma gusts about it [m/s] (``sitl plant --gust``; 0: none).
        cpu: pin both processes to this CPU (``--cpu``; None: wherever the OS runs them). A lockstep
            pair alternates, so one CPU serves both and leaves the others to the test's clients.
        script: the autopilot's setpoint script (None: it waits for commands).
        trajectory: a reference trajectory for the autopilot to fly instead, ``autopilot --trajectory``'s
            ``KIND[:NAME=VALUE,...]`` (:mod:`autopilot.trajectories`).
        plant_args, autopilot_args: further command-line options of ``sitl plant`` and ``autopilot``
            for what has no field here (``--secure-link gcs``, ``--signing-key FILE`` …).
    """

    frame: str = "x"
    vehicle: Path | None = None
    home: Lla | None = None
    params: Mapping[str, float] = field(default_factory=dict)
    seed: int = 0
    speed_factor: float = 0.0
    faults: tuple[str, ...] = ()
    noise: bool = True
    noise_scale: float = 1.0
    wind_enu_m_s: tuple[float, float, float] | None = None
    gust_m_s: float = 0.0
    cpu: int | None = None
    script: str | None = None
    trajectory: str | None = None
    plant_args: tuple[str, ...] = ()
    autopilot_args: tuple[str, ...] = ()


class SitlVehicle:
    """A running plant + autopilot pair and what a test reads from it (see the module docstring)."""

    def __init__(
        self,
        spec: VehicleSpec,
        log_dir: Path,
        processes: tuple[Child, Child],
        ports: tuple[int, int],
        sockets: tuple[socket.socket, socket.socket],
    ) -> None:
        """``processes``: (plant, autopilot); ``ports``: (GCS link, API link) on 127.0.0.1;
        ``sockets``: (where the plant sends its truth, where the telemetry goes unread)."""
        plant, autopilot = processes
        gcs_port, api_port = ports
        truth_sock, sink = sockets
        self.spec = spec
        self.log_dir = log_dir
        self.plant = plant
        self.autopilot = autopilot
        default = (DEFAULT_HOME.lat_deg, DEFAULT_HOME.lon_deg, DEFAULT_HOME.alt_amsl_m)
        self.home: Lla = spec.home if spec.home is not None else default
        self.gcs_address = ("127.0.0.1", gcs_port)
        self.api_address = ("127.0.0.1", api_port)
        self.mavsdk_url = f"udpout://127.0.0.1:{api_port}"
        self.api_port = api_port
        """The autopilot's API (offboard) link port on 127.0.0.1, where MAVSDK connects."""
        self.gcs_port = gcs_port
        """The autopilot's ground-station link port on 127.0.0.1."""
        self._frame = LocalFrame(*self.home)
        self._truth_sock, self._sink = truth_sock, sink
        self._history: deque[GroundTruth] = deque(maxlen=TRUTH_HISTORY)
        self._samples = 0
        self._changed = threading.Condition()
        self._stopping = False
        self._mavlink: Any = None
        self._reader = threading.Thread(target=self._read_truth, name="sitl-truth", daemon=True)
        self._reader.start()

    # --- the flight as it happens ------------------------------------------------------------------

    @property
    def truth(self) -> GroundTruth | None:
        """The latest ground-truth sample (``pos_enu_m`` about :attr:`home`), None before the first."""
        with self._changed:
            return self._history[-1] if self._history else None

    @property
    def truth_history(self) -> list[GroundTruth]:
        """The ground-truth samples so far (the last :data:`TRUTH_HISTORY`), oldest first."""
        with self._changed:
            return list(self._history)

    @property
    def sim_time_s(self) -> float:
        """Simulated time of the latest ground-truth sample [s] (0 before the first)."""
        latest = self.truth
        return 0.0 if latest is None else latest.timestamp_us / 1e6

    def wait_until(
        self,
        condition: Callable[[], bool],
        timeout_sim_s: float,
        *,
        what: str = "the condition",
        wall_timeout_s: float | None = None,
    ) -> float:
        """Return the simulated time [s] at which ``condition()`` first held, checked at each new
        ground-truth sample; AssertionError after ``timeout_sim_s`` simulated seconds without it.

        A wall-clock guard (``wall_timeout_s``; default: 60 s plus twice the paced duration) catches a
        simulation that stopped advancing; a process that exits ends the wait at once.
        """
        if not timeout_sim_s > 0:
            raise ValueError(f"timeout_sim_s must be > 0, got {timeout_sim_s}")
        factor = self.spec.speed_factor
        if wall_timeout_s is None:
            wall_timeout_s = 60.0 + (2.0 * timeout_sim_s / factor if factor > 0 else timeout_sim_s)
        deadline_wall = time.monotonic() + wall_timeout_s
        end_sim = self.sim_time_s + timeout_sim_s
        while True:
            with self._changed:
                seen = self._samples
            if condition():
                return self.sim_time_s
            if self.sim_time_s >= end_sim:
                raise AssertionError(
                    f"no {what} within {timeout_sim_s:g} simulated s (t={self.sim_time_s:.3f} s)"
                )
            for proc in (self.plant, self.autopilot):
                if not proc.running:
                    raise AssertionError(f"{proc.name} exited while waiting for {what}:\n{proc.tail()}")
            remaining = deadline_wall - time.monotonic()
            if remaining <= 0:
                raise AssertionError(
                    f"no {what} within {wall_timeout_s:g} wall s (simulation at t={self.sim_time_s:.3f} s)"
                )
            with self._changed:
                self._changed.wait_for(lambda seen=seen: self._samples != seen, min(remaining, 0.5))  # type: ignore[misc]

    def _read_truth(self) -> None:
        codec = MavlinkCodec(255, 190)
        sock = self._truth_sock
        heartbeat_s = 0.0
        while not self._stopping:
            conn = self._mavlink
            if conn is not None and time.monotonic() - heartbeat_s >= 1.0:
                # a ground station's 1 Hz HEARTBEAT while the connection is open, so the vehicle's data
                # link stays up (its loss failsafe acts on wall time) whatever the test does with it
                heartbeat_s = time.monotonic()
                with contextlib.suppress(OSError):
                    conn.port.sendto(codec.encode(_GCS_HEARTBEAT), self.gcs_address)
            try:
                data = sock.recv(65535)
            except TimeoutError:
                continue
            except OSError:
                return  # closed by stop()
            for msg in codec.decode_datagram(data):
                if msg.get_msgId() != HIL_STATE_QUATERNION.msgid:
                    continue
                try:
                    truth = hil_state_quaternion_truth(HIL_STATE_QUATERNION.values_of(msg))
                except HilDecodeError:
                    continue
                pos = self._frame.geodetic_to_enu(truth.lat_deg, truth.lon_deg, truth.alt_amsl_m)
                with self._changed:
                    self._history.append(dataclasses.replace(truth, pos_enu_m=pos))
                    self._samples += 1
                    self._changed.notify_all()

    # --- links ---------------------------------------------------------------------------------------

    def mavlink(self) -> Any:
        """A pymavlink connection (``mavutil``, source system 255) to the ground-station link, made on
        the first call; it has seen the vehicle's HEARTBEAT when returned."""
        if self._mavlink is None:
            from pymavlink import mavutil  # noqa: PLC0415 - only for tests that want one

            host, port = self.gcs_address
            conn = mavutil.mavlink_connection(
                f"udpout:{host}:{port}", source_system=255, source_component=190
            )
            conn.mav.heartbeat_send(6, 8, 0, 0, 0)  # the vehicle now knows this peer (then 1 Hz, _read_truth)
            if conn.wait_heartbeat(timeout=START_TIMEOUT_S) is None:
                conn.close()
                raise AssertionError(f"no HEARTBEAT on the ground-station link {host}:{port}")
            self._mavlink = conn
        return self._mavlink

    def wait_armable(self, timeout_sim_s: float = 60.0) -> float:
        """Wait (on the ground-station link) for a SYS_STATUS whose pre-arm bit is set, as a ground
        station does before it arms; returns the simulated time [s] it came at."""
        from pymavlink.dialects.v20 import common as m2  # noqa: PLC0415 - with mavlink()

        conn = self.mavlink()
        ready = False

        def armable() -> bool:
            nonlocal ready
            while not ready and (msg := conn.recv_match(type="SYS_STATUS", blocking=False)) is not None:
                ready = bool(msg.onboard_control_sensors_health & m2.MAV_SYS_STATUS_PREARM_CHECK)
            return ready

        return self.wait_until(armable, timeout_sim_s, what="SYS_STATUS with the pre-arm checks passed")

    # --- life ----------------------------------------------------------------------------------------

    def stop(self, timeout_s: float = 20.0) -> None:
        """SIGTERM to both processes (each writes its logs), SIGKILL after ``timeout_s``; close sockets."""
        self.autopilot.terminate()
        self.plant.terminate()
        for proc in (self.autopilot, self.plant):
            try:
                proc.wait(timeout_s)
            finally:
                proc.kill()
        self._stopping = True
        if self._mavlink is not None:
            self._mavlink.close()
            self._mavlink = None
        self._truth_sock.close()
        self._sink.close()
        self._reader.join(timeout_s)


def _udp_socket() -> socket.socket:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(0.2)
    return sock


def _params_file(spec: VehicleSpec, log_dir: Path) -> Path:
    values = {**(LOCKSTEP_CLIENT_PARAMS if spec.speed_factor == 0 else {}), **spec.params}
    for name, value in values.items():
        if not isinstance(value, int | float) or not math.isfinite(value):
            raise ValueError(f"parameter {name}: {value!r} is not a finite number")
    path = log_dir / "test-params.toml"
    path.write_text("".join(f"{k} = {float(v)!r}\n" for k, v in values.items()), encoding="utf-8")
    return path


def start_vehicle(spec: VehicleSpec, log_dir: Path) -> SitlVehicle:
    """Start ``spec``'s plant and autopilot with their logs in ``log_dir``; return once both are up.

    Raises:
        ValueError: a parameter value that is not a finite number, or a negative speed factor.
        RuntimeError: a process did not come up (the message has its last lines of output).
    """
    if not spec.speed_factor >= 0:
        raise ValueError(f"speed_factor must be >= 0, got {spec.speed_factor}")
    log_dir.mkdir(parents=True, exist_ok=True)
    params = _params_file(spec, log_dir)
    common = ["--frame", spec.frame, *(["--vehicle", str(spec.vehicle)] if spec.vehicle else [])]
    if spec.cpu is not None:
        common += ["--cpu", str(spec.cpu)]
    if spec.home is not None:
        common.append(f"--home={format_home(spec.home)}")  # one word: a southern home starts with '-'
    truth_sock, sink = _udp_socket(), _udp_socket()
    env = dict(os.environ)
    # Both processes start at once (each takes a second or two to import): the plant on a port
    # chosen here, free a moment ago. Another process taking it in between fails the plant's bind,
    # a clear error (the caller may try again), never a wrong pairing: the plant is what binds it.
    probe = _udp_socket()
    sim_port = probe.getsockname()[1]
    probe.close()
    plant_cmd = [
        *(sys.executable, "-m", "sitl.cli", "plant", *common),
        *("--port", str(sim_port), "--seed", str(spec.seed)),
        *("--speed-factor", f"{spec.speed_factor:g}", "--truth-log", str(log_dir / "truth.csv")),
        *("--summary-json", str(log_dir / "plant.json")),
        f"--truth-out=127.0.0.1:{truth_sock.getsockname()[1]}",
        *([] if spec.noise else ["--no-noise"]),
        *(["--noise-scale", f"{spec.noise_scale!r}"] if spec.noise_scale != 1.0 else []),
        *([f"--wind={','.join(map(repr, spec.wind_enu_m_s))}"] if spec.wind_enu_m_s is not None else []),
        *(f"--fault={f}" for f in spec.faults),
        *(["--gust", f"{spec.gust_m_s!r}"] if spec.gust_m_s else []),
        *spec.plant_args,
    ]
    plant = Child("plant", plant_cmd, env=env)
    autopilot: Child | None = None
    try:
        sink_addr = f"127.0.0.1:{sink.getsockname()[1]}"  # telemetry no one reads, not QGC's 14550
        ap_cmd = [
            *(sys.executable, "-m", "autopilot.cli", *common),
            *("--sim", f"127.0.0.1:{sim_port}", "--log-dir", str(log_dir)),
            *("--params", str(params), "--gcs-port", "0", "--api-port", "0"),
            *("--gcs-remote", sink_addr, "--api-remote", sink_addr),
        ]
        if spec.speed_factor > 0:
            ap_cmd += ["--pace-factor", f"{spec.speed_factor:g}"]
        if spec.script:
            ap_cmd += ["--script", spec.script]
        if spec.trajectory:
            ap_cmd.append(f"--trajectory={spec.trajectory}")
        ap_cmd += spec.autopilot_args
        autopilot = Child("autopilot", ap_cmd, env=env)
        _wait(plant, rf"^plant listening on 127\.0\.0\.1:{sim_port}$", "out")
        _, gcs = _wait(autopilot, r"gcs link on 127\.0\.0\.1:\d+", "err")
        _, api = _wait(autopilot, r"api link on 127\.0\.0\.1:\d+", "err")
    except BaseException:
        for proc in (autopilot, plant):
            if proc is not None:
                proc.kill()
        truth_sock.close()
        sink.close()
        raise
    ports = (_port_after(gcs, "gcs link on 127.0.0.1:"), _port_after(api, "api link on 127.0.0.1:"))
    return SitlVehicle(spec, log_dir, (plant, autopilot), ports, (truth_sock, sink))


def _wait(proc: Child, pattern: str, stream: str) -> tuple[float, str]:
    try:
        return proc.wait_line(pattern, START_TIMEOUT_S, stream=stream)
    except ChildError as exc:
        raise RuntimeError(f"{proc.name} did not start: {exc}\n{proc.tail()}") from None


def _port_after(line: str, prefix: str) -> int:
    return int(line.split(prefix, 1)[1].split(",", 1)[0].split(maxsplit=1)[0])
