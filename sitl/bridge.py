"""The SITL plant as a PX4-style simulator over UDP (``gcs-and-simulator-interfaces.md`` §2).

The plant binds ``127.0.0.1:4560+N`` and serves whoever sends it a HEARTBEAT or HIL_ACTUATOR_CONTROLS.
Each step of ``step_us`` simulated µs:

1. send ``[HIL_GPS +] HIL_SENSOR`` (id 0, simulated ``time_usec``; HIL_GPS when a fix is due) as one
   datagram, then HIL_STATE_QUATERNION (ground truth) as a second: the controller waits for the
   sensors, and the truth (geodetic conversion, packing) is made while it computes. The sensors are
   sampled from the plant kernel's array of the new state (:meth:`Plant.advance_array`,
   :meth:`SensorSuite.sample_array`) before the state object itself is made: the lockstep critical
   path is the actuator decode, the integration, the sensor models and one send;
2. in lockstep (the controller's actuator messages carry the lockstep flag), wait for the controller's
   HIL_ACTUATOR_CONTROLS answering this step (``time_usec`` ≥ the step's time), at most
   ``actuator_timeout_s`` of wall time;
3. hold the actuators and integrate the plant to ``t + step``; with ``speed_factor`` F > 0 the loop is
   paced at F × real time against the wall clock.

A step's sensor datagram goes again after ``resend_s`` of wall time without its answer (one was lost).
A controller silent for ``actuator_timeout_s`` of wall time is reported and its rotors are stopped;
the plant then steps in real time and picks it up again when it answers. Bad datagrams are counted.

Frames: the plant is ENU/FLU inside; NED/FRD exists only in the packed messages (via
:mod:`autopilot.mavlink.hil`).
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import signal
import socket
import time

from pymavlink.dialects.v20 import common as mavlink2

from autopilot import runtime
from autopilot.clock import WallClock
from autopilot.mavlink.codec import MavlinkCodec, MAVLinkMessage
from autopilot.mavlink.hil import (
    HIL_ACTUATOR_CONTROLS,
    HIL_SENSOR,
    Values,
    hil_actuator_outputs,
    hil_sensor_values_flu,
    pack_hil_gps,
    pack_hil_state_quaternion,
)
from autopilot.mavlink.link import LinkBindError
from sitl.bridge_wait import Link, Resender
from sitl.dynamics import FloatArray, Plant, PlantState, plant_array
from sitl.faults import Faults
from sitl.gusts import GustModel
from sitl.link_faults import LinkFaults
from sitl.plant_config import PlantConfig, PlantCounters
from sitl.sensors import SensorSuite
from sitl.truth import TruthLog, ground_truth

log = logging.getLogger("sitl.plant")

PLANT_SYSTEM_ID = 1
PLANT_COMPONENT_ID = 200  # what Gazebo-classic uses for the simulator
_ACTUATORS_ID = HIL_ACTUATOR_CONTROLS.msgid
_INJECT = mavlink2.MAV_CMD_INJECT_FAILURE
_COMMANDS = frozenset({mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL, _INJECT})


class _Protocol(asyncio.DatagramProtocol):
    def __init__(self, server: PlantServer) -> None:
        self._server = server

    def datagram_received(self, data: bytes, addr: tuple[str, int]) -> None:
        self._server.on_datagram(data, addr)


class PlantServer:
    """One plant instance serving one controller over UDP."""

    def __init__(self, config: PlantConfig) -> None:
        self.config = config
        self.plant = Plant(config.vehicle)
        self.sensors = SensorSuite(config.home, config.noise, config.seed)
        self.codec = MavlinkCodec(PLANT_SYSTEM_ID, PLANT_COMPONENT_ID)
        self.counters = PlantCounters()
        self.state: PlantState = self.plant.initial_state()
        self._link = Link()
        self._peer_known = asyncio.Event()
        self.truth_log = TruthLog()
        self.faults = Faults(config.faults, config.seed)
        self.link_faults = LinkFaults(config.link_faults, config.seed)
        self.gusts = (
            GustModel(config.vehicle.wind_enu_m_s, config.gust_m_s, seed=config.seed)
            if config.gust_m_s > 0.0
            else None
        )
        self._last_sensor_datagram: bytes | None = None
        self._stopping = False
        self.bound_port: int | None = None
        self._sock: socket.socket | None = None
        self._run_cpu_wall_s = (0.0, 0.0)  # process CPU and wall time of the stepping loop [s]

    # --- receive ---------------------------------------------------------------------------------

    def on_datagram(self, data: bytes, addr: tuple[str, int]) -> None:
        """Decode one datagram; remember the sender as the controller; note actuator answers."""
        codec = self.codec
        frames = codec.frames(data)
        if frames is None:
            msgs = codec.decode_datagram(data)
        else:
            msgs = []
            for msgid, frame in frames:
                if msgid == _ACTUATORS_ID:  # the 250 Hz message: fast frame path
                    values = codec.unpack(HIL_ACTUATOR_CONTROLS, frame)
                    if values is not None:
                        self._on_actuators(values, addr)
                        continue
                msg = codec.decode_frame(frame)
                if msg is not None:
                    msgs.append(msg)
        for msg in msgs:
            kind = msg.get_type()
            if kind == "HIL_ACTUATOR_CONTROLS":
                self._on_actuators(HIL_ACTUATOR_CONTROLS.values_of(msg), addr)
            elif kind == "HEARTBEAT":
                self._set_peer(addr)
            elif kind == "COMMAND_LONG" and msg.command in _COMMANDS:
                # PX4 asks for HIL_STATE_QUATERNION (sent every step anyway); the autopilot forwards
                # MAV_CMD_INJECT_FAILURE of the units the plant models
                ok = msg.command != _INJECT or self.faults.inject(
                    round(msg.param1), round(msg.param2), round(msg.param3), self.state.time_us
                )
                result = mavlink2.MAV_RESULT_ACCEPTED if ok else mavlink2.MAV_RESULT_UNSUPPORTED
                ack = self.codec.mav.command_ack_encode(msg.command, result, 0, 0, msg.get_srcSystem(), 1)
                self._send(ack, addr)

    def _set_peer(self, addr: tuple[str, int]) -> None:
        if self._link.peer != addr:
            log.info("controller at %s:%d", *addr)
            self._link.peer = addr
        self._peer_known.set()

    def _on_actuators(self, values: Values, addr: tuple[str, int]) -> None:
        if self._link.peer != addr:
            self._set_peer(addr)
        out = hil_actuator_outputs(self.config.vehicle.frame, values)
        link = self._link
        now = time.monotonic()
        silent = (
            link.last_actuator is None or now - link.last_actuator_wall_s > self.config.actuator_timeout_s
        )
        if silent and self.counters.actuator_messages:
            log.warning("controller is back (actuator message at t=%.3f s)", out.timestamp_us / 1e6)
        self.counters.actuator_messages += 1
        link.last_actuator = out
        link.last_actuator_wall_s = now
        if out.timestamp_us >= link.waiting_for_us:
            if link.answered is not None and not link.answered.done():
                link.answered.set_result(None)
        elif out.lockstep:  # a free-running (wall-clock) controller answers no particular step
            self.counters.stale_actuators += 1

    def _send(self, msg: MAVLinkMessage, addr: tuple[str, int] | None = None) -> None:
        target = addr or self._link.peer
        transport = self._link.transport
        if target is None or transport is None:
            return
        transport.sendto(self.codec.encode(msg), target)

    # --- the loop --------------------------------------------------------------------------------

    def _send_sensors(self, y: FloatArray, time_us: int) -> PlantState | None:
        """``[HIL_GPS +] HIL_SENSOR`` of the state in the plant kernel's array ``y`` at ``time_us``.

        Made from the array, before the state object exists: this is what the controller waits for
        in lockstep. The ground truth (geodetic conversion and packing) follows in a second datagram
        (:meth:`_send_truth`) while the controller computes. Returns the state object when a GNSS fix
        needed it (None otherwise), so the caller does not make it twice.
        """
        target, transport = self._link.peer, self._link.transport
        if target is None or transport is None:
            return None
        sensors, codec, faults = self.sensors, self.codec, self.faults
        state = gps = None
        if sensors.gps_schedule(time_us):
            state = self.plant.state_of(y, time_us)
            gps = sensors.gps_fix(state)
        wire = hil_sensor_values_flu(time_us, sensors.sample_array(y, time_us))
        if faults.any:
            wire = faults.sensor(wire, time_us)
            gps = faults.gps(gps, time_us) if gps is not None else None
        link = self.link_faults
        if link.any:
            wire = link.sensor_values(wire)
        sensor = codec.pack(HIL_SENSOR, wire)
        datagram = pack_hil_gps(codec, gps) + sensor if gps is not None else sensor
        self._last_sensor_datagram = datagram
        if link.any:
            for data in link.datagrams(datagram):
                transport.sendto(data, target)
        else:
            transport.sendto(datagram, target)
        return state

    def resend_sensors(self) -> None:
        """The last sensor datagram again (its answer has not come: one of the two was lost)."""
        target, transport, data = self._link.peer, self._link.transport, self._last_sensor_datagram
        if target is not None and transport is not None and data is not None:
            self.counters.sensor_resends += 1
            transport.sendto(data, target)

    def _send_truth(self, state: PlantState) -> None:
        """HIL_STATE_QUATERNION of ``state``, to the controller and to ``truth_out``."""
        target, transport, extra = self._link.peer, self._link.transport, self.config.truth_out
        if transport is None or (target is None and extra is None):
            return
        frame = pack_hil_state_quaternion(self.codec, ground_truth(state, self.sensors.local_frame))
        if target is not None:
            transport.sendto(frame, target)
        if extra is not None:
            transport.sendto(frame, extra)

    def _expect_answer(self, time_us: int) -> asyncio.Future[None]:
        """A future the controller's actuator message for the step at ``time_us`` completes (made
        before the event loop or the busy poll can read that answer)."""
        answered: asyncio.Future[None] = asyncio.get_running_loop().create_future()
        self._link.answered = answered
        self._link.waiting_for_us = time_us
        return answered

    def _busy_poll(self, answered: asyncio.Future[None], budget_us: int) -> None:
        """Read the socket directly until ``answered`` is done or ``budget_us`` passes (see config)."""
        if self._sock is not None:
            runtime.busy_poll(self._sock, self.on_datagram, answered.done, budget_us)

    def _rotor_command(self) -> tuple[float, float, float, float]:
        out = self._link.last_actuator
        if out is None or not out.armed:
            return (0.0, 0.0, 0.0, 0.0)
        w_max = self.config.vehicle.rotor_speed_max_rad_s
        n = out.rotor_norm
        speeds = (n[0] * w_max, n[1] * w_max, n[2] * w_max, n[3] * w_max)
        return self.faults.motors(speeds, self.state.time_us) if self.faults.any else speeds

    async def serve(self, ready: asyncio.Event | None = None) -> None:
        """Bind, wait for a controller, then step until ``duration_s`` or :meth:`stop`."""
        cfg = self.config
        loop = asyncio.get_running_loop()
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.setblocking(False)
        try:
            sock.bind((cfg.host, cfg.port))
        except OSError as exc:
            sock.close()
            raise LinkBindError(
                f"simulator link cannot bind UDP {cfg.host}:{cfg.port}: {exc.strerror or exc} "
                "(another plant on it? see --instance, --port)"
            ) from exc
        transport, _ = await loop.create_datagram_endpoint(lambda: _Protocol(self), sock=sock)
        self._sock = sock
        self._link.transport = transport
        self.bound_port = int(transport.get_extra_info("sockname")[1])
        if ready is not None:
            ready.set()
        wall = WallClock()
        try:
            await self._peer_known.wait()
            cpu0, wall0 = time.process_time(), time.monotonic()
            try:
                await self._run(wall)
            finally:
                self._run_cpu_wall_s = (time.process_time() - cpu0, time.monotonic() - wall0)
        finally:
            wall.close()
            transport.close()
            self._write_outputs()

    def stop(self) -> None:
        """Ask the loop to end after the current step."""
        self._stopping = True
        self._peer_known.set()
        if self._link.answered is not None and not self._link.answered.done():
            self._link.answered.set_result(None)

    async def _run(self, wall: WallClock) -> None:
        cfg = self.config
        link = self._link
        step_s = cfg.step_us / 1e6
        end_us = None if cfg.duration_s is None else round(cfg.duration_s * 1e6)
        controller_present = True
        pace_origin_wall_us = wall.now_us()
        pace_origin_sim_us = self.state.time_us
        resender = Resender(self)

        def running(t_us: int) -> bool:
            return not self._stopping and (end_us is None or t_us < end_us)

        answered = self._expect_answer(self.state.time_us)
        if running(self.state.time_us):
            self._send_sensors(plant_array(self.state), self.state.time_us)
        while running(self.state.time_us):
            state = self.state
            self._send_truth(state)  # its sensors went out first, at the end of the previous step
            if cfg.truth_log is not None:
                self.truth_log.record(state)  # after the publish: off the lockstep path
            yielded = False
            if cfg.busy_poll_us > 0 and controller_present and not answered.done():
                # the event loop's turn comes now, while the controller computes, not between the
                # answer and the next publish (which is the critical path of a lockstep step)
                await asyncio.sleep(0)
                yielded = True
                self._busy_poll(answered, cfg.busy_poll_us)
            lockstep = link.last_actuator is None or link.last_actuator.lockstep
            if lockstep and controller_present and not answered.done():
                yielded = True
                # a bare future and one timer per step (re-armed only when the answer is late):
                # asyncio.wait_for would create a task each step
                resender.arm(answered)
                try:
                    await answered
                except TimeoutError:
                    self.counters.lockstep_timeouts += 1
                    self.counters.controller_losses += 1
                    controller_present = False
                    log.warning(
                        "no actuator message for %.1f s of wall time: rotors stopped (t=%.3f s)",
                        cfg.actuator_timeout_s,
                        state.time_us / 1e6,
                    )
                    link.last_actuator = None
                    pace_origin_wall_us, pace_origin_sim_us = wall.now_us(), state.time_us
                finally:
                    resender.cancel()
            elif not controller_present and link.last_actuator is not None:
                controller_present = True  # it answered again: back to lockstep
                pace_origin_wall_us, pace_origin_sim_us = wall.now_us(), state.time_us
            self.faults.update(state.time_us)
            self.link_faults.update(state.time_us)
            if self.gusts is not None:
                self.plant.set_wind(self.gusts.wind_enu_m_s(state.time_us))
            y, t_us = self.plant.advance_array(state, self._rotor_command(), step_s)
            self.counters.steps += 1
            # pacing: real time while no lockstep controller is present, F × real time when asked
            factor = (
                cfg.speed_factor
                if cfg.speed_factor > 0.0
                else (0.0 if controller_present and lockstep else 1.0)
            )
            if factor > 0.0:
                due = pace_origin_wall_us + round((t_us - pace_origin_sim_us) / factor)
                await wall.sleep_until(due)
            made = self._send_sensors(y, t_us) if running(t_us) else None  # the critical path ends here
            # after the send, before any await: the answer waits in the socket until the busy poll or
            # the event loop reads it, and both come later
            answered = self._expect_answer(t_us)
            self.state = made if made is not None else self.plant.state_of(y, t_us)
            if factor == 0.0 and not yielded:
                await asyncio.sleep(0)  # let the receive callbacks run between steps
        if cfg.truth_log is not None and self.truth_log.last_time_us != self.state.time_us:
            self.truth_log.record(self.state)  # the state after the last step, never published

    def _write_outputs(self) -> None:
        cfg, stats, counters = self.config, self.codec.stats, self.counters
        if cfg.truth_log is not None:
            self.truth_log.write(cfg.truth_log)
        if cfg.summary_json is not None:
            summary = {
                "steps": counters.steps,
                "sim_time_s": self.state.time_us / 1e6,
                "actuator_messages": counters.actuator_messages,
                "lockstep_timeouts": counters.lockstep_timeouts,
                "controller_losses": counters.controller_losses,
                "stale_actuators": counters.stale_actuators,
                "sensor_resends": counters.sensor_resends,
                "link_faults": self.link_faults.counts,
                "datagrams_in": stats.datagrams_in,
                "bad_datagrams": stats.bad_datagrams,
                "bad_frames": stats.bad_frames,
                "final_pos_enu_m": list(self.state.pos_enu_m),
                "faults": [
                    [f.unit.name, f.kind.name, f.instance, f.at_us / 1e6] for f in self.faults.injected
                ],
                "run_cpu_s": self._run_cpu_wall_s[0],
                "run_wall_s": self._run_cpu_wall_s[1],
            }
            cfg.summary_json.write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
        log.info(
            "stopped at t=%.3f s after %d steps; datagrams in %d, bad %d",
            self.state.time_us / 1e6,
            counters.steps,
            stats.datagrams_in,
            stats.bad_datagrams,
        )


async def run_plant(config: PlantConfig) -> None:
    """Serve until the duration ends or SIGINT/SIGTERM arrive; print the bound endpoint on stdout."""
    server = PlantServer(config)
    runtime.tune_gc()  # after the plant kernel is compiled and its first state built
    ready = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        with contextlib.suppress(NotImplementedError, RuntimeError):
            loop.add_signal_handler(sig, server.stop)
    task = asyncio.create_task(server.serve(ready), name="plant")
    ready_wait = asyncio.create_task(ready.wait())
    done, _ = await asyncio.wait({task, ready_wait}, return_when=asyncio.FIRST_COMPLETED)
    if ready_wait in done:
        print(f"plant listening on {config.host}:{server.bound_port}", flush=True)
    else:
        ready_wait.cancel()
    await task
