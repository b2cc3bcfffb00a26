"""The flight-controller process: asyncio tasks wired around the flight core.

:class:`FlightController` builds the pieces and runs one :class:`asyncio.TaskGroup`:

* ``control`` — the control loop at ``LOOP_ATT_HZ``. It sleeps on the injected clock (in lockstep the
  simulator's HIL_SENSOR time wakes it, in wall mode a timerfd does), records the tick's lateness
  (:class:`~autopilot.health.LoopHealth`), runs :meth:`FlightCore.control` and sends the actuator
  outputs, then :meth:`FlightCore.after_output` (the estimator's filter work and the position loop:
  in lockstep they overlap the plant's step), publishes the navigator's events and polls the ground
  links' telemetry;
* ``sim-heartbeat`` and ``sim-watchdog`` — :class:`~autopilot.mavlink.simlink.SimLink`'s;
* ``status`` — one progress line per wall second (what the integration tests watch);
* ``ground-links`` — :class:`~autopilot.mavlink.ground.GroundInterface` (MAVLink to GCS and API).

Sensor datagrams are handled in the simulator link's datagram callback, so the core has the sample of
time t before the control period of time t runs. No threads.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import os
import time
from dataclasses import asdict

from autopilot.app_config import AppConfig
from autopilot.clock import ClockResetError, LockstepClock, WallClock
from autopilot.core import FlightCore
from autopilot.flight_log import FlightLog
from autopilot.health import LoopHealth, PaceLateness
from autopilot.mavlink.codec import MavlinkCodec
from autopilot.mavlink.commands.failure import attach_failures
from autopilot.mavlink.encoders import event_severity
from autopilot.mavlink.ground import GroundInterface, wall_us
from autopilot.mavlink.mission_service import MissionService
from autopilot.mavlink.params_service import ParamService
from autopilot.mavlink.signing import Signing
from autopilot.mavlink.simlink import SimLink
from autopilot.mavlink.telemetry import TelemetrySnapshot, snapshot_of
from autopilot.mavlink.vehicle import VehicleService
from autopilot.params import ParamStore, save_params
from autopilot.setpoint_script import SetpointScript, SetpointSource

log = logging.getLogger("autopilot")

__all__ = ["AppConfig", "FlightController", "loop_wall_clock"]

_YIELD_MAX_S = 0.001  # lockstep with busy polling: the event loop runs at least this often [s, wall]


def loop_wall_clock(params: ParamStore, period_us: int) -> WallClock:
    """The control loop's wall clock: its early wake-up adapts to this machine's timer delays from
    ``LOOP_SPIN_US`` up to ``LOOP_SPIN_MAX_US``, at most a whole period (then the loop no longer
    sleeps; see :class:`autopilot.clock.SpinMargin`). ``period_us``: the loop period [µs]."""
    return WallClock(
        spin_us=params.get_int("LOOP_SPIN_US"),
        spin_max_us=min(params.get_int("LOOP_SPIN_MAX_US"), period_us),
    )


class FlightController:
    """The autopilot process: the flight core, its clock, the simulator link and the ground links."""

    def __init__(self, config: AppConfig) -> None:
        self.config = config
        p = config.params
        sysid = 1 + config.instance
        script: SetpointSource | None = SetpointScript(config.script) if config.script else config.trajectory
        self.core = FlightCore(
            config.vehicle,
            p,
            lockstep=config.lockstep,
            ground_truth=config.ground_truth,
            script=script,
            origin_lla=config.origin_lla,
        )
        self.core.navigator.commander.link_clock = wall_us  # the ground station's time is the wall's
        self.clock: LockstepClock | WallClock = (
            LockstepClock() if config.lockstep else loop_wall_clock(p, self.core.period_us)
        )
        self.health = LoopHealth(self.core.period_us)
        # lockstep paced by the plant: the ticks' lateness against that multiple of real time
        paced = config.lockstep and config.pace_factor > 0.0
        self.pace = PaceLateness(config.pace_factor, self.core.period_us) if paced else None
        # the same two from a moment chosen from outside on (SIGUSR1: a benchmark's measured window)
        self.window: tuple[LoopHealth, LoopHealth | None] | None = None
        self.flight_log = FlightLog() if config.log_dir is not None else None
        if self.flight_log is not None:
            self.core.row_sink = self.flight_log.record
        self.sim = SimLink(
            self.core,
            self.clock,
            system_id=sysid,
            sim_addr=(config.sim_host, config.sim_port),
            ground_truth=config.ground_truth,
            flight_log=self.flight_log,
            sim_timeout_s=config.sim_timeout_s,
        )
        self.sim.on_lost = lambda: self._publish(("Simulator lost: sensors timed out",))
        self.exit_reason = ""
        self._stop = asyncio.Event()
        self._loop_report = self.health.report()
        self._loop_report_wall_s = 0.0
        self._mission_report: tuple[int, int] | None = None
        self._cpu_t0: tuple[float, float] | None = None
        self._yielded_s = 0.0  # perf_counter() of the control task's last yield (busy polling)
        self.ground: GroundInterface | None = None
        if config.links:
            self.params_service = ParamService(
                p,
                MavlinkCodec(sysid, 1),
                system_id=sysid,
                on_change=lambda _name, _value: self.core.apply_params(),
                persist=self._persist_params,
            )
            self.mission_service = MissionService(
                self.core.mission_store, MavlinkCodec(sysid, 1), system_id=sysid
            )
            self.ground = GroundInterface(
                config.links,
                system_id=sysid,
                vehicle_service=lambda codec: VehicleService(
                    codec,
                    system_id=sysid,
                    navigator=self.core.navigator,
                    snapshot=self.snapshot,
                    state=self.core.state,
                    clock_us=self.clock.now_us,
                    on_reboot=self.core.reboot,
                    mission_current=lambda: self.mission_service.mission_current(wall_us()).msg,
                ),
                shared_services=(self.params_service, self.mission_service),
                signing=Signing(config.signing_key),
            )
            attach_failures(self.ground, self.sim.inject_failure, self.core.battery)

    # --- what the ground links read --------------------------------------------------------------

    def snapshot(self) -> TelemetrySnapshot:
        """The vehicle as telemetry reports it now."""
        now_wall = time.monotonic()
        if now_wall - self._loop_report_wall_s > 1.0:  # the histogram's percentiles cost: once a second
            last, self._loop_report = self._loop_report, self.health.report()
            self._loop_report_wall_s = now_wall
            # on the wall clock, over 10 % of last second's ticks late by a period (the loop cannot keep
            # up, PX4's COM_CPU_MAX analogue): a warning, and no arming
            ticks, late = self._loop_report.ticks - last.ticks, self._loop_report.overruns - last.overruns
            self.core.loop_overrun = not self.config.lockstep and ticks > 0 and late > 0.1 * ticks
        return snapshot_of(
            self.core, now_us=self.clock.now_us(), sim_healthy=self.sim.healthy, loop=self._loop_report
        )

    def _persist_params(self) -> None:
        if self.config.params_file is not None:
            save_params(self.config.params, self.config.params_file)

    def _publish(self, events: tuple[str, ...]) -> None:
        """The navigator's events as log lines and STATUSTEXT; mission progress after a navigator run."""
        for text in events:
            log.info("%s [t=%.3f s]", text, self.core.sim_time_s)
            if self.ground is not None:
                self.ground.statustext(text, event_severity(text))
        if self.ground is None:
            return
        executor = self.core.executor
        for seq in executor.pop_reached():
            self.ground.broadcast(self.mission_service.item_reached(seq).msg)
        seq, _, state = executor.current()
        if (seq, state) != self._mission_report:
            self._mission_report = (seq, state)
            self.ground.broadcast(self.mission_service.mission_current(wall_us(), mission_state=state).msg)

    # --- tasks -----------------------------------------------------------------------------------

    async def _control_task(self) -> None:
        await self.sim.first_sensor.wait()
        core, clock, sim = self.core, self.clock, self.sim
        busy = self.config.busy_poll_us if self.config.lockstep else 0
        self._cpu_t0 = (time.process_time(), time.monotonic())
        period_us = core.period_us
        next_us = clock.now_us()
        end_us = None if self.config.duration_s is None else round(self.config.duration_s * 1e6)
        while not self._stop.is_set():
            try:
                await clock.sleep_until(next_us)
            except ClockResetError:
                next_us = clock.now_us()
                core.restart_schedule()
                if self.pace is not None:
                    self.pace.restart()
                continue
            now_us = clock.now_us()
            self.health.record(next_us, now_us)
            window = self.window
            if window is not None:
                window[0].record(next_us, now_us)
            late_us = now_us - next_us
            if self.pace is not None:
                wall_now_us = time.monotonic_ns() // 1000
                due_us = self.pace.record(now_us, wall_now_us)
                late_us = wall_now_us - due_us  # paced lockstep: late against F x real time
                if window is not None and window[1] is not None:
                    window[1].record(due_us, wall_now_us)
            if self.flight_log is not None:
                self.flight_log.late_us = float(late_us)
            sim.send_actuators(core.control(now_us))
            # after the output, off the critical path: the estimator's filter work, the position loop
            events = core.after_output(now_us)
            if events is not None:
                self._publish(events)
            if self.ground is not None:
                self.ground.poll_if_due()  # telemetry right after a tick, never just before one
            if busy:
                # The other tasks' turn comes now, while the plant steps, not between the next sample
                # and the tick (the critical path of a lockstep step); but not when the sample is
                # already here (this period's work outlasted the plant's step), unless they have
                # waited _YIELD_MAX_S of wall time. They only serve links and timers; the flight
                # state moves with the samples alone, so when they run changes no trajectory.
                sim.busy_poll(now_us, 0)
                wall_s = time.perf_counter()
                if clock.now_us() <= now_us or wall_s - self._yielded_s >= _YIELD_MAX_S:
                    self._yielded_s = wall_s
                    await asyncio.sleep(0)
                sim.busy_poll(now_us, busy)
            next_us += period_us
            if now_us - next_us > period_us:  # missed whole periods: resynchronise, don't burst
                next_us = now_us + period_us
            if end_us is not None and core.t0_us is not None and core.sensor_time_us - core.t0_us >= end_us:
                self.exit_reason = "duration reached"
                self._stop.set()

    async def _status_task(self) -> None:
        """One progress line per wall second (also what the integration tests watch)."""
        while not self._stop.is_set():
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(self._stop.wait(), 1.0)
            if self.core.t0_us is None:
                continue
            state = self.core.state()
            if state is None:
                where = "no estimate"
            else:
                x, y, z = state.pos_enu_m
                where = f"pos_enu=({x:.2f}, {y:.2f}, {z:.2f}) m"
            log.info(
                "status t=%.1f s %s %s p99 %.0f µs",
                self.core.sim_time_s,
                "armed" if self.core.navigator.armed else "disarmed",
                where,
                self.health.percentile_us(0.99),
            )

    def start_window(self) -> None:
        """Measure the loop's lateness afresh from now on as well (SIGUSR1; a later call restarts it):
        summary.json's ``*_window`` figures, e.g. a fleet's steady state without its start-up."""
        period = self.core.period_us
        self.window = (LoopHealth(period), LoopHealth(period) if self.pace is not None else None)
        log.info("lateness window started [t=%.3f s]", self.core.sim_time_s)

    def stop(self) -> None:
        """End the tasks (SIGINT/SIGTERM)."""
        self.exit_reason = self.exit_reason or "stopped"
        self._stop.set()
        self.sim.first_sensor.set()
        if isinstance(self.clock, LockstepClock):
            # simulated time may never advance again (the simulator is stopping too): wake the loop
            self.clock.reset(self.clock.now_us())

    async def run(self) -> None:
        """Open the links and run the tasks until stopped or the duration is reached."""
        local_port = await self.sim.open()
        if self.ground is not None:
            await self.ground.open()
        log.info(
            "simulator link 127.0.0.1:%d → %s:%d (%s clock, %d Hz attitude, %d Hz position)",
            local_port,
            *self.sim.sim_addr,
            "lockstep" if self.config.lockstep else "wall",
            self.core.att_hz,
            self.core.att_hz // self.core.pos_every,
        )
        try:
            async with asyncio.TaskGroup() as tg:
                tg.create_task(self._control_task(), name="control")
                tg.create_task(self.sim.heartbeat_task(self._stop), name="sim-heartbeat")
                tg.create_task(self.sim.watchdog_task(self._stop), name="sim-watchdog")
                tg.create_task(self._status_task(), name="status")
                if self.ground is not None:
                    tg.create_task(self.ground.run(self._stop), name="ground-links")
        finally:
            self.sim.close()
            if self.ground is not None:
                self.ground.close()
            if isinstance(self.clock, WallClock):
                self.clock.close()
            self._write_outputs()

    # --- outputs ---------------------------------------------------------------------------------

    def summary(self) -> dict[str, object]:
        """Counters and health, as written to summary.json."""
        cpu0 = self._cpu_t0
        return {
            "exit_reason": self.exit_reason,
            "sim_time_s": self.core.sim_time_s,
            "loop_health": asdict(self.health.report()),
            # lockstep at --pace-factor F: the same ticks against F x real time (None otherwise)
            "pace_health": asdict(self.pace.health.report()) if self.pace is not None else None,
            # both since start_window() (SIGUSR1), None without one
            "loop_health_window": asdict(self.window[0].report()) if self.window else None,
            "pace_health_window": (
                asdict(self.window[1].report()) if self.window and self.window[1] is not None else None
            ),
            "sim_link": asdict(self.sim.counters),
            "codec": asdict(self.sim.codec.stats),
            # per ground link: datagrams, refused frames by kind, texts dropped by the rate limit,
            # commands handled
            "ground_links": {
                link.config.name: {
                    **asdict(link.codec.stats),
                    "statustexts_dropped": link.statustexts_dropped,
                    "commands_handled": service.commands_handled,
                }
                for link, service in (
                    zip(self.ground.links, self.ground.vehicle_services, strict=True) if self.ground else ()
                )
            },
            "signing": asdict(self.ground.signing.counters) if self.ground is not None else None,
            "output_faults": self.core.output_faults,
            # stick messages (MANUAL_CONTROL, RC_CHANNELS_OVERRIDE) taken and refused, all links
            "manual_control": {
                "accepted": self.core.navigator.manual.accepted,
                "rejected": self.core.navigator.manual.rejected,
            },
            "estimator_origin": self.core.estimator.origin_lla,
            "ground_truth_mode": self.config.ground_truth,
            "nice": os.getpriority(os.PRIO_PROCESS, 0),  # the process's niceness (autopilot --nice)
            # wall clock: how early the loop wakes before a tick at the end of the run [µs]
            "spin_margin_us": self.clock.spin.margin_us if isinstance(self.clock, WallClock) else None,
            # process CPU and wall seconds from the first simulator sample to the end of the run
            "run_cpu_s": time.process_time() - cpu0[0] if cpu0 else 0.0,
            "run_wall_s": time.monotonic() - cpu0[1] if cpu0 else 0.0,
        }

    def _write_outputs(self) -> None:
        report, stats = self.health.report(), self.sim.codec.stats
        log.info(
            "exit (%s): %d ticks, lateness p50 %.0f µs p99 %.0f µs max %.0f µs, overruns %d; "
            "datagrams %d, bad %d, simulator losses %d",
            self.exit_reason or "?",
            report.ticks,
            report.late_p50_us,
            report.late_p99_us,
            report.late_max_us,
            report.overruns,
            stats.datagrams_in,
            stats.bad_datagrams,
            self.sim.counters.sim_losses,
        )
        if self.config.log_dir is not None and self.flight_log is not None:
            self.flight_log.write(self.config.log_dir, self.summary(), self.core.origin_lla)
