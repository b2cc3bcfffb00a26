"""The autopilot's simulator link: HIL messages in, actuator outputs out.

Protocol: ``gcs-and-simulator-interfaces.md`` §2.

The plant sends ``[HIL_GPS +] HIL_SENSOR`` each step, then HIL_STATE_QUATERNION (ground truth) in a
second datagram; the autopilot answers each step with HIL_ACTUATOR_CONTROLS. This module decodes what
arrives and hands it to the :class:`~autopilot.core.FlightCore` in the datagram callback itself
(decode → estimator IMU propagation → clock advance), so the core has the sample of time t before the
control period of time t runs.

* **Decoding.** A datagram that is a clean run of MAVLink 2 frames takes the fast frame path for the
  three HIL types (:meth:`MavlinkCodec.frames` / :meth:`MavlinkCodec.unpack`); anything else (signed
  frames, MAVLink 1, junk) goes through pymavlink's decoder. Bad content is counted and dropped.
* **Lockstep.** Sensor instance 0's ``time_usec`` advances the :class:`~autopilot.clock.LockstepClock`
  (PX4's lockstep master); a time that goes back is a simulator restart (new timeline, new estimate).
* **A bad transport** (``safety-and-security.md`` E3, E4). A HIL_SENSOR with the time of the last one
  is a duplicate: dropped and counted; in lockstep it is the plant asking again because our answer
  was lost, so the last answer goes again. A time less than 1 s behind the last one, not in the first
  second of the timeline, is a late (reordered) frame: dropped and counted; farther back it is a
  restart. A HIL_GPS not newer than the last is dropped likewise. A sensor group holding NaN/Inf is
  dropped and counted, the others of the message are used (:func:`hil_sensor_samples`).
  With ``ground_truth`` a period waits for its own step's truth. The truth is decoded only then; in
  estimator mode it is only logged as the raw frame.
* **Busy poll.** In lockstep the control task may read the socket directly instead of sleeping
  (:meth:`SimLink.busy_poll`, via :func:`autopilot.runtime.busy_poll`).
* **Health.** A 1 Hz HEARTBEAT to the simulator (it serves whoever sends one) and a wall-clock
  watchdog: simulated time stops when the simulator dies, so only the wall clock can notice; reported
  within ``sim_timeout_s`` (+ one 20 ms check period).
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import socket
import time
from collections.abc import Callable
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink2

from autopilot import runtime
from autopilot.clock import LockstepClock, WallClock
from autopilot.core import FlightCore
from autopilot.flight_log import FlightLog
from autopilot.mavlink.codec import MavlinkCodec, MAVLinkMessage
from autopilot.mavlink.hil import (
    HIL_GPS,
    HIL_SENSOR,
    HIL_STATE_QUATERNION,
    HilDecodeError,
    Values,
    hil_gps_sample,
    hil_sensor_samples,
    hil_state_quaternion_truth,
    pack_hil_actuator_controls,
)
from autopilot.messages import ActuatorOutputs

log = logging.getLogger("autopilot")

_WATCHDOG_PERIOD_S = 0.02
_TRUTH_ID = HIL_STATE_QUATERNION.msgid
_SENSOR_ID = HIL_SENSOR.msgid
_GPS_ID = HIL_GPS.msgid
_SENSOR_INSTANCE = HIL_SENSOR.index("id")
_LATE_WINDOW_US = 1_000_000  # a frame this far behind is late; farther back, the simulator restarted


@dataclass(slots=True)
class SimLinkCounters:
    """Counters of the simulator link (in summary.json)."""

    sensor_messages: int = 0
    gps_messages: int = 0
    truth_messages: int = 0
    rejected_messages: int = 0
    duplicate_sensor_messages: int = 0
    late_sensor_messages: int = 0
    stale_gps_messages: int = 0
    invalid_sensor_groups: int = 0
    answers_repeated: int = 0
    time_restarts: int = 0
    sim_losses: int = 0
    actuator_messages: int = 0


class _Protocol(asyncio.DatagramProtocol):
    def __init__(self, link: SimLink) -> None:
        self._link = link

    def datagram_received(self, data: bytes, addr: tuple[str, int]) -> None:
        self._link.on_datagram(data, addr)


class SimLink:
    """The UDP link to the simulator of one vehicle.

    Args:
        core: the flight core fed with the samples.
        clock: the loop's clock (a lockstep clock is advanced here).
        system_id: MAVLink system id of the vehicle.
        sim_addr: the simulator's (host, port).
        ground_truth: decode the truth and fly on it; in lockstep a period waits for its step's truth.
        flight_log: where every truth message is kept (None: not kept).
        sim_timeout_s: wall time without simulator messages that counts as "simulator lost" [s].
    """

    def __init__(
        self,
        core: FlightCore,
        clock: LockstepClock | WallClock,
        *,
        system_id: int,
        sim_addr: tuple[str, int],
        ground_truth: bool = False,
        flight_log: FlightLog | None = None,
        sim_timeout_s: float = 0.15,
    ) -> None:
        self.core = core
        self.clock = clock
        self.codec = MavlinkCodec(system_id, 1)
        self.sim_addr = sim_addr
        self.ground_truth = ground_truth
        self.flight_log = flight_log
        self.sim_timeout_s = sim_timeout_s
        self.on_lost: Callable[[], None] | None = None  # told when the watchdog finds the simulator lost
        self.counters = SimLinkCounters()
        self.first_sensor = asyncio.Event()
        self.local_port: int | None = None
        self._lockstep = clock if isinstance(clock, LockstepClock) else None
        self._transport: asyncio.DatagramTransport | None = None
        self._sock: socket.socket | None = None
        self._last_wall_s: float | None = None
        self._lost = False
        self._advance_pending_us: int | None = None  # ground truth, lockstep: the period waits for it
        self._last_answer: tuple[int, bytes] | None = None  # (sample time [µs], frame) last sent
        self._last_gps_us: int | None = None

    # --- receive ---------------------------------------------------------------------------------

    def on_datagram(self, data: bytes, addr: tuple[str, int]) -> None:  # noqa: ARG002 - protocol signature
        """Decode one datagram from the simulator and feed the core and the clock."""
        self._last_wall_s = time.monotonic()
        if self._lost:
            self._lost = False
            log.warning("simulator is back")
        codec = self.codec
        frames = codec.frames(data)
        if frames is None:  # not a clean run of MAVLink 2 frames: the general parser sorts it out
            for msg in codec.decode_datagram(data):
                self._on_message(msg.get_msgId(), msg, None)
            return
        for msgid, frame in frames:
            if msgid == _TRUTH_ID:
                self._on_truth(frame, None)
            elif msgid in (_SENSOR_ID, _GPS_ID):
                values = codec.unpack(HIL_SENSOR if msgid == _SENSOR_ID else HIL_GPS, frame)
                if values is None:
                    msg = codec.decode_frame(frame)  # a signed frame, or counted as bad
                    if msg is not None:
                        self._on_message(msgid, msg, None)
                elif msgid == _SENSOR_ID:  # the lockstep critical path: straight to the sample
                    try:
                        self._on_sensor(values)
                    except HilDecodeError as exc:
                        self.counters.rejected_messages += 1
                        log.debug("rejected message %d: %s", msgid, exc)
                else:
                    self._on_message(msgid, None, values)
            else:
                msg = codec.decode_frame(frame)
                if msg is not None:
                    self._on_message(msgid, msg, None)

    def _on_message(self, msgid: int, msg: MAVLinkMessage | None, values: Values | None) -> None:
        """One simulator message, as fast-path wire values or as a pymavlink message object."""
        try:
            if msgid == _SENSOR_ID:
                self._on_sensor(values if values is not None else HIL_SENSOR.values_of(msg))
            elif msgid == _GPS_ID:
                self.counters.gps_messages += 1
                gps = hil_gps_sample(values if values is not None else HIL_GPS.values_of(msg))
                last = self._last_gps_us
                if last is not None and last - _LATE_WINDOW_US < gps.timestamp_us <= last:
                    self.counters.stale_gps_messages += 1  # a duplicate or a late copy
                    return
                self._last_gps_us = gps.timestamp_us
                self.core.on_gps(gps)
            elif msgid == _TRUTH_ID and msg is not None:
                self._on_truth(None, HIL_STATE_QUATERNION.values_of(msg))
        except HilDecodeError as exc:
            self.counters.rejected_messages += 1
            log.debug("rejected message %d: %s", msgid, exc)

    def _on_sensor(self, values: Values) -> None:
        if values[_SENSOR_INSTANCE] != 0:
            return  # only sensor instance 0 drives the clock (PX4 lockstep master)
        t_us = int(values[0])
        core, counters = self.core, self.counters
        if core.t0_us is not None and t_us <= core.sensor_time_us:
            last_us = core.sensor_time_us
            if t_us == last_us:
                counters.duplicate_sensor_messages += 1
                answer = self._last_answer
                if self._lockstep is not None and answer is not None and answer[0] == t_us:
                    counters.answers_repeated += 1  # our answer was lost: the plant asks again
                    self._send_frame(answer[1])
                return
            if last_us - t_us < _LATE_WINDOW_US and t_us - core.t0_us >= _LATE_WINDOW_US:
                counters.late_sensor_messages += 1
                return
        imu, mag, baro, bad = hil_sensor_samples(values)
        if bad:
            counters.invalid_sensor_groups += 1
        counters.sensor_messages += 1
        if core.on_sensor(t_us, imu, mag, baro):  # the simulator restarted: a new timeline
            counters.time_restarts += 1
            self._last_gps_us = None
            if self.flight_log is not None:
                self.flight_log.new_timeline()
            self._advance_pending_us = None
            if self._lockstep is not None:
                self._lockstep.reset(t_us)
        clock = self._lockstep
        if clock is not None:
            if self.ground_truth:
                self._advance_on_truth(clock, t_us)
            else:
                clock.advance(t_us)
        self.first_sensor.set()

    def _on_truth(self, frame: bytes | None, values: Values | None) -> None:
        """A ground-truth message (a raw fast-path frame, or pymavlink's values): kept for the flight
        log; decoded for the core in ground-truth mode, where it may release a waiting period."""
        self.counters.truth_messages += 1
        flight_log = self.flight_log
        if frame is not None and not self.ground_truth:
            if flight_log is not None:
                flight_log.truth(frame)  # decoded at exit, off the loop
            return
        if values is None and frame is not None:
            values = self.codec.unpack(HIL_STATE_QUATERNION, frame)
            if values is None:
                msg = self.codec.decode_frame(frame)  # signed, or counted as bad
                values = None if msg is None else HIL_STATE_QUATERNION.values_of(msg)
        if values is not None:
            try:
                truth = hil_state_quaternion_truth(values)
            except HilDecodeError as exc:
                self.counters.rejected_messages += 1
                log.debug("rejected HIL_STATE_QUATERNION: %s", exc)
            else:
                if self.ground_truth:
                    self.core.on_truth(truth)
                if flight_log is not None:
                    flight_log.truth(truth)
        if self._advance_pending_us is not None:
            self._advance_if_truth()

    def _advance_on_truth(self, clock: LockstepClock, t_us: int) -> None:
        """Lockstep on ground truth: the period of sample time ``t_us`` waits for the truth of that time.

        If a simulator sends the next sample without the truth, the waiting period runs on the truth
        it has (no deadlock).
        """
        if self._advance_pending_us is not None:  # the simulator moved on without that truth
            clock.advance(self._advance_pending_us)
        self._advance_pending_us = t_us
        self._advance_if_truth()

    def _advance_if_truth(self) -> None:
        """Advance the lockstep clock to the waiting period once the truth of its time is here."""
        pending, clock, truth = self._advance_pending_us, self._lockstep, self.core.truth
        if pending is not None and truth is not None and truth.timestamp_us >= pending and clock is not None:
            self._advance_pending_us = None
            clock.advance(pending)

    def busy_poll(self, now_us: int, budget_us: int) -> None:
        """Read the socket directly until the lockstep clock moves past ``now_us`` or ``budget_us``
        passes (0: read what is there and return)."""
        if self._sock is not None:
            now = self.clock.now_us
            runtime.busy_poll(self._sock, self.on_datagram, lambda: now() > now_us, budget_us)

    # --- send ------------------------------------------------------------------------------------

    def send_actuators(self, out: ActuatorOutputs) -> None:
        """HIL_ACTUATOR_CONTROLS of this period."""
        if self._transport is not None:
            data = pack_hil_actuator_controls(self.codec, self.core.vehicle.frame, out)
            self._last_answer = (self.core.sensor_time_us, data)
            self._transport.sendto(data, self.sim_addr)
        self.counters.actuator_messages += 1

    def _send_frame(self, data: bytes) -> None:
        if self._transport is not None:
            self._transport.sendto(data, self.sim_addr)

    def _send(self, msg: MAVLinkMessage) -> None:
        if self._transport is not None:
            self._transport.sendto(self.codec.encode(msg), self.sim_addr)

    def inject_failure(self, unit: int, kind: int, instance: int) -> None:
        """Forward MAV_CMD_INJECT_FAILURE to the simulator (the plant applies sensor and motor failures)."""
        self._send(
            self.codec.mav.command_long_encode(
                0, 0, mavlink2.MAV_CMD_INJECT_FAILURE, 0, unit, kind, instance, 0, 0, 0, 0
            )
        )

    # --- life ------------------------------------------------------------------------------------

    @property
    def healthy(self) -> bool:
        """The simulator has spoken and is not lost."""
        return not self._lost and self._last_wall_s is not None

    async def open(self) -> int:
        """Bind an ephemeral port on 127.0.0.1; returns it."""
        loop = asyncio.get_running_loop()
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.setblocking(False)
        sock.bind(("127.0.0.1", 0))
        transport, _ = await loop.create_datagram_endpoint(lambda: _Protocol(self), sock=sock)
        self._sock = sock
        self._transport = transport
        self.local_port = int(transport.get_extra_info("sockname")[1])
        return self.local_port

    def close(self) -> None:
        """Close the socket."""
        if self._transport is not None:
            self._transport.close()

    async def heartbeat_task(self, stop: asyncio.Event) -> None:
        """HEARTBEAT to the simulator every second until ``stop``."""
        while not stop.is_set():
            self._send(
                self.codec.mav.heartbeat_encode(
                    mavlink2.MAV_TYPE_QUADROTOR, mavlink2.MAV_AUTOPILOT_PX4, 0, 0, mavlink2.MAV_STATE_ACTIVE
                )
            )
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(stop.wait(), 1.0)

    async def watchdog_task(self, stop: asyncio.Event) -> None:
        """Report the simulator lost after ``sim_timeout_s`` of wall-clock silence."""
        while not stop.is_set():
            await asyncio.sleep(_WATCHDOG_PERIOD_S)  # not wait_for(stop.wait()): no task per period
            last = self._last_wall_s
            if last is None or self._lost:
                continue
            silent = time.monotonic() - last
            if silent > self.sim_timeout_s:
                self._lost = True
                self.counters.sim_losses += 1
                log.error("simulator lost: no message for %.0f ms of wall time", silent * 1000.0)
                self.core.on_simulator_lost()
                if self.on_lost is not None:
                    self.on_lost()
