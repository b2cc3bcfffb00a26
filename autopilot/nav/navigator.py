"""The navigator: the flight modes and what they fly (pure, clock-injected).

It holds the current :class:`FlightMode`, takes the mode commands the MAVLink edge decodes (mode
changes, takeoff, land, RTL, reposition, speed, offboard setpoints) and turns the current mode into
a smoothed :class:`~autopilot.messages.TrajectorySetpoint` for the cascade every position-loop
period. Whether the vehicle may fly (arming, home, landed state, automatic disarms) is the
:class:`~autopilot.nav.commander.Commander`'s, asked first each period; what each mode flies is in
:mod:`autopilot.nav.modes`, one module per mode:

* ``AUTO_LOITER`` — :mod:`~autopilot.nav.modes.hold`;
* ``POSCTL``, ``ALTCTL``, ``STABILIZED`` — :mod:`~autopilot.nav.modes.manual` (the sticks, through
  :class:`~autopilot.nav.pilot.Pilot`: their age, the manual checks, the pilot's takeover);
* ``AUTO_TAKEOFF`` — :mod:`~autopilot.nav.modes.takeoff`;
* ``AUTO_LAND`` — :mod:`~autopilot.nav.modes.land`;
* ``AUTO_RTL`` — :mod:`~autopilot.nav.modes.rtl`;
* ``AUTO_MISSION`` — :mod:`~autopilot.nav.modes.mission` (executor attached with
  :meth:`Navigator.attach_mission`);
* ``OFFBOARD`` — :mod:`~autopilot.nav.modes.offboard`.

A failsafe (the commander's :attr:`~autopilot.nav.commander.Commander.decision`) flies Hold, Return
or Land in place of the operator's mode, as PX4's navigator flies the failsafe's nav state: the mode
reported is the one flown, and the operator's (:attr:`Navigator.user_mode`) resumes when the failsafe
clears by its condition (offboard setpoints back, a link back during the hold delay). An operator's
mode change takes over from a failsafe that allows it.

It never touches MAVLink, sockets or a clock: time is ``now_us`` from the caller.
"""

from __future__ import annotations

import math

from autopilot.messages import TrajectorySetpoint, VehicleState
from autopilot.nav.commander import Commander, Readiness
from autopilot.nav.failsafe import Action
from autopilot.nav.guidance import Guidance
from autopilot.nav.manual_input import ManualControl, ManualInput
from autopilot.nav.modes.base import Mode
from autopilot.nav.modes.hold import HoldMode
from autopilot.nav.modes.land import LandMode
from autopilot.nav.modes.manual import AltitudeStickMode, AttitudeStickMode, PositionStickMode
from autopilot.nav.modes.mission import MissionMode
from autopilot.nav.modes.offboard import OffboardMode
from autopilot.nav.modes.rtl import RtlMode
from autopilot.nav.modes.takeoff import TakeoffMode
from autopilot.nav.pilot import Pilot
from autopilot.nav.types import (
    ACCEPTED,
    MANUAL_MODES,
    Events,
    FlightMode,
    Home,
    LandedState,
    MissionRunner,
    NavOutput,
    OffboardTarget,
    Outcome,
    Result,
)
from autopilot.params import ParamStore
from autopilot.rotation import Quat, Vec3, wrap_pi


