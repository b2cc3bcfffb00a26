"""The flight-controller process: asyncio tasks around the pure flight core.

One :class:`asyncio.TaskGroup` owns the named tasks:

* ``control`` — the attitude loop, mixer and actuator output at ``LOOP_ATT_HZ``, and the position loop
  every ``LOOP_ATT_HZ / LOOP_POS_HZ`` ticks. It sleeps on the injected :class:`~autopilot.clock.Clock`:
  in lockstep the simulator's HIL_SENSOR time wakes it, in wall mode a timerfd does. Tick lateness goes
  into :class:`~autopilot.health.LoopHealth`. After the actuator output, not before it, come the
  estimator's filter work (:meth:`FlightController._catch_up`), the position loop's work (its
  setpoint flies from the next tick; the navigator and the position law run in consecutive ticks, see
  :meth:`FlightController._position_work`) and the telemetry: in lockstep they overlap the plant's
  step.
* ``sim-heartbeat`` — a 1 Hz HEARTBEAT to the simulator (it serves whoever sends one).
* ``sim-watchdog`` — wall-clock watchdog: simulated time stops when the simulator dies, so only the wall
  clock can notice; reported within ``sim_timeout_s`` (+ one 20 ms check period).

Sensor datagrams are handled in the datagram callback itself (decode → estimator IMU propagation →
clock advance), so the estimator's output has the sample of time t before the control tick of time t
runs. No threads.
"""

from __future__ import annotations

import asyncio
import bisect
import contextlib
import csv
import json
import logging
import math
import os
import socket
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import pymap3d
from pymavlink.dialects.v20 import common as mavlink2

from autopilot.airframe import STANDARD_GRAVITY_M_S2, Vehicle
from autopilot.clock import ClockResetError, LockstepClock, WallClock
from autopilot.commander import ScriptedCommander, ScriptItem
from autopilot.control.cascade import Cascade, InvalidSetpointError
from autopilot.estimation import Estimator
from autopilot.geodesy import LocalFrame
from autopilot.health import LoopHealth
from autopilot.mavlink.codec import MavlinkCodec
from autopilot.mavlink.ground import GroundInterface, wall_us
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
from autopilot.mavlink.link import LinkConfig
from autopilot.mavlink.mission_service import MissionService
from autopilot.mavlink.params_service import ParamService
from autopilot.mavlink.telemetry import SENSOR_BITS, TelemetrySnapshot
from autopilot.mavlink.vehicle import VehicleService
from autopilot.messages import (
    ActuatorOutputs,
    AttitudeSetpoint,
    BaroSample,
    GpsSample,
    GroundTruth,
    MagSample,
    TrajectorySetpoint,
    VehicleState,
)
from autopilot.nav.mission import MissionStore
from autopilot.nav.mission_executor import MissionExecutor
from autopilot.nav.navigator import FlightMode, Navigator, NavOutput, OffboardTarget
from autopilot.params import ParamStore, save_params

log = logging.getLogger("autopilot")

_WATCHDOG_PERIOD_S = 0.02
_G = STANDARD_GRAVITY_M_S2
_IDLE_NORM = 0.15  # rotor speed of an armed vehicle waiting on the ground (ω/ω_max), like PX4's idle
# The plant does not send a battery reading: telemetry reports a nominal pack that drains linearly over
# _BATTERY_ENDURANCE_S of armed time (documented; the plant's own battery-sag model is separate).
_BATTERY_FULL_V = 16.8
_BATTERY_EMPTY_V = 13.2
_BATTERY_ENDURANCE_S = 20.0 * 60.0
_HIL_STATE_QUATERNION_ID = HIL_STATE_QUATERNION.msgid
_HIL_SENSOR_ID = HIL_SENSOR.msgid
_HIL_GPS_ID = HIL_GPS.msgid
_SENSOR_ID_INDEX = HIL_SENSOR.index("id")
_YIELD_MAX_S = 0.001  # lockstep with busy polling: the event loop runs at least this often [s, wall]
_DT_CLAMP = (0.2, 5.0)  # position-loop dt is clamped to this multiple range of its nominal period (PX4 style)


@dataclass(frozen=True, slots=True)
class AppConfig:
    """Configuration of one flight-controller process.

    Attributes:
        vehicle: the shared vehicle description.
        params: parameter values (the one table of :mod:`autopilot.params`).
        instance: instance number N (system id 1+N).
        sim_host: simulator address.
        sim_port: simulator UDP port (4560+N by default).
        lockstep: drive the loops from simulated time (True) or from the wall clock (False).
        ground_truth: fly on HIL_STATE_QUATERNION instead of the estimator.
        script: scripted setpoints, or None (stay disarmed).
        duration_s: simulated seconds to run, then exit (None: until stopped).
        log_dir: where flight.csv and summary.json go at exit (None: nowhere).
        sim_timeout_s: wall time without simulator messages that counts as "simulator lost" [s].
        links: MAVLink ground links (empty: no ground interface).
        params_file: where parameter changes persist (None: not persisted).
        busy_poll_us: in lockstep, after a tick poll the simulator socket for the next sensor datagram
            for up to this long [µs] before sleeping in the event loop (0: never); see
            :class:`sitl.bridge.PlantConfig` for why, and the cost (a busy core).
    """

    vehicle: Vehicle
    params: ParamStore
    instance: int = 0
    sim_host: str = "127.0.0.1"
    sim_port: int = 4560
    lockstep: bool = True
    ground_truth: bool = False
    script: tuple[ScriptItem, ...] | None = None
    duration_s: float | None = None
    log_dir: Path | None = None
    sim_timeout_s: float = 0.15
    links: tuple[LinkConfig, ...] = ()
    params_file: Path | None = None
    busy_poll_us: int = 0


