"""Flight modes and what they fly: the navigator (pure, clock-injected).

The navigator owns the arming state, the flight mode and home, takes the commands the MAVLink edge
decodes (arm, takeoff, land, RTL, reposition, mode changes, offboard setpoints) and turns the current
mode into a smoothed :class:`~autopilot.messages.TrajectorySetpoint` for the cascade every position-loop
tick. It never touches MAVLink, sockets or a clock: time is ``now_us`` from the caller.

Modes (PX4 names; the custom-mode numbers live at the MAVLink edge):

* ``POSCTL`` — without an RC link this is a position hold where the mode was entered.
* ``AUTO_TAKEOFF`` — climb to ``MIS_TAKEOFF_ALT`` above home (or the commanded altitude), then
  ``AUTO_LOITER``.
* ``AUTO_LOITER`` — hold a point (DO_REPOSITION moves it).
* ``AUTO_LAND`` — descend (``MPC_Z_V_AUTO_DN``, then ``MPC_LAND_SPEED`` in the last ``_LAND_SLOW_ALT_M``),
  detect touchdown, disarm.
* ``AUTO_RTL`` — climb to ``RTL_RETURN_ALT`` above home, fly home, descend, land.
* ``OFFBOARD`` — follow external setpoints; entering needs a setpoint younger than ``COM_OF_LOSS_T``,
  losing them falls back to ``AUTO_LOITER``.
* ``AUTO_MISSION`` — run the uploaded mission (executor attached with :meth:`Navigator.attach_mission`).
"""

from __future__ import annotations

import enum
import math
from collections.abc import Callable
from dataclasses import dataclass, replace

from autopilot.messages import TrajectorySetpoint, VehicleState
from autopilot.nav.land_detector import LandDetector
from autopilot.nav.trajectory import SetpointSmoother, SmootherLimits
from autopilot.params import ParamStore
from autopilot.rotation import Vec3, quat_to_euler, wrap_pi

_LAND_SLOW_ALT_M = 3.0  # below this height above home the descent slows to MPC_LAND_SPEED
_ARRIVED_SPEED_M_S = 0.3
_LAND_BELOW_M = 100.0  # LAND aims this far below home: the descent rate, not the target, ends it


class FlightMode(enum.Enum):
    """Flight modes (PX4 meanings)."""

    POSCTL = "POSCTL"
    AUTO_TAKEOFF = "AUTO.TAKEOFF"
    AUTO_LOITER = "AUTO.LOITER"
    AUTO_MISSION = "AUTO.MISSION"
    AUTO_RTL = "AUTO.RTL"
    AUTO_LAND = "AUTO.LAND"
    OFFBOARD = "OFFBOARD"


class LandedState(enum.IntEnum):
    """MAV_LANDED_STATE numbering."""

    UNDEFINED = 0
    ON_GROUND = 1
    IN_AIR = 2
    TAKEOFF = 3
    LANDING = 4


class Result(enum.Enum):
    """Outcome of a command (mapped to MAV_RESULT at the edge)."""

    ACCEPTED = "accepted"
    DENIED = "denied"
    TEMPORARILY_REJECTED = "temporarily rejected"
    UNSUPPORTED = "unsupported"
    FAILED = "failed"


@dataclass(frozen=True, slots=True)
class Outcome:
    """Result of a command and, when refused, why (sent as STATUSTEXT)."""

    result: Result
    reason: str = ""

    @property
    def ok(self) -> bool:
        """Accepted."""
        return self.result is Result.ACCEPTED


ACCEPTED = Outcome(Result.ACCEPTED)


@dataclass(frozen=True, slots=True)
class Home:
    """Home in the local frame.

    Attributes:
        pos_enu_m: position [m, ENU, local origin].
        yaw_rad: heading at arming [rad, ENU].
    """

    pos_enu_m: Vec3
    yaw_rad: float


