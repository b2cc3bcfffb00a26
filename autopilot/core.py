"""The flight core: estimator, navigator, cascade and mixer as one clock-injected object, no I/O.

:class:`FlightCore` is what the autopilot process, the in-process closed loop and the tests drive. It
holds no socket, no event loop and no pymavlink; time enters as the sample times and the ``now_us``
its callers pass. One control period, in the order the callers run it:

1. :meth:`FlightCore.on_sensor` — a sensor sample (IMU, and the magnetometer and barometer when
   present); the estimator's output state moves with the IMU reading at once; its filter predictions
   and the other readings wait (:meth:`_catch_up`). :meth:`on_gps` and :meth:`on_truth` take the
   other simulator messages.
2. :meth:`FlightCore.control` — the attitude law and the mixer: the actuator outputs of this period.
   With nothing to fly yet (start, motors stopped) the whole position step runs first.
3. :meth:`FlightCore.after_output` — after the outputs are sent, while the plant steps: the estimator's
   deferred filter work, then the position loop's share of this period (the navigator in the period
   before a position period, the position law in it; its attitude setpoint flies from the next
   period, as PX4's attitude controller takes the latest setpoint the position controller published).

The navigator's events come back from :meth:`after_output` for the caller to publish; the telemetry
reads the core's state between periods.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable

from autopilot.airframe import STANDARD_GRAVITY_M_S2, Vehicle
from autopilot.battery import SimBattery
from autopilot.control.allocation import Vec4
from autopilot.control.cascade import Cascade, InvalidSetpointError
from autopilot.estimation import Estimator
from autopilot.geodesy import LocalFrame
from autopilot.messages import (
    ActuatorOutputs,
    AttitudeSetpoint,
    BaroSample,
    GpsSample,
    GroundTruth,
    ImuSample,
    MagSample,
    RotorCommand,
    TrajectorySetpoint,
    VehicleState,
)
from autopilot.nav.feasibility import fence_check
from autopilot.nav.mission import MissionStore
from autopilot.nav.mission_executor import MissionExecutor
from autopilot.nav.navigator import Navigator
from autopilot.nav.safety import Health
from autopilot.nav.types import NavOutput
from autopilot.params import ParamStore
from autopilot.rotation import Vec3
from autopilot.sensor_validity import SensorValidity
from autopilot.setpoint_script import ScriptFeeder, SetpointSource
from autopilot.truth_source import TruthSource

log = logging.getLogger("autopilot")

IDLE_NORM = 0.15  # rotor speed of an armed vehicle waiting on the ground (ω/ω_max), like PX4's idle
_G = STANDARD_GRAVITY_M_S2
_DT_CLAMP = (0.2, 5.0)  # position-loop dt is clamped to this multiple range of its nominal period (PX4 style)
_STOPPED = (0.0, 0.0, 0.0, 0.0)

RowSink = Callable[[int, VehicleState, Vec3, AttitudeSetpoint, Vec4, bool], None]
"""Receives (time [µs], state, position setpoint [m, ENU], the attitude setpoint flown, rotor outputs
ω/ω_max in seed numbering, mixer saturated) of every flown control period."""


class FlightCore:
    """One vehicle's flight software between the sensor samples and the actuator outputs.

    Args:
        vehicle: the vehicle description (mixer, rotor limits).
        params: the parameter table (gains, limits, loop rates).
        lockstep: the outputs say the controller waits for each sample (simulator lockstep).
        ground_truth: fly on the simulator's true state (:meth:`on_truth`) instead of the estimate.
        script: setpoints fed to the navigator as offboard setpoints (arming in OFFBOARD), or None.
        origin_lla: the geodetic origin of the local frame (lat, lon [deg], alt [m AMSL]), as PX4's
            ``commander set_ekf_origin`` sets it; None: the first GNSS fix (the first truth message
            in ground-truth mode).
    """

    def __init__(
        self,
        vehicle: Vehicle,
        params: ParamStore,
        *,
        lockstep: bool = True,
        ground_truth: bool = False,
        script: SetpointSource | None = None,
        origin_lla: tuple[float, float, float] | None = None,
    ) -> None:
        self.vehicle = vehicle
        self.params = params
        self.lockstep = lockstep
        self.ground_truth = ground_truth
        self.script = ScriptFeeder(script) if script is not None else None
        self.att_hz = params.get_int("LOOP_ATT_HZ")
        self.period_us = round(1e6 / self.att_hz)
        self.pos_every = max(1, round(self.att_hz / params.get_int("LOOP_POS_HZ")))
        self.estimator = Estimator()
        self._truth = TruthSource(origin_lla)
        if origin_lla is not None:
            self.estimator.set_origin(*origin_lla)
        self.cascade = Cascade(vehicle, params)
        self.navigator = Navigator(params)
        # STABILIZED's mid stick (PX4 reads MPC_THR_HOVER, or its hover-thrust estimate): this airframe's
        self.navigator.hover_thrust_norm = vehicle.weight_n / (4.0 * vehicle.thrust_max_per_rotor_n)
        self.mission_store = MissionStore()
        self.executor = MissionExecutor(self.mission_store, params, self.to_local, self.home_amsl)
        self.navigator.attach_mission(self.executor)
        commander = self.navigator.commander
        commander.load_fence = lambda fence: fence.load(self.mission_store, self.to_local)
        self.mission_store.feasible = fence_check(commander, self.to_local, self.home_amsl, params)
        self.battery = SimBattery(params)
        self.sensors_ok = True  # False from the simulator watchdog's alarm to the next sample
        self.sensor_validity = SensorValidity()  # per sensor: a usable reading lately
        self.simulator_lost = False  # lost while armed: latched until disarmed (the failsafe lands)
        self.loop_overrun = False  # the loop's owner says it overruns (a warning; arming refused)
        self._last_fix_us: int | None = None  # time of the last 3D GNSS fix [µs]
        self.output_faults = 0  # periods whose outputs were not finite in [0, 1] (stopped instead)
        self.row_sink: RowSink | None = None
        self.t0_us: int | None = None  # time of the first sample of the current timeline
        self.sensor_time_us = 0
        self.gps: GpsSample | None = None
        self.rotor_norm: tuple[float, float, float, float] = _STOPPED
        self.thrust_norm = 0.0
        self.att_sp: AttitudeSetpoint | None = None
        self.rotor_command: RotorCommand | None = None  # the mixer's last output
        self._flown: tuple[int, VehicleState, RotorCommand, Vec4, AttitudeSetpoint] | None = None
        self.last_sp: TrajectorySetpoint | None = None
        self._frame: LocalFrame | None = None
        self._estimate_ready = False
        self._nav_out: NavOutput | None = None
        self._refused = False  # the position law refused the last setpoint: rotors stop, not idle
        self._ran_position = False  # this period's control() already ran the position step
        self._k = 0  # control periods since the schedule (re)started
        self._last_pos_us: int | None = None
        self._last_nav_us: int | None = None
        # the last sample's magnetometer and baro readings while its estimator work waits for the
        # outputs to go out (None: nothing waits; see _catch_up)
        self._deferred: tuple[MagSample | None, BaroSample | None] | None = None

    # --- inputs ----------------------------------------------------------------------------------

    def on_sensor(
        self, t_us: int, imu: ImuSample | None, mag: MagSample | None, baro: BaroSample | None
    ) -> bool:
        """A sensor sample of time ``t_us`` [µs]. True: time went back (simulator restart, new timeline)."""
        self._catch_up()  # the previous sample's deferred work, if the period has not run it yet
        restarted = self.t0_us is not None and t_us < self.sensor_time_us
        if restarted:
            log.warning(
                "simulator time restarted (%.3f s → %.3f s): resetting", self.sensor_time_us / 1e6, t_us / 1e6
            )
            self.estimator.reset()
            self.sensor_validity.reset()
            self._estimate_ready = False
            self.cascade.position.reset()
            self.att_sp = None
            self.t0_us = t_us
            self._truth.new_timeline()
            self._last_fix_us = None
            # no resuming on a new timeline: arming again is the operator's
            self.navigator.commander.disarm_for("Disarmed: simulator restarted")
        self.sensors_ok = True
        self.sensor_validity.seen(t_us, imu, mag, baro)
        if imu is not None:
            self.estimator.propagate_imu(imu)
        # the filters, magnetometer and baro wait until the outputs have gone out (_catch_up)
        self._deferred = (mag, baro)
        self.sensor_time_us = t_us
        if self.t0_us is None:
            self.t0_us = t_us
        return restarted

    def on_gps(self, gps: GpsSample) -> None:
        """A GNSS fix."""
        self.gps = gps
        if gps.fix_type >= 3:
            self._last_fix_us = gps.timestamp_us
        self._catch_up()
        self.estimator.on_gps(gps)

    def on_truth(self, truth: GroundTruth, *, local: bool = False) -> None:
        """The simulator's true state (what ``ground_truth`` mode flies on). ``local``: its ``pos_enu_m``
        is in this core's local frame already (an in-process plant sharing the origin)."""
        self._truth.on_truth(truth, local=local)

    @property
    def truth(self) -> GroundTruth | None:
        """The simulator's latest true state, as received (None before the first)."""
        return self._truth.truth

    def on_simulator_lost(self) -> None:
        """The wall-clock watchdog found the simulator silent: sensors unhealthy; if armed, the failsafe
        lands when data returns (in lockstep nothing runs before)."""
        self.sensors_ok = False
        self.simulator_lost = self.navigator.armed

    def health(self, now_us: int) -> Health:  # noqa: ARG002 - the period's time; GNSS age is on the samples'
        """What the commander's checks read of this core's inputs (ages on the samples' timeline)."""
        self.simulator_lost = self.simulator_lost and self.navigator.armed
        t_us, fix, timeout_us = self.sensor_time_us, self._last_fix_us, self.params.get("EKF2_NOAID_TOUT")
        ok = self.ground_truth or (fix is not None and t_us - fix <= timeout_us)
        imu_ok = self.sensor_validity.valid(t_us).imu  # no IMU: nothing to fly on (arming refused)
        return Health(self.sensors_ok and imu_ok, self.simulator_lost, ok, True, self.battery.remaining,
                      self.loop_overrun)  # fmt: skip

    def _catch_up(self) -> None:
        """The estimator work of the last sensor sample that the outputs did not wait for: the filter
        predictions and fusions, then that sample's magnetometer and baro readings.

        The period reads the output state propagated with the sample's IMU reading; the corrections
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

    # --- one control period ----------------------------------------------------------------------

    def restart_schedule(self) -> None:
        """The control loop lost its place in time (clock reset): the next period is period 0."""
        self._k = 0

    def control(self, now_us: int) -> ActuatorOutputs:
        """The attitude law and the mixer at ``now_us`` [µs]: this period's actuator outputs.

        The position step runs after the outputs (:meth:`after_output`); with nothing to fly yet
        (start, motors stopped) it runs here first.
        """
        state = self.state()
        self._ran_position = self.att_sp is None or self._nav_out is None
        if self._ran_position:
            self._position_step(now_us, state)
        return self._attitude_step(now_us, state)

    def after_output(self, now_us: int) -> tuple[str, ...] | None:
        """The work that follows the outputs: the estimator's deferred filter work, then the position
        loop's share of this period. Returns the navigator's events (for STATUSTEXT) when the
        navigator ran in this period (an empty tuple if it had none), None when it did not.

        With the position loop at 1/n of the attitude rate, the navigator runs in the period before
        a position period (k ≡ n − 1 mod n) and the position law in the position period (k ≡ 0):
        the two halves fill two of the windows in which the plant steps instead of overflowing one.
        The law acts on the state of its own period; the trajectory setpoint it follows is one
        attitude period older. At n = 1 both run in every period.
        """
        self._record_flown()
        self._catch_up()
        events: tuple[str, ...] | None = None
        if not self._ran_position:
            n, k = self.pos_every, self._k
            if n == 1:
                events = self._position_step(now_us, self.state())
            elif k % n == 0:
                self._position_law(now_us, self.state())
            elif k % n == n - 1:
                events = self._navigate(now_us, self.state())
        elif self._nav_out is not None:
            events = self._nav_out.events
        self._k += 1
        return events

    def _dt_s(self, now_us: int, last_us: int | None) -> float:
        """Time since ``last_us`` [s], the nominal position period without one, clamped (PX4 style)."""
        nominal = self.pos_every * self.period_us / 1e6
        dt = nominal if last_us is None else (now_us - last_us) / 1e6
        return min(_DT_CLAMP[1] * nominal, max(_DT_CLAMP[0] * nominal, dt))

    def _position_step(self, now_us: int, state: VehicleState | None) -> tuple[str, ...]:
        """Navigator and position law at once: the next attitude setpoint (None: the motors stop)."""
        events = self._navigate(now_us, state)
        self._position_law(now_us, state)
        return events

    def _navigate(self, now_us: int, state: VehicleState | None) -> tuple[str, ...]:
        """The navigator half: modes, commands and the trajectory setpoint (``_nav_out``)."""
        dt = self._dt_s(now_us, self._last_nav_us)
        self._last_nav_us = now_us
        if state is not None and not all(
            map(math.isfinite, (*state.pos_enu_m, *state.vel_enu_m_s, *state.q_enu_flu))
        ):
            log.error("state not finite: the navigator has no state to fly on")  # the cascade refuses it too
            state = None
        if self.script is not None:
            self.script.feed(self.navigator, self.t0_us, now_us, state)
        spec = self.att_sp.thrust_acc_enu_m_s2[2] if self.att_sp is not None else 0.0
        nav = self.navigator
        nav.commander.health = self.health(now_us)
        out = nav.update(now_us, state, dt, spec / _G)
        self._nav_out = out
        self.battery.update(dt, armed=out.armed)
        return out.events

    def _position_law(self, now_us: int, state: VehicleState | None) -> None:
        """The position-law half: the attitude setpoint for the navigator's latest output."""
        dt = self._dt_s(now_us, self._last_pos_us)
        self._last_pos_us = now_us
        out = self._nav_out
        self._refused = False
        if out is None:
            self.att_sp = None
        elif out.attitude is not None and state is not None:
            # offboard attitude: the position loop is bypassed; collective thrust → specific thrust
            q_d, thrust_norm = out.attitude
            spec = thrust_norm * 4.0 * self.vehicle.thrust_max_per_rotor_n / self.vehicle.mass_kg
            self.att_sp = AttitudeSetpoint(now_us, q_d, (0.0, 0.0, spec))
            self.last_sp = None
        elif out.setpoint is None or state is None:
            self.att_sp = None
        else:
            self.last_sp = out.setpoint
            try:
                self.att_sp = self.cascade.update_position(out.setpoint, state, dt)
            except InvalidSetpointError as exc:
                log.error("control step refused: %s", exc)
                self.att_sp = None
                self._refused = True

    def _attitude_step(self, now_us: int, state: VehicleState | None) -> ActuatorOutputs:
        """Attitude law and mixer (idle or stopped rotors without a setpoint)."""
        nav = self._nav_out
        if self.att_sp is None or state is None or nav is None:
            return self._stop_motors(idle=nav is not None and nav.idle and not self._refused)
        try:
            cmd = self.cascade.update_attitude(self.att_sp, state)
        except (InvalidSetpointError, ValueError) as exc:
            log.error("control step refused: %s", exc)
            return self._stop_motors(idle=False)
        w_max = self.vehicle.rotor_speed_max_rad_s
        s = cmd.speed_rad_s
        a, b, c, d = s[0] / w_max, s[1] / w_max, s[2] / w_max, s[3] / w_max
        norm = (a, b, c, d)
        if not (0.0 <= a <= 1.0 and 0.0 <= b <= 1.0 and 0.0 <= c <= 1.0 and 0.0 <= d <= 1.0):
            # never out of [0, 1] and never NaN on the wire (a NaN fails every comparison)
            self.output_faults += 1
            log.error("actuator outputs %s not finite in [0, 1]: motors stopped this period", norm)
            return self._stop_motors(idle=False)
        self._flown = (now_us, state, cmd, norm, self.att_sp)  # bookkept after the outputs (_record_flown)
        return ActuatorOutputs(self.sensor_time_us, norm, True, self.lockstep)

    def _record_flown(self) -> None:
        """Keep the period just flown for telemetry and the log (after the outputs went out)."""
        flown = self._flown
        if flown is None:
            return
        self._flown = None
        now_us, state, cmd, norm, att_sp = flown
        self.rotor_command = cmd
        self.rotor_norm = norm
        self.thrust_norm = sum(cmd.thrust_n) / (4.0 * self.vehicle.thrust_max_per_rotor_n)
        if self.row_sink is not None and self.last_sp is not None:
            sp_pos = self.last_sp.pos_enu_m or (math.nan, math.nan, math.nan)
            self.row_sink(now_us, state, sp_pos, att_sp, norm, cmd.saturated)

    def _stop_motors(self, *, idle: bool) -> ActuatorOutputs:
        self.cascade.position.reset()
        self.att_sp = None
        self.rotor_command = None
        self._flown = None
        norm = (IDLE_NORM,) * 4 if idle else _STOPPED
        self.rotor_norm = norm
        self.thrust_norm = 0.0
        return ActuatorOutputs(self.sensor_time_us, norm, idle, self.lockstep)

    # --- what the rest reads ---------------------------------------------------------------------

    def state(self) -> VehicleState | None:
        """The state flown on: the estimate once aligned (the truth in ground-truth mode); None before."""
        if self.ground_truth:
            return self._truth.state()
        if not self._estimate_ready:
            # the full status snapshot is costly; once aligned, the estimator stays aligned until reset
            status = self.estimator.status()
            self._estimate_ready = status.attitude_initialised and status.position_initialised
            if not self._estimate_ready:
                return None
        return self.estimator.state()

    @property
    def origin_lla(self) -> tuple[float, float, float] | None:
        """Geodetic origin (lat [deg], lon [deg], alt [m AMSL]) of the local frame, once known."""
        return self._truth.origin_lla if self.ground_truth else self.estimator.origin_lla

    def local_frame(self) -> LocalFrame | None:
        """The geodetic frame of the local origin (None until the origin is known)."""
        if self._frame is None:
            origin = self.origin_lla
            if origin is not None:
                self._frame = LocalFrame(*origin)
        return self._frame

    def to_local(self, lat_deg: float, lon_deg: float, alt_amsl_m: float) -> Vec3 | None:
        """ENU position [m] of a geodetic point, once the origin is known."""
        frame = self.local_frame()
        return None if frame is None else frame.geodetic_to_enu(lat_deg, lon_deg, alt_amsl_m)

    def home_amsl(self) -> float | None:
        """Home altitude [m AMSL], once home and the origin are known."""
        frame, home = self.local_frame(), self.navigator.home
        return None if frame is None or home is None else frame.enu_to_geodetic(*home.pos_enu_m)[2]

    def time_boot_us(self, now_us: int) -> int:
        """Time since the first sample of this timeline [µs] (0 before it)."""
        return max(0, now_us - (self.t0_us if self.t0_us is not None else now_us))

    @property
    def sim_time_s(self) -> float:
        """Simulated time from the first to the latest sample [s]."""
        return (self.sensor_time_us - (self.t0_us or 0)) / 1e6

    # --- commands from outside the periods -------------------------------------------------------

    def apply_params(self) -> None:
        """Re-read gains and limits after a parameter change (integrators kept)."""
        self.cascade.apply_params(self.params)

    def reboot(self) -> None:
        """PREFLIGHT_REBOOT (disarmed only): a soft restart of estimator, navigator and control."""
        log.warning("reboot requested: resetting estimator, navigator and controller")
        self._deferred = None  # the deferred readings belong to the old estimate
        self.estimator.reset()
        self._estimate_ready = False
        self.battery.reset()
        self._last_fix_us = None
        self.navigator.reset()  # in place: the MAVLink services hold this navigator
        self.cascade = Cascade(self.vehicle, self.params)
        self.att_sp = None
        self._nav_out = None