class Navigator:
    """The flight modes of one vehicle, and the commander they fly under.

    Args:
        params: the parameter table.
    """

    def __init__(self, params: ParamStore) -> None:
        self.params = params
        self.events = Events()  # the commander's and the navigator's, in order
        self.commander = Commander(params, self.events)
        self.commander.bind(self)
        self.pilot = Pilot(params)
        self.hover_thrust_norm = 0.5  # collective thrust [fraction of full] that hovers (the core sets it)
        self._start()

    def _start(self) -> None:
        self.mode = FlightMode.AUTO_LOITER
        self._fs_action = Action.NONE  # the failsafe action being flown
        self._resume: FlightMode | None = None  # the operator's mode while a failsafe flies another
        self.guidance = Guidance(self.params)
        self.hold_mode = HoldMode(self)
        self.takeoff_mode = TakeoffMode(self)
        self.land_mode = LandMode(self)
        self.rtl_mode = RtlMode(self)
        self.mission_mode = MissionMode(self)
        self.offboard_mode = OffboardMode(self)
        self.position_sticks = PositionStickMode(self)
        self.attitude_sticks = AttitudeStickMode(self)
        self._modes: dict[FlightMode, Mode] = {
            FlightMode.POSCTL: self.position_sticks,
            FlightMode.ALTCTL: AltitudeStickMode(self),
            FlightMode.STABILIZED: self.attitude_sticks,
            FlightMode.AUTO_LOITER: self.hold_mode,
            FlightMode.AUTO_TAKEOFF: self.takeoff_mode,
            FlightMode.AUTO_LAND: self.land_mode,
            FlightMode.AUTO_RTL: self.rtl_mode,
            FlightMode.AUTO_MISSION: self.mission_mode,
            FlightMode.OFFBOARD: self.offboard_mode,
        }

    def reset(self) -> None:
        """Back to the state after construction (PREFLIGHT_REBOOT), commander included; the mission
        runner stays attached."""
        runner = self.mission_mode.runner
        self.commander.reset()  # in place: the MAVLink services hold it
        self.events.drain()
        self._start()
        self.mission_mode.runner = runner

    def attach_mission(self, runner: MissionRunner) -> None:
        """Let AUTO.MISSION run ``runner``."""
        self.mission_mode.runner = runner

    # --- what the commander asks (ArmingListener) ------------------------------------------------

    def arming_refusal(self, now_us: int) -> Outcome | None:
        """Why the current mode cannot be armed in at ``now_us`` [µs], or None."""
        if self.mode is FlightMode.OFFBOARD and self.offboard_mode.target is None:
            return Outcome(Result.TEMPORARILY_REJECTED, "Arming denied: offboard mode without setpoints")
        if self.mode is FlightMode.AUTO_MISSION and not self.mission_mode.available():
            return Outcome(Result.TEMPORARILY_REJECTED, "Arming denied: no valid mission")
        return self.pilot.arming_refusal(self.mode, self.commander.link_now_us(now_us))

    def takeoff_requested(self, now_us: int) -> bool:
        """On the ground in a manual mode, the sticks ask to take off."""
        return self.pilot.takeoff_requested(self.mode, self.commander.link_now_us(now_us))

    def manual_lost(self, now_us: int) -> bool:
        """Stick input came once and stopped for ``COM_RC_LOSS_T``."""
        return self.pilot.lost(self.commander.link_now_us(now_us))

    # --- stick input -----------------------------------------------------------------------------

    @property
    def manual(self) -> ManualControl:
        """The latest stick reading and its counters."""
        return self.pilot.input

    def sticks(self, now_us: int) -> ManualInput | None:
        """The fresh stick reading at ``now_us`` [µs] (on the ground link's clock), or None."""
        return self.pilot.sticks(self.commander.link_now_us(now_us))

    def on_armed(self, state: VehicleState) -> None:
        """Arming: the trajectory starts at the vehicle, at rest."""
        self.guidance.start(state)

    @property
    def user_mode(self) -> FlightMode:
        """The mode the operator chose (the one flown unless a failsafe acts)."""
        return self._resume if self._resume is not None else self.mode

    def offboard_lost(self, now_us: int) -> bool:
        """The operator chose OFFBOARD and its setpoints are older than ``COM_OF_LOSS_T``."""
        return self.user_mode is FlightMode.OFFBOARD and not self.offboard_mode.fresh(now_us)

    def on_disarmed(self) -> None:
        """Disarming: no trajectory; the modes that end on the ground give way to AUTO.LOITER."""
        if self._resume is not None:
            self.mode = self._resume if self._resume is not FlightMode.OFFBOARD else FlightMode.AUTO_LOITER
        self._resume = None
        self._fs_action = Action.NONE
        self.guidance.smoother = None
        if self.mode is not FlightMode.OFFBOARD:
            self.offboard_mode.target = None
        if self.mode in (FlightMode.AUTO_LAND, FlightMode.AUTO_RTL, FlightMode.AUTO_TAKEOFF):
            self.mode = FlightMode.AUTO_LOITER

    # --- state the edge reads --------------------------------------------------------------------

    @property
    def armed(self) -> bool:
        """The commander's arming state."""
        return self.commander.armed

    @property
    def home(self) -> Home | None:
        """The commander's home."""
        return self.commander.home

    @property
    def landed(self) -> LandedState:
        """The commander's landed state."""
        return self.commander.landed

    def takeoff_progress(self) -> int:
        """Climb progress of AUTO.TAKEOFF in percent (for COMMAND_ACK IN_PROGRESS)."""
        return self.takeoff_mode.progress()

    # --- commands --------------------------------------------------------------------------------

    def set_mode(self, mode: FlightMode, now_us: int, state: VehicleState | None) -> Outcome:
        """Switch flight mode (DO_SET_MODE)."""
        taken = self._take_over()
        if taken is not None:
            return taken
        if mode is self.mode:
            return ACCEPTED
        refusal = self.pilot.mode_refusal(mode, self.commander.link_now_us(now_us))
        if refusal is not None:
            return refusal
        if mode is FlightMode.OFFBOARD:
            if not self.offboard_mode.fresh(now_us):
                return Outcome(Result.TEMPORARILY_REJECTED, "Offboard denied: no recent setpoint")
        elif mode is FlightMode.AUTO_MISSION:
            runner = self.mission_mode.runner
            if runner is None or not runner.has_mission():
                return Outcome(Result.DENIED, "Mission denied: no valid mission")
            if self.commander.armed and state is not None:
                started = runner.start(now_us, state)
                if not started.ok:
                    return started
        elif mode is FlightMode.AUTO_TAKEOFF:
            return self.takeoff(now_us, state, None)
        elif mode is FlightMode.AUTO_LAND:
            return self.land(now_us, state)
        elif mode is FlightMode.AUTO_RTL:
            return self.rtl(now_us, state)
        if state is not None:
            self.guidance.hold_here(state)
        if self.mode is FlightMode.AUTO_MISSION and self.mission_mode.runner is not None:
            self.mission_mode.runner.pause()
        self.mode = mode
        self.events.add(f"Mode {mode.value}")
        return ACCEPTED

    def takeoff(
        self,
        now_us: int,
        state: VehicleState | None,
        altitude_above_home_m: float | None,
    ) -> Outcome:
        """AUTO.TAKEOFF to ``altitude_above_home_m`` (None or NaN: ``MIS_TAKEOFF_ALT``)."""
        return self._take_over() or self.takeoff_mode.enter(state, altitude_above_home_m)

    def land(self, now_us: int, state: VehicleState | None) -> Outcome:
        """AUTO.LAND where the vehicle is."""
        return self._take_over() or self.land_mode.enter(state)

    def rtl(self, now_us: int, state: VehicleState | None) -> Outcome:
        """AUTO.RTL: climb, return, descend, land."""
        return self._take_over() or self.rtl_mode.enter()

    def reposition(
        self, now_us: int, state: VehicleState | None, target_enu_m: Vec3, yaw_rad: float | None
    ) -> Outcome:
        """DO_REPOSITION: hold at a new point (AUTO.LOITER)."""
        if not self.commander.armed or not self.commander.in_air:
            return Outcome(Result.TEMPORARILY_REJECTED, "Reposition denied: take off first")
        if not all(math.isfinite(c) for c in target_enu_m):
            return Outcome(Result.DENIED, "Reposition denied: target not finite")
        taken = self._take_over()
        if taken is not None:
            return taken
        self.guidance.hold = target_enu_m
        if yaw_rad is not None and math.isfinite(yaw_rad):
            self.guidance.hold_yaw = wrap_pi(yaw_rad)
        self.mode = FlightMode.AUTO_LOITER
        return ACCEPTED

    def change_speed(self, speed_m_s: float) -> Outcome:
        """DO_CHANGE_SPEED (horizontal); −1 or NaN restores ``MPC_XY_CRUISE``."""
        if not math.isfinite(speed_m_s) or speed_m_s < 0.0:
            self.guidance.speed_override = None
            return ACCEPTED
        if not 0.1 <= speed_m_s <= self.params.get("MPC_XY_VEL_MAX"):
            return Outcome(Result.DENIED, f"Speed {speed_m_s:g} m/s out of range")
        self.guidance.speed_override = speed_m_s
        return ACCEPTED

    def _take_over(self) -> Outcome | None:
        """An operator's mode command: refused (the Outcome) while the failsafe in force forbids it;
        else the failsafe actions that a mode change clears end, and the operator's mode flies."""
        fs = self.commander.failsafe
        if not fs.user_may_change_mode():
            return Outcome(Result.TEMPORARILY_REJECTED, "Mode change denied: failsafe in force")
        if fs.active:
            for text in fs.on_user_mode_change():
                self.events.add(text)
            self.commander.decision = fs.decision
        self._resume = None  # the operator's choice replaces the mode a failsafe would resume
        if fs.decision.action is Action.NONE:
            self._fs_action = Action.NONE
        return None

    def _apply_failsafe(self, now_us: int, state: VehicleState) -> None:
        """Fly the commander's failsafe decision: enter its mode when it changes, resume the
        operator's mode when it ends."""
        action = self.commander.decision.action
        if action not in (Action.HOLD, Action.RTL, Action.LAND, Action.DESCEND):
            action = Action.NONE  # Disarm and Terminate act in the commander; Warn flies nothing
        if action is self._fs_action:
            return
        previous, self._fs_action = self._fs_action, action
        if action is Action.NONE:
            self._resume_user_mode(now_us, state)
            return
        if previous is Action.NONE:
            self._resume = self.mode
            if self.mode is FlightMode.AUTO_MISSION and self.mission_mode.runner is not None:
                self.mission_mode.runner.pause()
        if action is Action.HOLD:
            self.guidance.hold_here(state)
            self.mode = FlightMode.AUTO_LOITER
        elif action is Action.RTL and self.mode is not FlightMode.AUTO_RTL:
            if not self.rtl_mode.enter().ok:
                self.land_mode.enter(state)
        elif action in (Action.LAND, Action.DESCEND) and self.mode is not FlightMode.AUTO_LAND:
            self.land_mode.enter(state)

    def _pilot_takeover(self, now_us: int, state: VehicleState) -> None:
        """Sticks moved during a failsafe's hold delay: the pilot takes over in POSCTL (PX4)."""
        link_now_us = self.commander.link_now_us(now_us)
        if not self.commander.decision.delaying or not self.pilot.takes_over(link_now_us):
            return
        if self._take_over() is None:
            self.guidance.hold_here(state)
            self.mode = FlightMode.POSCTL
            self.events.add("Pilot took over: POSCTL")

    def _resume_user_mode(self, now_us: int, state: VehicleState) -> None:
        resume, self._resume = self._resume, None
        if resume is None or resume is self.mode:
            return
        if resume is FlightMode.OFFBOARD and self.offboard_mode.fresh(now_us):
            self.mode = resume
        elif resume is FlightMode.AUTO_MISSION and self.mission_mode.runner is not None:
            if self.mission_mode.runner.start(now_us, state).ok:
                self.mode = resume
        elif resume is FlightMode.AUTO_RTL:
            self.rtl_mode.enter()
        elif resume is FlightMode.AUTO_LAND:
            self.land_mode.enter(state)
        elif resume in MANUAL_MODES:
            self.mode = resume
        else:
            return  # takeoff or loiter: keep holding where the failsafe held
        self.events.add(f"Failsafe over: {self.mode.value}")

    def offboard_setpoint(self, target: OffboardTarget) -> None:
        """A new external setpoint (any time; used in OFFBOARD)."""
        self.offboard_mode.target = target

    # --- each position-loop period ---------------------------------------------------------------

    def update(
        self, now_us: int, state: VehicleState | None, dt_s: float, thrust_fraction: float
    ) -> NavOutput:
        """One position-loop period.

        Args:
            now_us: time [µs].
            state: current estimate, or None if there is none.
            dt_s: time since the previous period [s].
            thrust_fraction: last commanded collective thrust over hover thrust (for the land detector).
        """
        readiness = self.commander.update(now_us, state, self.mode, thrust_fraction)
        if readiness is Readiness.DISARMED or state is None:
            return self._output(now_us, None, idle=False)
        if readiness is Readiness.FLYING:
            self._pilot_takeover(now_us, state)
            self._apply_failsafe(now_us, state)
        if readiness is Readiness.IDLE:
            self.guidance.follow(state, (0.0, 0.0, 0.0))
            self.guidance.hold_here(state)
            return self._output(now_us, None, idle=True)
        if self.mode is FlightMode.OFFBOARD:
            attitude = self.offboard_mode.attitude(now_us, state)
            if attitude is not None:
                return self._output(now_us, None, idle=False, attitude=attitude)
        elif self.mode is FlightMode.STABILIZED:
            attitude = self.attitude_sticks.attitude(now_us, state, dt_s)
            return self._output(now_us, None, idle=False, attitude=attitude)
        limits = self.guidance.limits()
        sp = self._modes[self.mode].setpoint(now_us, state, dt_s, limits)
        if sp is None:  # the mode ended this period: hold
            sp = self.hold_mode.setpoint(now_us, state, dt_s, limits)
        return self._output(now_us, sp, idle=False)

    def _output(
        self,
        now_us: int,
        sp: TrajectorySetpoint | None,
        *,
        idle: bool,
        attitude: tuple[Quat, float] | None = None,
    ) -> NavOutput:
        # events raised by commands since the last period and during this one go out once
        c = self.commander
        return NavOutput(now_us, sp, c.armed, idle, self.mode, c.landed, self.events.drain(), attitude)