@dataclass(frozen=True, slots=True)
class OffboardTarget:
    """An external setpoint (the MAVLink edge converts SET_POSITION_TARGET_* into this).

    ``None`` fields are not commanded. Attributes are ENU/SI like :class:`TrajectorySetpoint`; an
    attitude target (SET_ATTITUDE_TARGET) sets ``q_enu_flu`` (body → ENU) and ``thrust_norm``, the
    collective thrust as a fraction of the maximum in [0, 1], and bypasses the position loop.
    """

    timestamp_us: int
    pos_enu_m: Vec3 | None = None
    vel_enu_m_s: Vec3 | None = None
    acc_enu_m_s2: Vec3 | None = None
    yaw_rad: float | None = None
    yaw_rate_rad_s: float | None = None
    q_enu_flu: tuple[float, float, float, float] | None = None
    thrust_norm: float | None = None


@dataclass(frozen=True, slots=True)
class NavOutput:
    """What the navigator wants this tick.

    Attributes:
        timestamp_us: time of the tick [µs].
        setpoint: trajectory for the cascade, or None (rotors stopped or at idle).
        armed: motors armed.
        idle: armed but on the ground waiting: rotors at idle speed, no control.
        mode: current flight mode.
        landed: landed state.
        events: human-readable events of this tick (for STATUSTEXT).
        attitude: offboard attitude target (q body → ENU, collective thrust fraction of maximum) that
            replaces the position loop, or None.
    """

    timestamp_us: int
    setpoint: TrajectorySetpoint | None
    armed: bool
    idle: bool
    mode: FlightMode
    landed: LandedState
    events: tuple[str, ...] = ()
    attitude: tuple[tuple[float, float, float, float], float] | None = None


@dataclass(frozen=True, slots=True)
class MissionGoto:
    """Fly to ``pos_enu_m`` facing ``yaw_rad`` [rad, ENU], horizontal speed limit ``speed_m_s`` or cruise."""

    pos_enu_m: Vec3
    yaw_rad: float
    speed_m_s: float | None = None


@dataclass(frozen=True, slots=True)
class MissionLand:
    """Land here (the mission ends with the landing)."""


@dataclass(frozen=True, slots=True)
class MissionRtl:
    """Return to launch (the mission ends with the return)."""


MissionStep = MissionGoto | MissionLand | MissionRtl


class MissionRunner:
    """What the navigator needs from a mission executor (kept abstract: the executor lives elsewhere)."""

    def has_mission(self) -> bool:  # pragma: no cover - interface
        """A valid mission is loaded."""
        raise NotImplementedError

    def start(self, now_us: int, state: VehicleState) -> Outcome:  # pragma: no cover - interface
        """Begin (or resume) at the current item."""
        raise NotImplementedError

    def target(self, now_us: int, state: VehicleState, home: Home) -> MissionStep | None:
        """What to fly now; None when the mission has finished."""
        raise NotImplementedError  # pragma: no cover - interface

    def pause(self) -> None:
        """The vehicle left AUTO.MISSION."""
        raise NotImplementedError  # pragma: no cover - interface


def _yaw_of(state: VehicleState) -> float:
    return quat_to_euler(state.q_enu_flu)[2]