@dataclass(slots=True)
class SimLinkCounters:
    """Counters of the simulator link."""

    sensor_messages: int = 0
    gps_messages: int = 0
    truth_messages: int = 0
    rejected_messages: int = 0
    time_restarts: int = 0
    sim_losses: int = 0
    actuator_messages: int = 0


class _SimProtocol(asyncio.DatagramProtocol):
    def __init__(self, app: FlightController) -> None:
        self._app = app

    def datagram_received(self, data: bytes, addr: tuple[str, int]) -> None:
        self._app.on_sim_datagram(data, addr)


def loop_wall_clock(params: ParamStore, period_us: int) -> WallClock:
    """The control loop's wall clock: its early wake-up adapts to this machine's timer delays from
    ``LOOP_SPIN_US`` up to ``LOOP_SPIN_MAX_US``, at most a whole period (then the loop no longer
    sleeps; see :class:`autopilot.clock.SpinMargin`). ``period_us``: the loop period [µs]."""
    return WallClock(
        spin_us=params.get_int("LOOP_SPIN_US"),
        spin_max_us=min(params.get_int("LOOP_SPIN_MAX_US"), period_us),
    )


class FlightController:
    """The autopilot process: estimator, cascade, clock and the simulator link."""

    def __init__(self, config: AppConfig) -> None:
        self.config = config
        p = config.params
        self.vehicle = config.vehicle
        self.codec = MavlinkCodec(1 + config.instance, 1)
        self.estimator = Estimator()
        self.cascade = Cascade(config.vehicle, p)
        self.att_hz = p.get_int("LOOP_ATT_HZ")
        self.period_us = round(1e6 / self.att_hz)
        self.clock: LockstepClock | WallClock = (
            LockstepClock() if config.lockstep else loop_wall_clock(p, self.period_us)
        )
        self.pos_every = max(1, round(self.att_hz / p.get_int("LOOP_POS_HZ")))
        self.health = LoopHealth(self.period_us)
        self.counters = SimLinkCounters()
        self.commander = ScriptedCommander(config.script) if config.script else None
        self._transport: asyncio.DatagramTransport | None = None
        self._sim_addr = (config.sim_host, config.sim_port)
        self._first_sensor = asyncio.Event()
        self._stop = asyncio.Event()
        self._last_sim_wall_s: float | None = None
        self._sim_lost = False
        self._sensor_time_us = 0
        self._t0_us: int | None = None
        self._truth: GroundTruth | None = None
        self._truth_raw: bytes | None = None
        self._estimate_ready = False
        self._truth_origin: tuple[float, float, float] | None = None
        self._att_sp: AttitudeSetpoint | None = None
        self._last_pos_us: int | None = None
        self._last_nav_us: int | None = None
        self._rows: list[tuple[float, ...]] = []
        self._row_epoch: list[int] = []  # the simulator timeline (time restarts so far) of each row
        # every ground-truth message received while logging, with its timeline; paired with the rows
        # by time when the log is written (it arrives after the step's HIL_SENSOR, see sitl.bridge)
        self._truth_log: list[tuple[int, bytes | GroundTruth]] = []
        self._logging = config.log_dir is not None
        self._advance_pending_us: int | None = None  # ground truth, lockstep: the tick waits for it
        self.local_port: int | None = None
        self.exit_reason = ""
        self.navigator = Navigator(p)
        self._nav_out: NavOutput | None = None
        self._refused = False  # the position law refused the last setpoint: rotors stop, not idle
        self._gps: GpsSample | None = None
        # the last sensor sample's magnetometer and baro readings while its estimator work waits for
        # the tick to pass (None: nothing waits; see _catch_up)
        self._deferred: tuple[MagSample | None, BaroSample | None] | None = None
        self._frame: LocalFrame | None = None
        self._rotor_norm: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
        self._thrust_norm = 0.0
        self._last_sp: TrajectorySetpoint | None = None
        self._armed_time_s = 0.0
        self._loop_report = self.health.report()
        self._loop_report_wall_s = 0.0
        self.ground: GroundInterface | None = None
        self.executor: MissionExecutor | None = None
        self._mission_report: tuple[int, int] | None = None
        self._cpu_t0: tuple[float, float] | None = None
        self._sim_sock: socket.socket | None = None
        self._yielded_s = 0.0  # perf_counter() of the control task's last yield (busy polling)
        if config.links:
            sysid = 1 + config.instance
            self.params_service = ParamService(
                p,
                MavlinkCodec(sysid, 1),
                system_id=sysid,
                on_change=self._on_param_change,
                persist=self._persist_params,
            )
            self.mission_store = MissionStore()
            self.mission_service = MissionService(self.mission_store, MavlinkCodec(sysid, 1), system_id=sysid)
            self.executor = MissionExecutor(self.mission_store, p, self._to_local, self._home_amsl)
            self.navigator.attach_mission(self.executor)
            self.ground = GroundInterface(
                config.links,
                system_id=sysid,
                vehicle_service=lambda codec: VehicleService(
                    codec,
                    system_id=sysid,
                    navigator=self.navigator,
                    snapshot=self.snapshot,
                    state=self._state,
                    clock_us=self.clock.now_us,
                    on_reboot=self._reboot,
                    mission_current=lambda: self.mission_service.mission_current(wall_us()).msg,
                ),
                shared_services=(self.params_service, self.mission_service),
            )

    # --- simulator link: receive ---------------------------------------------------------------

    def on_sim_datagram(self, data: bytes, addr: tuple[str, int]) -> None:  # noqa: ARG002 - protocol signature
        """Decode one datagram from the simulator and feed estimator and clock."""
        self._last_sim_wall_s = time.monotonic()
        if self._sim_lost:
            self._sim_lost = False
            log.warning("simulator is back")
        codec = self.codec
        frames = codec.frames(data)
        if frames is None:  # not a clean run of MAVLink 2 frames: the general parser sorts it out
            for msg in codec.decode_datagram(data):
                self._on_sim_values(msg.get_msgId(), msg, None)
            return
        # The plant sends [HIL_GPS] + HIL_SENSOR, then HIL_STATE_QUATERNION, each step; the
        # three HIL types take the fast frame path, anything else pymavlink's decoder.
        for msgid, frame in frames:
            if msgid == _HIL_STATE_QUATERNION_ID:
                # ground truth: decoded only when something reads it (ground-truth mode, flight log)
                self.counters.truth_messages += 1
                self._truth_raw = frame
                self._on_truth(frame)
            elif msgid in (_HIL_SENSOR_ID, _HIL_GPS_ID):
                values = codec.unpack(HIL_SENSOR if msgid == _HIL_SENSOR_ID else HIL_GPS, frame)
                if values is None:
                    msg = codec.decode_frame(frame)  # a signed frame, or counted as bad
                    if msg is not None:
                        self._on_sim_values(msgid, msg, None)
                    continue
                self._on_sim_values(msgid, None, values)
            else:
                msg = codec.decode_frame(frame)
                if msg is not None:
                    self._on_sim_values(msgid, msg, None)

    def _on_sim_values(self, msgid: int, msg: object | None, values: Values | None) -> None:
        """One simulator message, as fast-path wire values or as a pymavlink message object."""
        try:
            if msgid == _HIL_SENSOR_ID:
                self._on_sensor(values if values is not None else HIL_SENSOR.values_of(msg))
            elif msgid == _HIL_GPS_ID:
                self.counters.gps_messages += 1
                gps = hil_gps_sample(values if values is not None else HIL_GPS.values_of(msg))
                self._gps = gps
                self._catch_up()
                self.estimator.on_gps(gps)
            elif msgid == _HIL_STATE_QUATERNION_ID and msg is not None:
                self.counters.truth_messages += 1
                self._truth = hil_state_quaternion_truth(HIL_STATE_QUATERNION.values_of(msg))
                self._truth_raw = None
                self._on_truth(self._truth)
        except HilDecodeError as exc:
            self.counters.rejected_messages += 1
            log.debug("rejected message %d: %s", msgid, exc)

    def _on_sensor(self, values: Values) -> None:
        if values[_SENSOR_ID_INDEX] != 0:
            return  # only sensor instance 0 drives the clock (PX4 lockstep master)
        imu, mag, baro = hil_sensor_samples(values)
        t_us = int(values[0])
        self.counters.sensor_messages += 1
        self._catch_up()  # the previous sample's deferred work, if the tick has not run it yet
        if self._t0_us is not None and t_us < self._sensor_time_us:
            # the simulator restarted: new timeline, new estimate, fresh integrators
            self.counters.time_restarts += 1
            log.warning(
                "simulator time restarted (%.3f s → %.3f s): resetting",
                self._sensor_time_us / 1e6,
                t_us / 1e6,
            )
            self.estimator.reset()
            self._estimate_ready = False
            self.cascade.position.reset()
            self._att_sp = None
            self._t0_us = t_us
            self._truth_origin = None
            self._advance_pending_us = None
            if isinstance(self.clock, LockstepClock):
                self.clock.reset(t_us)
        if imu is not None:
            self.estimator.propagate_imu(imu)
        # the filters, magnetometer and baro wait until the tick has sent the actuators (_catch_up)
        self._deferred = (mag, baro)
        self._sensor_time_us = t_us
        if self._t0_us is None:
            self._t0_us = t_us
        if isinstance(self.clock, LockstepClock):
            if self.config.ground_truth:
                self._advance_on_truth(self.clock, t_us)
            else:
                self.clock.advance(t_us)
        self._first_sensor.set()

    def _advance_on_truth(self, clock: LockstepClock, t_us: int) -> None:
        """Lockstep on ground truth: the tick of sample time ``t_us`` waits for the truth of that time.

        The plant sends HIL_STATE_QUATERNION after the step's HIL_SENSOR. If a simulator sends the next
        sample without the truth, the waiting tick runs on the truth it has (no deadlock).
        """
        if self._advance_pending_us is not None:  # the simulator moved on without that truth
            clock.advance(self._advance_pending_us)
        self._advance_pending_us = t_us
        self._advance_if_truth()

    def _on_truth(self, item: bytes | GroundTruth) -> None:
        """A ground-truth message (raw frame or decoded) arrived: log it, release a waiting tick."""
        if self._logging:
            self._truth_log.append((self.counters.time_restarts, item))
        if self._advance_pending_us is not None:
            self._advance_if_truth()

    def _advance_if_truth(self) -> None:
        """Advance the lockstep clock to the waiting tick once the truth of its time is here."""
        pending, clock = self._advance_pending_us, self.clock
        truth = self._latest_truth()
        if (
            pending is not None
            and truth is not None
            and truth.timestamp_us >= pending
            and isinstance(clock, LockstepClock)
        ):
            self._advance_pending_us = None
            clock.advance(pending)

    def _catch_up(self) -> None:
        """The estimator work of the last sensor sample that the tick did not need to wait for: the
        filter predictions and fusions, then that sample's magnetometer and baro readings.

        The tick reads the output state propagated with the sample's IMU reading; the corrections
        reach the state one sample later (PX4's controllers likewise read EKF2's output predictor,
        whose corrections come from a filter running behind). The filter sees the same sequence of
        operations as with the sample's readings fed at once.
        """
        deferred = self._deferred
        if deferred is None:
            return
        self._deferred = None
        est = self.estimator
        est.run_filters()
        mag, baro = deferred
        if mag is not None:
            est.on_mag(mag)
        if baro is not None:
            est.on_baro(baro)

    # --- simulator link: send ------------------------------------------------------------------

    def _send(self, msg: object) -> None:
        if self._transport is not None:
            self._transport.sendto(self.codec.encode(msg), self._sim_addr)

    def _send_actuators(self, rotor_norm: tuple[float, float, float, float], armed: bool) -> None:
        out = ActuatorOutputs(self._sensor_time_us, rotor_norm, armed, self.config.lockstep)
        if self._transport is not None:
            self._transport.sendto(
                pack_hil_actuator_controls(self.codec, self.vehicle.frame, out), self._sim_addr
            )
        self.counters.actuator_messages += 1

    # --- state ---------------------------------------------------------------------------------

    def _latest_truth(self) -> GroundTruth | None:
        raw = self._truth_raw
        if raw is not None:
            self._truth_raw = None
            values = self.codec.unpack(HIL_STATE_QUATERNION, raw)
            if values is None:
                msg = self.codec.decode_frame(raw)  # signed, or counted as bad
                values = None if msg is None else HIL_STATE_QUATERNION.values_of(msg)
            if values is not None:
                try:
                    self._truth = hil_state_quaternion_truth(values)
                except HilDecodeError as exc:
                    self.counters.rejected_messages += 1
                    log.debug("rejected HIL_STATE_QUATERNION: %s", exc)
        return self._truth

    def _truth_state(self) -> VehicleState | None:
        truth = self._latest_truth()
        if truth is None:
            return None
        if self._truth_origin is None:
            self._truth_origin = (truth.lat_deg, truth.lon_deg, truth.alt_amsl_m)
        e, n, u = pymap3d.geodetic2enu(truth.lat_deg, truth.lon_deg, truth.alt_amsl_m, *self._truth_origin)
        return VehicleState(
            truth.timestamp_us,
            (float(e), float(n), float(u)),
            truth.vel_enu_m_s,
            truth.q_enu_flu,
            truth.rate_flu_rad_s,
        )

    def _state(self) -> VehicleState | None:
        if self.config.ground_truth:
            return self._truth_state()
        if not self._estimate_ready:
            # the full status snapshot is costly; once aligned, the estimator stays aligned until reset
            status = self.estimator.status()
            self._estimate_ready = status.attitude_initialised and status.position_initialised
            if not self._estimate_ready:
                return None
        return self.estimator.state()

    # --- control -------------------------------------------------------------------------------

    def _script_input(self, now_us: int, state: VehicleState | None) -> None:
        """Feed the scripted setpoints to the navigator as offboard setpoints (arming at the first item)."""
        if self.commander is None or state is None:
            return
        t0 = self._t0_us if self._t0_us is not None else now_us
        t_s = (now_us - t0) / 1e6
        sp = self.commander.setpoint(t_s, now_us)
        if sp is None or not self.commander.armed(t_s):
            return
        self.navigator.offboard_setpoint(OffboardTarget(now_us, pos_enu_m=sp.pos_enu_m, yaw_rad=sp.yaw_rad))
        if self.navigator.mode is not FlightMode.OFFBOARD:
            self.navigator.set_mode(FlightMode.OFFBOARD, now_us, state)
        if not self.navigator.armed:
            self.navigator.arm(now_us, state)

    def _stop_motors(self, *, idle: bool) -> None:
        self.cascade.position.reset()
        self._att_sp = None
        norm = (_IDLE_NORM,) * 4 if idle else (0.0, 0.0, 0.0, 0.0)
        self._rotor_norm = norm
        self._thrust_norm = 0.0
        self._send_actuators(norm, armed=idle)

    def _tick(self, now_us: int) -> bool:
        """One attitude-loop period: the attitude step and the actuator output.

        The position loop's work runs after the output (:meth:`_position_work`), so its attitude
        setpoint takes effect from the next period, as PX4's attitude controller flies the latest
        setpoint the position controller published. With nothing to fly yet (start, motors stopped)
        the whole position step runs first, in this period, and True is returned.
        """
        state = self._state()
        ran = False
        if self._att_sp is None or self._nav_out is None:
            self._position_step(now_us, state)
            ran = True
        self._attitude_step(now_us, state)
        return ran

    def _position_work(self, k: int, now_us: int) -> None:
        """The position loop's share of period ``k``, after the actuator output.

        With the position loop at 1/n of the attitude rate, the navigator runs in the period before
        a position period (k ≡ n − 1 mod n) and the position law in the position period (k ≡ 0):
        the two halves fill two of the windows in which the plant steps instead of overflowing one.
        The law acts on the state of its own period; the trajectory setpoint it follows is one
        attitude period older. At n = 1 both run in every period.
        """
        n = self.pos_every
        if n == 1:
            self._position_step(now_us, self._state())
        elif k % n == 0:
            self._position_law(now_us, self._state())
        elif k % n == n - 1:
            self._navigate(now_us, self._state())

    def _dt_s(self, now_us: int, last_us: int | None) -> float:
        """Time since ``last_us`` [s], the nominal position period without one, clamped (PX4 style)."""
        nominal = self.pos_every * self.period_us / 1e6
        dt = nominal if last_us is None else (now_us - last_us) / 1e6
        return min(_DT_CLAMP[1] * nominal, max(_DT_CLAMP[0] * nominal, dt))

    def _position_step(self, now_us: int, state: VehicleState | None) -> None:
        """Navigator and position law at once: the next attitude setpoint (None: the motors stop)."""
        self._navigate(now_us, state)
        self._position_law(now_us, state)

    def _navigate(self, now_us: int, state: VehicleState | None) -> None:
        """The navigator half: modes, commands and the trajectory setpoint (``_nav_out``)."""
        dt = self._dt_s(now_us, self._last_nav_us)
        self._last_nav_us = now_us
        self._script_input(now_us, state)
        spec = self._att_sp.thrust_acc_enu_m_s2[2] if self._att_sp is not None else 0.0
        out = self.navigator.update(now_us, state, dt, spec / _G)
        self._nav_out = out
        for text in out.events:
            log.info("%s", text)
            if self.ground is not None:
                self.ground.statustext(text, mavlink2.MAV_SEVERITY_INFO)
        if out.armed:
            self._armed_time_s += dt
        self._report_mission()

    def _position_law(self, now_us: int, state: VehicleState | None) -> None:
        """The position-law half: the attitude setpoint for the navigator's latest output."""
        dt = self._dt_s(now_us, self._last_pos_us)
        self._last_pos_us = now_us
        out = self._nav_out
        self._refused = False
        if out is None:
            self._att_sp = None
        elif out.attitude is not None and state is not None:
            # offboard attitude: the position loop is bypassed; collective thrust → specific thrust
            q_d, thrust_norm = out.attitude
            spec = thrust_norm * 4.0 * self.vehicle.thrust_max_per_rotor_n / self.vehicle.mass_kg
            self._att_sp = AttitudeSetpoint(now_us, q_d, (0.0, 0.0, spec))
            self._last_sp = None
        elif out.setpoint is None or state is None:
            self._att_sp = None
        else:
            self._last_sp = out.setpoint
            try:
                self._att_sp = self.cascade.update_position(out.setpoint, state, dt)
            except InvalidSetpointError as exc:
                log.error("control step refused: %s", exc)
                self._att_sp = None
                self._refused = True

    def _attitude_step(self, now_us: int, state: VehicleState | None) -> None:
        """Attitude law, mixer and the actuator output (idle or stopped rotors without a setpoint)."""
        nav = self._nav_out
        if self._att_sp is None or state is None or nav is None:
            self._stop_motors(idle=nav is not None and nav.idle and not self._refused)
            return
        try:
            cmd = self.cascade.update_attitude(self._att_sp, state)
        except (InvalidSetpointError, ValueError) as exc:
            log.error("control step refused: %s", exc)
            self._stop_motors(idle=False)
            return
        w_max = self.vehicle.rotor_speed_max_rad_s
        s = cmd.speed_rad_s
        norm = (s[0] / w_max, s[1] / w_max, s[2] / w_max, s[3] / w_max)
        self._send_actuators(norm, armed=True)
        self._rotor_norm = norm
        self._thrust_norm = sum(cmd.thrust_n) / (4.0 * self.vehicle.thrust_max_per_rotor_n)
        if self.config.log_dir is not None and self._last_sp is not None:
            self._log_row(now_us, state, self._last_sp.pos_enu_m or (math.nan, math.nan, math.nan))

    # --- ground interface hooks ----------------------------------------------------------------

    def _report_mission(self) -> None:
        """MISSION_ITEM_REACHED for finished items, MISSION_CURRENT when the item or state changes."""
        if self.executor is None or self.ground is None:
            return
        for seq in self.executor.pop_reached():
            self.ground.broadcast(self.mission_service.item_reached(seq).msg)
        seq, _, state = self.executor.current()
        if (seq, state) != self._mission_report:
            self._mission_report = (seq, state)
            self.ground.broadcast(self.mission_service.mission_current(wall_us(), mission_state=state).msg)

    def _to_local(
        self, lat_deg: float, lon_deg: float, alt_amsl_m: float
    ) -> tuple[float, float, float] | None:
        frame = self._local_frame()
        return None if frame is None else frame.geodetic_to_enu(lat_deg, lon_deg, alt_amsl_m)

    def _home_amsl(self) -> float | None:
        frame, home = self._local_frame(), self.navigator.home
        return None if frame is None or home is None else frame.enu_to_geodetic(*home.pos_enu_m)[2]

    def _on_param_change(self, name: str, value: float) -> None:  # noqa: ARG002 - every change re-reads
        self.cascade.apply_params(self.config.params)

    def _persist_params(self) -> None:
        if self.config.params_file is not None:
            save_params(self.config.params, self.config.params_file)

    def _reboot(self) -> None:
        """PREFLIGHT_REBOOT (disarmed only): a soft restart of estimator, navigator and control."""
        log.warning("reboot requested: resetting estimator, navigator and controller")
        self._deferred = None  # the deferred readings belong to the old estimate
        self.estimator.reset()
        self._estimate_ready = False
        self.navigator.reset()  # in place: the MAVLink services hold this navigator
        self.cascade = Cascade(self.vehicle, self.config.params)
        self._att_sp = None
        self._nav_out = None

    def _local_frame(self) -> LocalFrame | None:
        if self._frame is None:
            origin = self.estimator.origin_lla if not self.config.ground_truth else self._truth_origin
            if origin is not None:
                self._frame = LocalFrame(*origin)
        return self._frame

    def snapshot(self) -> TelemetrySnapshot:
        """The vehicle as telemetry reports it now."""
        now_wall = time.monotonic()
        if now_wall - self._loop_report_wall_s > 1.0:
            self._loop_report = self.health.report()
            self._loop_report_wall_s = now_wall
        nav = self.navigator
        state = self._state()
        sim_ok = not self._sim_lost and self._last_sim_wall_s is not None
        healthy = SENSOR_BITS if (state is not None and sim_ok) else 0
        t0 = self._t0_us if self._t0_us is not None else self.clock.now_us()
        used = min(1.0, self._armed_time_s / _BATTERY_ENDURANCE_S)
        qd = self._att_sp.q_enu_flu_d if self._att_sp is not None and nav.armed else None
        return TelemetrySnapshot(
            time_boot_us=max(0, self.clock.now_us() - t0),
            state=state,
            frame=self._local_frame(),
            home=nav.home,
            armed=nav.armed,
            mode=nav.mode,
            landed=nav.landed,
            gps=self._gps,
            rotor_norm=self._rotor_norm,
            airframe=self.vehicle.frame,
            setpoint=self._last_sp if nav.armed else None,
            attitude_q_enu_flu_d=qd,
            thrust_norm=self._thrust_norm,
            sensors_healthy=healthy,
            prearm_ok=state is not None and sim_ok and not nav.armed,
            battery_voltage_v=_BATTERY_FULL_V - (_BATTERY_FULL_V - _BATTERY_EMPTY_V) * used,
            battery_remaining=1.0 - used,
            loop=self._loop_report,
        )

    def _log_row(self, now_us: int, state: VehicleState, sp_pos: tuple[float, float, float]) -> None:
        self._rows.append((now_us, *state.pos_enu_m, *state.vel_enu_m_s, *state.q_enu_flu, *sp_pos))
        self._row_epoch.append(self.counters.time_restarts)

    def _logged_truth(self) -> list[tuple[float, ...]]:
        """(lat, lon, alt, qw, qx, qy, qz) of each logged row's truth: the latest truth of the row's
        timeline whose time is not after the row's (NaN where there is none). Decoded here, off the loop."""
        codec = MavlinkCodec(255, 0)
        none = (math.nan,) * 7
        by_epoch: dict[int, list[tuple[int, tuple[float, ...]]]] = {}
        for epoch, item in self._truth_log:
            truth: GroundTruth | None
            if isinstance(item, GroundTruth):
                truth = item
            else:
                values = codec.unpack(HIL_STATE_QUATERNION, item)
                try:
                    truth = None if values is None else hil_state_quaternion_truth(values)
                except HilDecodeError:
                    truth = None
            if truth is not None:
                by_epoch.setdefault(epoch, []).append(
                    (truth.timestamp_us, (truth.lat_deg, truth.lon_deg, truth.alt_amsl_m, *truth.q_enu_flu))
                )
        times: dict[int, list[int]] = {}
        for epoch, entries in by_epoch.items():
            entries.sort(key=lambda e: e[0])
            times[epoch] = [t for t, _ in entries]
        out: list[tuple[float, ...]] = []
        for row, epoch in zip(self._rows, self._row_epoch, strict=True):
            i = bisect.bisect_right(times.get(epoch, []), row[0]) - 1
            out.append(by_epoch[epoch][i][1] if i >= 0 else none)
        return out

    def _busy_poll(self, now_us: int, budget_us: int) -> None:
        """Read the simulator socket directly until the lockstep clock moves past ``now_us`` or
        ``budget_us`` passes (0: read what is there and return)."""
        sock = self._sim_sock
        if sock is None:
            return
        deadline = time.perf_counter() + budget_us * 1e-6
        recv = sock.recvfrom
        clock = self.clock
        while clock.now_us() <= now_us:
            try:
                data, addr = recv(65536)
            except BlockingIOError:
                if time.perf_counter() > deadline:
                    return
                continue
            except OSError:
                return
            self.on_sim_datagram(data, addr)

    async def _control_task(self) -> None:
        await self._first_sensor.wait()
        busy = self.config.busy_poll_us if self.config.lockstep else 0
        self._cpu_t0 = (time.process_time(), time.monotonic())
        next_us = self.clock.now_us()
        k = 0
        end_us = None if self.config.duration_s is None else round(self.config.duration_s * 1e6)
        while not self._stop.is_set():
            try:
                await self.clock.sleep_until(next_us)
            except ClockResetError:
                next_us = self.clock.now_us()
                k = 0
                continue
            now_us = self.clock.now_us()
            self.health.record(next_us, now_us)
            ran = self._tick(now_us)
            # after the output, off the critical path: the estimator's filter work, the position loop
            self._catch_up()
            if not ran:
                self._position_work(k, now_us)
            if self.ground is not None:
                self.ground.poll_if_due()  # telemetry right after a tick, never just before one
            if busy:
                # The other tasks' turn comes now, while the plant steps, not between the next sample
                # and the tick (the critical path of a lockstep step); but not when the sample is
                # already here (this period's work outlasted the plant's step), unless they have
                # waited _YIELD_MAX_S of wall time. They only serve links and timers; the flight
                # state moves with the samples alone, so when they run changes no trajectory.
                self._busy_poll(now_us, 0)
                wall_s = time.perf_counter()
                if self.clock.now_us() <= now_us or wall_s - self._yielded_s >= _YIELD_MAX_S:
                    self._yielded_s = wall_s
                    await asyncio.sleep(0)
                self._busy_poll(now_us, busy)
            k += 1
            next_us += self.period_us
            if now_us - next_us > self.period_us:  # missed whole periods: resynchronise, don't burst
                next_us = now_us + self.period_us
            if (
                end_us is not None
                and self._t0_us is not None
                and self._sensor_time_us - self._t0_us >= end_us
            ):
                self.exit_reason = "duration reached"
                self._stop.set()

    async def _heartbeat_task(self) -> None:
        while not self._stop.is_set():
            self._send(
                self.codec.mav.heartbeat_encode(
                    mavlink2.MAV_TYPE_QUADROTOR, mavlink2.MAV_AUTOPILOT_PX4, 0, 0, mavlink2.MAV_STATE_ACTIVE
                )
            )
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(self._stop.wait(), 1.0)

    async def _status_task(self) -> None:
        """One progress line per wall second (also what the integration tests watch)."""
        while not self._stop.is_set():
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(self._stop.wait(), 1.0)
            if self._t0_us is None:
                continue
            state = self._state()
            armed = self.navigator.armed
            if state is None:
                where = "no estimate"
            else:
                x, y, z = state.pos_enu_m
                where = f"pos_enu=({x:.2f}, {y:.2f}, {z:.2f}) m"
            log.info(
                "status t=%.1f s %s %s p99 %.0f µs",
                (self._sensor_time_us - self._t0_us) / 1e6,
                "armed" if armed else "disarmed",
                where,
                self.health.percentile_us(0.99),
            )

    async def _watchdog_task(self) -> None:
        while not self._stop.is_set():
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(self._stop.wait(), _WATCHDOG_PERIOD_S)
            last = self._last_sim_wall_s
            if last is None or self._sim_lost:
                continue
            silent = time.monotonic() - last
            if silent > self.config.sim_timeout_s:
                self._sim_lost = True
                self.counters.sim_losses += 1
                log.error("simulator lost: no message for %.0f ms of wall time", silent * 1000.0)

    def stop(self) -> None:
        """End the tasks (SIGINT/SIGTERM)."""
        self.exit_reason = self.exit_reason or "stopped"
        self._stop.set()
        self._first_sensor.set()
        if isinstance(self.clock, LockstepClock):
            # simulated time may never advance again (the simulator is stopping too): wake the loop
            self.clock.reset(self.clock.now_us())

    async def run(self) -> None:
        """Open the simulator link and run the tasks until stopped or the duration is reached."""
        loop = asyncio.get_running_loop()
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.setblocking(False)
        sock.bind(("127.0.0.1", 0))
        transport, _ = await loop.create_datagram_endpoint(lambda: _SimProtocol(self), sock=sock)
        self._sim_sock = sock
        self._transport = transport
        self.local_port = int(transport.get_extra_info("sockname")[1])
        if self.ground is not None:
            await self.ground.open()
        log.info(
            "simulator link 127.0.0.1:%d → %s:%d (%s clock, %d Hz attitude, %d Hz position)",
            self.local_port,
            *self._sim_addr,
            "lockstep" if self.config.lockstep else "wall",
            self.att_hz,
            self.att_hz // self.pos_every,
        )
        try:
            async with asyncio.TaskGroup() as tg:
                tg.create_task(self._control_task(), name="control")
                tg.create_task(self._heartbeat_task(), name="sim-heartbeat")
                tg.create_task(self._watchdog_task(), name="sim-watchdog")
                tg.create_task(self._status_task(), name="status")
                if self.ground is not None:
                    tg.create_task(self.ground.run(self._stop), name="ground-links")
        finally:
            transport.close()
            if self.ground is not None:
                self.ground.close()
            if isinstance(self.clock, WallClock):
                self.clock.close()
            self._write_outputs()

    # --- outputs -------------------------------------------------------------------------------

    def summary(self) -> dict[str, object]:
        """Counters and health, as written to summary.json."""
        return {
            "exit_reason": self.exit_reason,
            "sim_time_s": (self._sensor_time_us - (self._t0_us or 0)) / 1e6,
            "loop_health": asdict(self.health.report()),
            "sim_link": asdict(self.counters),
            "codec": asdict(self.codec.stats),
            "estimator_origin": self.estimator.origin_lla,
            "ground_truth_mode": self.config.ground_truth,
            "nice": os.getpriority(os.PRIO_PROCESS, 0),  # the process's niceness (autopilot --nice)
            # wall clock: how early the loop wakes before a tick at the end of the run [µs]
            "spin_margin_us": self.clock.spin.margin_us if isinstance(self.clock, WallClock) else None,
            # process CPU and wall seconds from the first simulator sample to the end of the run
            "run_cpu_s": time.process_time() - self._cpu_t0[0] if self._cpu_t0 else 0.0,
            "run_wall_s": time.monotonic() - self._cpu_t0[1] if self._cpu_t0 else 0.0,
        }

    def _write_outputs(self) -> None:
        log_dir = self.config.log_dir
        report = self.health.report()
        log.info(
            "exit (%s): %d ticks, lateness p50 %.0f µs p99 %.0f µs max %.0f µs, overruns %d; "
            "datagrams %d, bad %d, simulator losses %d",
            self.exit_reason or "?",
            report.ticks,
            report.late_p50_us,
            report.late_p99_us,
            report.late_max_us,
            report.overruns,
            self.codec.stats.datagrams_in,
            self.codec.stats.bad_datagrams,
            self.counters.sim_losses,
        )
        if log_dir is None:
            return
        log_dir.mkdir(parents=True, exist_ok=True)
        (log_dir / "summary.json").write_text(json.dumps(self.summary(), indent=2) + "\n", encoding="utf-8")
        logged = np.array(self._rows, dtype=float).reshape(-1, 14)
        truth_cols = np.array(self._logged_truth(), dtype=float).reshape(-1, 7)
        # the historical 21-column layout: state (11), truth lat/lon/alt/q (7), setpoint (3)
        rows = np.hstack([logged[:, :11], truth_cols, logged[:, 11:]])
        origin = self.estimator.origin_lla if not self.config.ground_truth else self._truth_origin
        truth_enu = np.full((len(rows), 3), math.nan)
        if origin is not None and len(rows):
            e, n, u = pymap3d.geodetic2enu(rows[:, 11], rows[:, 12], rows[:, 13], *origin)
            truth_enu = np.column_stack([e, n, u])
        header = [
            "time_us",
            "x_enu_m",
            "y_enu_m",
            "z_enu_m",
            "vx_enu_m_s",
            "vy_enu_m_s",
            "vz_enu_m_s",
            "qw",
            "qx",
            "qy",
            "qz",
            "truth_x_enu_m",
            "truth_y_enu_m",
            "truth_z_enu_m",
            "truth_qw",
            "truth_qx",
            "truth_qy",
            "truth_qz",
            "sp_x_enu_m",
            "sp_y_enu_m",
            "sp_z_enu_m",
        ]
        with (log_dir / "flight.csv").open("w", newline="", encoding="utf-8") as f:
            writer = csv.writer(f)
            writer.writerow(header)
            for row, tru in zip(rows, truth_enu, strict=True):
                writer.writerow([int(row[0]), *row[1:11], *tru, *row[14:18], *row[18:21]])