class Navigator:
    """Arming, modes and setpoint generation for one vehicle."""

    def __init__(self, params: ParamStore) -> None:
        self._params = params
        self.armed = False
        self.mode = FlightMode.AUTO_LOITER
        self.home: Home | None = None
        self.landed = LandedState.ON_GROUND
        self._smoother: SetpointSmoother | None = None
        self._detector = LandDetector(params)
        self._hold: Vec3 | None = None
        self._hold_yaw = 0.0
        self._takeoff_z: float | None = None
        self._rtl_phase = ""
        self._land_xy: tuple[float, float] | None = None
        self._speed_override: float | None = None
        self._offboard: OffboardTarget | None = None
        self._armed_at_us = 0
        self._took_off = False
        self._events: list[str] = []
        self._mission: MissionRunner | None = None
        self._home_from_arming = False
        self._home_set_explicitly = False
        self.on_disarm: Callable[[], None] | None = None

    # --- helpers -------------------------------------------------------------------------------------

    def reset(self) -> None:
        """Back to the state after construction (PREFLIGHT_REBOOT); the mission runner stays attached."""
        mission, on_disarm = self._mission, self.on_disarm
        self.__init__(self._params)  # type: ignore[misc]
        self._mission, self.on_disarm = mission, on_disarm

    def attach_mission(self, runner: MissionRunner) -> None:
        """Let AUTO.MISSION run ``runner``."""
        self._mission = runner

    def _event(self, text: str) -> None:
        self._events.append(text)

    def _limits(self) -> SmootherLimits:
        limits = SmootherLimits.from_params(self._params)
        if self._speed_override is not None:
            limits = replace(limits, vel_xy_m_s=self._speed_override)
        return limits

    def _hold_here(self, state: VehicleState) -> None:
        sm = self._smoother
        self._hold = sm.pos_enu_m if sm is not None else state.pos_enu_m
        self._hold_yaw = _yaw_of(state)

    def takeoff_progress(self) -> int:
        """Climb progress of AUTO.TAKEOFF in percent (for COMMAND_ACK IN_PROGRESS)."""
        if self._takeoff_z is None or self.home is None or self._smoother is None:
            return 0
        climb = self._takeoff_z - self.home.pos_enu_m[2]
        done = self._smoother.pos_enu_m[2] - self.home.pos_enu_m[2]
        return max(0, min(99, round(100.0 * done / climb))) if climb > 0 else 0

    @property
    def in_air(self) -> bool:
        """Flying (not on the ground)."""
        return self.landed not in (LandedState.ON_GROUND, LandedState.UNDEFINED)

    # --- commands --------------------------------------------------------------------------------------

    def arm(self, now_us: int, state: VehicleState | None, *, force: bool = False) -> Outcome:
        """Arm (pre-arm checks unless forced: a valid estimate and being on the ground)."""
        if self.armed:
            return ACCEPTED
        if state is None and not force:
            return Outcome(Result.DENIED, "Arming denied: no position estimate yet")
        if self.mode is FlightMode.OFFBOARD and self._offboard is None:
            return Outcome(Result.DENIED, "Arming denied: offboard mode without setpoints")
        if self.mode is FlightMode.AUTO_MISSION and (
            self._mission is None or not self._mission.has_mission()
        ):
            return Outcome(Result.DENIED, "Arming denied: no valid mission")
        self.armed = True
        self._armed_at_us = now_us
        self._took_off = False
        self.landed = LandedState.ON_GROUND
        if state is not None:
            if not self._home_set_explicitly:
                self.home = Home(state.pos_enu_m, _yaw_of(state))
            self._home_from_arming = True
            self._smoother = SetpointSmoother(self._limits())
            self._smoother.reset(state.pos_enu_m, (0.0, 0.0, 0.0), _yaw_of(state))
            self._hold_here(state)
        self._detector.reset(now_us)
        self._event("Armed")
        return ACCEPTED

    def disarm(self, now_us: int, *, force: bool = False) -> Outcome:
        """Disarm; refused in the air unless forced (a forced disarm is a kill)."""
        if not self.armed:
            return ACCEPTED
        if self.in_air and not force:
            return Outcome(Result.DENIED, "Disarming denied: vehicle is flying (use force to kill)")
        self._disarm("Disarmed" if not self.in_air else "Killed in the air")
        return ACCEPTED

    def _disarm(self, text: str) -> None:
        self.armed = False
        self.landed = LandedState.ON_GROUND
        self._smoother = None
        self._offboard = None if self.mode is not FlightMode.OFFBOARD else self._offboard
        if self.mode in (FlightMode.AUTO_LAND, FlightMode.AUTO_RTL, FlightMode.AUTO_TAKEOFF):
            self.mode = FlightMode.AUTO_LOITER
        self._event(text)
        if self.on_disarm is not None:
            self.on_disarm()

    def set_mode(self, mode: FlightMode, now_us: int, state: VehicleState | None) -> Outcome:
        """Switch flight mode (DO_SET_MODE)."""
        if mode is self.mode:
            return ACCEPTED
        if mode is FlightMode.OFFBOARD:
            if not self._offboard_fresh(now_us):
                return Outcome(Result.TEMPORARILY_REJECTED, "Offboard denied: no recent setpoint")
        elif mode is FlightMode.AUTO_MISSION:
            if self._mission is None or not self._mission.has_mission():
                return Outcome(Result.DENIED, "Mission denied: no valid mission")
            if self.armed and state is not None:
                started = self._mission.start(now_us, state)
                if not started.ok:
                    return started
        elif mode is FlightMode.AUTO_TAKEOFF:
            return self.takeoff(now_us, state, None)
        elif mode is FlightMode.AUTO_LAND:
            return self.land(now_us, state)
        elif mode is FlightMode.AUTO_RTL:
            return self.rtl(now_us, state)
        if state is not None:
            self._hold_here(state)
        if self.mode is FlightMode.AUTO_MISSION and self._mission is not None:
            self._mission.pause()
        self.mode = mode
        self._event(f"Mode {mode.value}")
        return ACCEPTED

    def takeoff(
        self, now_us: int, state: VehicleState | None, altitude_above_home_m: float | None
    ) -> Outcome:
        """AUTO.TAKEOFF to ``altitude_above_home_m`` (None or NaN: ``MIS_TAKEOFF_ALT``)."""
        if not self.armed:
            return Outcome(Result.TEMPORARILY_REJECTED, "Takeoff denied: arm first")
        if state is None or self.home is None:
            return Outcome(Result.TEMPORARILY_REJECTED, "Takeoff denied: no position estimate")
        alt = altitude_above_home_m
        if alt is None or not math.isfinite(alt):
            alt = self._params.get("MIS_TAKEOFF_ALT")
        if not 0.5 <= alt <= 1000.0:
            return Outcome(Result.DENIED, f"Takeoff denied: altitude {alt:g} m out of range")
        self._takeoff_z = self.home.pos_enu_m[2] + alt
        sm = self._smoother
        x, y = (sm.pos_enu_m[:2]) if sm is not None else state.pos_enu_m[:2]
        self._hold = (x, y, self._takeoff_z)
        self._hold_yaw = _yaw_of(state)
        self.mode = FlightMode.AUTO_TAKEOFF
        self.landed = LandedState.TAKEOFF
        self._event(f"Takeoff to {alt:.1f} m")
        return ACCEPTED

    def land(self, now_us: int, state: VehicleState | None) -> Outcome:
        """AUTO.LAND where the vehicle is."""
        if not self.armed or not self.in_air:
            return Outcome(Result.TEMPORARILY_REJECTED, "Land denied: not flying")
        sm = self._smoother
        pos = sm.pos_enu_m if sm is not None else (state.pos_enu_m if state is not None else (0.0, 0.0, 0.0))
        self._land_xy = (pos[0], pos[1])
        self.mode = FlightMode.AUTO_LAND
        self.landed = LandedState.LANDING
        self._event("Landing")
        return ACCEPTED

    def rtl(self, now_us: int, state: VehicleState | None) -> Outcome:
        """AUTO.RTL: climb, return, descend, land."""
        if not self.armed or not self.in_air:
            return Outcome(Result.TEMPORARILY_REJECTED, "RTL denied: not flying")
        if self.home is None:
            return Outcome(Result.DENIED, "RTL denied: no home position")
        self.mode = FlightMode.AUTO_RTL
        self._rtl_phase = "climb"
        self._event("Returning to launch")
        return ACCEPTED

    def reposition(
        self, now_us: int, state: VehicleState | None, target_enu_m: Vec3, yaw_rad: float | None
    ) -> Outcome:
        """DO_REPOSITION: hold at a new point (AUTO.LOITER)."""
        if not self.armed or not self.in_air:
            return Outcome(Result.TEMPORARILY_REJECTED, "Reposition denied: take off first")
        if not all(math.isfinite(c) for c in target_enu_m):
            return Outcome(Result.DENIED, "Reposition denied: target not finite")
        self._hold = target_enu_m
        if yaw_rad is not None and math.isfinite(yaw_rad):
            self._hold_yaw = wrap_pi(yaw_rad)
        self.mode = FlightMode.AUTO_LOITER
        return ACCEPTED

    def change_speed(self, speed_m_s: float) -> Outcome:
        """DO_CHANGE_SPEED (horizontal); −1 or NaN restores ``MPC_XY_CRUISE``."""
        if not math.isfinite(speed_m_s) or speed_m_s < 0.0:
            self._speed_override = None
            return ACCEPTED
        if not 0.1 <= speed_m_s <= self._params.get("MPC_XY_VEL_MAX"):
            return Outcome(Result.DENIED, f"Speed {speed_m_s:g} m/s out of range")
        self._speed_override = speed_m_s
        return ACCEPTED

    def set_home(self, pos_enu_m: Vec3) -> Outcome:
        """DO_SET_HOME."""
        if not all(math.isfinite(c) for c in pos_enu_m):
            return Outcome(Result.DENIED, "Home not finite")
        yaw = self.home.yaw_rad if self.home is not None else 0.0
        self.home = Home(pos_enu_m, yaw)
        self._home_set_explicitly = True
        self._home_from_arming = True
        return ACCEPTED

    def offboard_setpoint(self, target: OffboardTarget) -> None:
        """A new external setpoint (any time; used in OFFBOARD)."""
        self._offboard = target

    def _offboard_fresh(self, now_us: int) -> bool:
        sp = self._offboard
        return sp is not None and now_us - sp.timestamp_us <= self._params.get("COM_OF_LOSS_T") * 1e6

    # --- the loop --------------------------------------------------------------------------------------

    def update(
        self, now_us: int, state: VehicleState | None, dt_s: float, thrust_fraction: float
    ) -> NavOutput:
        """One position-loop tick.

        Args:
            now_us: time [µs].
            state: current estimate, or None if there is none.
            dt_s: time since the previous tick [s].
            thrust_fraction: last commanded collective thrust over hover thrust (for the land detector).
        """
        if not self.armed and state is not None and (self.home is None or not self._home_from_arming):
            # a provisional home as soon as there is an estimate (PX4 sets home at the first good fix);
            # arming replaces it with the arming position
            self.home = Home(state.pos_enu_m, _yaw_of(state))
        if not self.armed or state is None:
            return self._output(now_us, None, idle=False)
        landed_now = bool(
            self._detector.update(
                now_us, state.vel_enu_m_s, thrust_fraction, alt_agl_m=state.pos_enu_m[2] - self._home_z()
            )
        )
        if (
            self.landed is LandedState.TAKEOFF
            and not landed_now
            and state.pos_enu_m[2] - self._home_z() > 0.5
        ):
            self._took_off = True
        if self.mode is FlightMode.AUTO_TAKEOFF and state.pos_enu_m[2] - self._home_z() > 0.5:
            self.landed = LandedState.IN_AIR if self.landed is LandedState.TAKEOFF else self.landed
            self._took_off = True
        if self.landed is LandedState.ON_GROUND and self.mode is FlightMode.OFFBOARD:
            self.landed = LandedState.IN_AIR  # offboard flies from the ground on its own setpoints
        if self.mode is FlightMode.AUTO_MISSION and self.landed is LandedState.ON_GROUND:
            self.landed = LandedState.IN_AIR
        # touchdown while landing: disarm (PX4 COM_DISARM_LAND)
        if self.landed is LandedState.LANDING and landed_now:
            self._disarm("Landed")
            return self._output(now_us, None, idle=False)
        # armed on the ground and never took off: idle, then auto-disarm
        if self.landed is LandedState.ON_GROUND:
            limit_s = self._params.get("COM_DISARM_PRFLT")
            if limit_s > 0.0 and now_us - self._armed_at_us > limit_s * 1e6:
                self._disarm("Disarmed: no takeoff")
                return self._output(now_us, None, idle=False)
            sm = self._smoother
            if sm is not None:
                sm.reset(state.pos_enu_m, (0.0, 0.0, 0.0), _yaw_of(state))
            self._hold_here(state)
            return self._output(now_us, None, idle=True)
        if self.landed is LandedState.TAKEOFF and self.mode is not FlightMode.AUTO_TAKEOFF:
            self.landed = LandedState.IN_AIR
        off = self._offboard
        if (
            self.mode is FlightMode.OFFBOARD
            and off is not None
            and off.q_enu_flu is not None
            and self._offboard_fresh(now_us)
        ):
            sm = self._smoother
            if sm is not None:  # follow the vehicle, so leaving offboard is continuous
                sm.reset(state.pos_enu_m, state.vel_enu_m_s, _yaw_of(state))
            thrust = off.thrust_norm if off.thrust_norm is not None else 0.0
            out = self._output(now_us, None, idle=False)
            return replace(out, attitude=(off.q_enu_flu, thrust))
        return self._output(now_us, self._mode_setpoint(now_us, state, dt_s), idle=False)

    def _home_z(self) -> float:
        return self.home.pos_enu_m[2] if self.home is not None else 0.0

    def _output(self, now_us: int, sp: TrajectorySetpoint | None, *, idle: bool) -> NavOutput:
        # events raised by commands since the last tick and during this one go out once
        events, self._events = tuple(self._events), []
        return NavOutput(now_us, sp, self.armed, idle, self.mode, self.landed, events)

    def _smooth(self, target: Vec3, yaw: float, dt_s: float, limits: SmootherLimits,
                vel_limit_xy: float | None = None) -> TrajectorySetpoint:  # fmt: skip
        sm = self._smoother
        if sm is None:
            sm = self._smoother = SetpointSmoother(limits)
            sm.reset(target, (0.0, 0.0, 0.0), yaw)
        sm.limits = limits
        return sm.update(target, yaw, dt_s, vel_limit_xy_m_s=vel_limit_xy)

    def _mode_setpoint(self, now_us: int, state: VehicleState, dt_s: float) -> TrajectorySetpoint:
        limits = self._limits()
        mode = self.mode
        if mode is FlightMode.OFFBOARD:
            if not self._offboard_fresh(now_us):
                self._event("Offboard setpoints lost: holding position")
                self._hold_here(state)
                self.mode = FlightMode.AUTO_LOITER
            else:
                return self._offboard_setpoint(now_us, state)
        if mode is FlightMode.AUTO_TAKEOFF:
            assert self._hold is not None
            sp = self._smooth(self._hold, self._hold_yaw, dt_s, limits)
            if abs(state.pos_enu_m[2] - self._hold[2]) < self._params.get("NAV_MC_ALT_RAD") and (
                math.dist(sp.pos_enu_m or self._hold, self._hold) < 0.05
            ):
                self.mode = FlightMode.AUTO_LOITER
                self.landed = LandedState.IN_AIR
                self._event("Takeoff complete: holding")
            return sp
        if mode is FlightMode.AUTO_LAND:
            return self._land_setpoint(state, dt_s, limits)
        if mode is FlightMode.AUTO_RTL:
            return self._rtl_setpoint(state, dt_s, limits)
        if mode is FlightMode.AUTO_MISSION and self._mission is not None and self.home is not None:
            step = self._mission.target(now_us, state, self.home)
            if isinstance(step, MissionGoto):
                return self._smooth(step.pos_enu_m, step.yaw_rad, dt_s, limits, step.speed_m_s)
            if isinstance(step, MissionLand):
                self.land(now_us, state)
                return self._land_setpoint(state, dt_s, limits)
            if isinstance(step, MissionRtl):
                self.rtl(now_us, state)
                return self._rtl_setpoint(state, dt_s, limits)
            self._event("Mission finished: holding")
            self._hold_here(state)
            self.mode = FlightMode.AUTO_LOITER
        if self._hold is None:
            self._hold_here(state)
        assert self._hold is not None
        return self._smooth(self._hold, self._hold_yaw, dt_s, limits)

    def _land_setpoint(self, state: VehicleState, dt_s: float, limits: SmootherLimits) -> TrajectorySetpoint:
        x, y = self._land_xy if self._land_xy is not None else state.pos_enu_m[:2]
        height = state.pos_enu_m[2] - self._home_z()
        down = limits.vel_down_m_s if height > _LAND_SLOW_ALT_M else self._params.get("MPC_LAND_SPEED")
        target = (x, y, self._home_z() - _LAND_BELOW_M)
        return self._smooth(target, self._hold_yaw, dt_s, replace(limits, vel_down_m_s=down))

    def _rtl_setpoint(self, state: VehicleState, dt_s: float, limits: SmootherLimits) -> TrajectorySetpoint:
        assert self.home is not None
        hx, hy, hz = self.home.pos_enu_m
        return_z = max(state.pos_enu_m[2], hz + self._params.get("RTL_RETURN_ALT"))
        if self._rtl_phase == "climb":
            if self._hold is None or self._hold[2] < return_z:
                sm = self._smoother
                x, y = sm.pos_enu_m[:2] if sm is not None else state.pos_enu_m[:2]
                self._hold = (x, y, return_z)
            sp = self._smooth(self._hold, self._hold_yaw, dt_s, limits)
            if state.pos_enu_m[2] >= self._hold[2] - self._params.get("NAV_MC_ALT_RAD"):
                self._rtl_phase = "return"
                self._hold = (hx, hy, self._hold[2])
            return sp
        if self._rtl_phase == "return":
            assert self._hold is not None
            sp = self._smooth(self._hold, self._hold_yaw, dt_s, limits)
            near = math.hypot(state.pos_enu_m[0] - hx, state.pos_enu_m[1] - hy) < self._params.get(
                "NAV_ACC_RAD"
            )
            slow = math.hypot(state.vel_enu_m_s[0], state.vel_enu_m_s[1]) < _ARRIVED_SPEED_M_S
            if near and slow:
                self._rtl_phase = "land"
                self._land_xy = (hx, hy)
                self.landed = LandedState.LANDING
                self._event("RTL: landing at home")
            return sp
        return self._land_setpoint(state, dt_s, limits)

    def _offboard_setpoint(self, now_us: int, state: VehicleState) -> TrajectorySetpoint:
        sp = self._offboard
        assert sp is not None
        yaw = sp.yaw_rad if sp.yaw_rad is not None else self._hold_yaw
        if sp.yaw_rad is not None:
            self._hold_yaw = sp.yaw_rad
        pos = sp.pos_enu_m
        if pos is None and sp.vel_enu_m_s is None and sp.acc_enu_m_s2 is None:
            pos = self._hold or state.pos_enu_m
        sm = self._smoother
        if sm is not None:  # keep the smoother on the vehicle so leaving offboard is continuous
            sm.reset(state.pos_enu_m, state.vel_enu_m_s, _yaw_of(state))
        return TrajectorySetpoint(
            now_us,
            pos_enu_m=pos,
            vel_enu_m_s=sp.vel_enu_m_s,
            acc_enu_m_s2=sp.acc_enu_m_s2,
            yaw_rad=yaw,
            yaw_rate_rad_s=sp.yaw_rate_rad_s or 0.0,
        )
