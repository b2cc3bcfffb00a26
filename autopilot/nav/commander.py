"""The commander: arming, home, the landed state and the automatic disarms (pure, clock-injected).

As PX4 splits ``commander`` from ``navigator``, this unit owns whether the vehicle may fly and is
flying; the navigator (:mod:`autopilot.nav.navigator`) owns what it flies. Each position-loop period
the navigator asks :meth:`Commander.update` first, which answers with a :class:`Readiness`:

* ``DISARMED`` — disarmed, no estimate yet, or just disarmed (touchdown while landing, PX4's
  ``COM_DISARM_LAND``; or no takeoff within ``COM_DISARM_PRFLT`` of arming): rotors stopped;
* ``IDLE`` — armed on the ground and not taking off: rotors at idle;
* ``FLYING`` — the navigator's mode flies.

Home is provisional (where the first estimate is) until arming sets it where the vehicle arms, unless
DO_SET_HOME set it explicitly. The landed state follows the land detector and the modes: TAKEOFF
after a takeoff command, IN_AIR once 0.5 m up (or at once in OFFBOARD and AUTO.MISSION, which fly
from the ground on their own setpoints), LANDING while a landing runs.

The failsafes are the commander's too (PX4's ``commander/failsafe``): each period it gathers the
conditions (:mod:`autopilot.nav.safety`: link and offboard timers, the core's :class:`Health`, the
battery, the geofence) and runs the state machine of :mod:`autopilot.nav.failsafe`; its
:attr:`Commander.decision` is what the navigator flies instead of the operator's mode. The same
conditions refuse arming (:func:`~autopilot.nav.safety.arming_refusal`).
"""

from __future__ import annotations

import enum
import math
from collections.abc import Callable
from typing import Protocol

from autopilot.messages import VehicleState
from autopilot.nav.failsafe import NO_FAILSAFE, Action, Decision, Failsafe
from autopilot.nav.geofence import Geofence, stopping_point
from autopilot.nav.land_detector import LandDetector
from autopilot.nav.safety import HEALTHY, Conditions, Health, arming_refusal, failsafe_triggers
from autopilot.nav.types import ACCEPTED, MANUAL_MODES, Events, FlightMode, Home, LandedState, Outcome, Result
from autopilot.params import ParamStore
from autopilot.rotation import Vec3, quat_yaw

_TAKEN_OFF_M = 0.5  # height above home at which a takeoff counts as airborne


class Readiness(enum.Enum):
    """What the commander allows this period."""

    DISARMED = "disarmed"
    IDLE = "idle"
    FLYING = "flying"


class ArmingListener(Protocol):
    """The navigator's part in arming: its mode's own checks, and its reaction to arm and disarm."""

    def arming_refusal(self, now_us: int) -> Outcome | None:
        """Why the current mode cannot be armed in at ``now_us`` [µs], or None."""

    def on_armed(self, state: VehicleState) -> None:
        """The vehicle armed at ``state``."""

    def on_disarmed(self) -> None:
        """The vehicle disarmed."""

    @property
    def user_mode(self) -> FlightMode:
        """The mode the operator chose (what flies when no failsafe acts)."""

    def offboard_lost(self, now_us: int) -> bool:
        """The operator chose OFFBOARD and its setpoints are older than ``COM_OF_LOSS_T``."""

    def manual_lost(self, now_us: int) -> bool:
        """Stick input came once and stopped for ``COM_RC_LOSS_T``."""

    def takeoff_requested(self, now_us: int) -> bool:
        """On the ground in a manual mode, the sticks ask to take off."""


def _no_fence(_fence: Geofence) -> None:
    """No fence plan to read (a commander without a mission store)."""


def yaw_of(state: VehicleState) -> float:
    """ENU yaw of ``state`` [rad]."""
    return quat_yaw(state.q_enu_flu)


class Commander:
    """Arming state, home, landed state and the automatic disarms of one vehicle.

    Args:
        params: the parameter table (``COM_DISARM_PRFLT`` and the land detector's).
        events: where events (armed, disarmed, …) are recorded.
    """

    def __init__(self, params: ParamStore, events: Events) -> None:
        self._params = params
        self._events = events
        self._listener: ArmingListener | None = None
        self.armed = False
        self.home: Home | None = None
        self.landed = LandedState.ON_GROUND
        self._detector = LandDetector(params)
        self._armed_at_us = 0
        self._left_ground = False
        self._home_from_arming = False  # home is where the vehicle armed (or was set), not provisional
        self._home_set_explicitly = False
        self.failsafe = Failsafe(params.get("COM_FAIL_ACT_T"))
        self.decision: Decision = NO_FAILSAFE
        self.geofence = Geofence()
        self.health: Health = HEALTHY  # the flight core's, set before each update
        self.gcs_last_us: int | None = None  # last ground-station HEARTBEAT (None: never one)
        # the clock of the ground link [µs] (None: the periods' own time): a ground station lives on
        # wall time, so in lockstep faster than real time its 1 Hz HEARTBEATs would be many simulated
        # seconds apart (ArduPilot's "spurious GCS failsafe at high speed-up"); the process gives its
        # wall clock, as the simulator watchdog uses wall time
        self.link_clock: Callable[[], int] | None = None
        self.load_fence: Callable[[Geofence], None] = _no_fence  # the core reads its fence plan in
        self.terminated = False
        self.fence_breach: str | None = None

    def bind(self, listener: ArmingListener) -> None:
        """The navigator that arming and disarming concern."""
        self._listener = listener

    def reset(self) -> None:
        """Back to the state after construction (PREFLIGHT_REBOOT); the listener stays bound."""
        listener, link_clock, load_fence = self._listener, self.link_clock, self.load_fence
        self.__init__(self._params, self._events)  # type: ignore[misc]
        self._listener, self.link_clock, self.load_fence = listener, link_clock, load_fence

    @property
    def in_air(self) -> bool:
        """Flying (not on the ground)."""
        return self.landed not in (LandedState.ON_GROUND, LandedState.UNDEFINED)

    def home_z(self) -> float:
        """Home height [m, ENU] (0 without a home)."""
        return self.home.pos_enu_m[2] if self.home is not None else 0.0

    # --- commands --------------------------------------------------------------------------------

    def arm(self, now_us: int, state: VehicleState | None, *, force: bool = False) -> Outcome:
        """Arm (pre-arm checks unless forced: a valid estimate; the mode's own checks always)."""
        if self.armed:
            return ACCEPTED
        if state is None and not force:
            return Outcome(Result.TEMPORARILY_REJECTED, "Arming denied: no position estimate yet")
        if not force:
            check = self.prearm_check(now_us, state)
            if check is not None:
                return Outcome(Result.TEMPORARILY_REJECTED, check)
        elif self.terminated:
            return Outcome(Result.TEMPORARILY_REJECTED, "Arming denied: flight terminated, reboot first")
        refusal = self._listener.arming_refusal(now_us) if self._listener is not None else None
        if refusal is not None:
            return refusal
        self.armed = True
        self._armed_at_us = now_us
        self._left_ground = False  # the land detector has seen this flight in the air
        self.landed = LandedState.ON_GROUND
        if state is not None:
            if not self._home_set_explicitly:
                self.home = Home(state.pos_enu_m, yaw_of(state))
            self._home_from_arming = True
            if self._listener is not None:
                self._listener.on_armed(state)
        self._detector.reset(now_us)
        self._events.add("Armed")
        return ACCEPTED

    def disarm(self, now_us: int, *, force: bool = False) -> Outcome:  # noqa: ARG002 - command signature
        """Disarm; refused in the air unless forced (a forced disarm is a kill)."""
        if not self.armed:
            return ACCEPTED
        if self.in_air and not force:
            return Outcome(Result.DENIED, "Disarming denied: vehicle is flying (use force to kill)")
        self._disarm("Disarmed" if not self.in_air else "Killed in the air")
        return ACCEPTED

    def prearm_check(self, now_us: int, state: VehicleState | None) -> str | None:
        """The first failed pre-arm check at ``now_us`` [µs] (STATUSTEXT wording), or None."""
        if state is not None:
            self.update_home(state)
            self.fence_breach = self._fence(state)
        return arming_refusal(
            self._params, self.conditions(now_us), has_state=state is not None, has_home=self.home is not None
        )

    def disarm_for(self, reason: str) -> None:
        """Disarm at once, whatever the landed state, with ``reason`` as the event (a new timeline)."""
        if self.armed:
            self._disarm(reason)

    def terminate(self) -> None:
        """Flight termination: motors off at once, and no arming again until a reboot."""
        self.terminated = True
        if self.armed:
            self._disarm("Flight terminated")

    def on_gcs_heartbeat(self, now_us: int) -> None:
        """A ground station's HEARTBEAT at ``now_us`` [µs, :attr:`link_clock`'s time when set]."""
        self.gcs_last_us = self.link_clock() if self.link_clock is not None else now_us

    def link_now_us(self, now_us: int) -> int:
        """The ground link's time [µs] at the period time ``now_us`` (:attr:`link_clock`'s if set)."""
        return self.link_clock() if self.link_clock is not None else now_us

    def gcs_lost(self, now_us: int) -> bool:
        """A ground station was seen and has been silent for ``COM_DL_LOSS_T`` (on the link's clock)."""
        last = self.gcs_last_us
        if last is None:
            return False
        now = self.link_clock() if self.link_clock is not None else now_us
        return now - last > self._params.get("COM_DL_LOSS_T") * 1e6

    def conditions(self, now_us: int) -> Conditions:
        """This period's failsafe conditions (the fence as last checked)."""
        listener = self._listener
        mode = listener.user_mode if listener is not None else FlightMode.AUTO_LOITER
        return Conditions(
            self.health,
            mode,
            landing=self.landed is LandedState.LANDING,
            gcs_lost=self.gcs_lost(now_us),
            offboard_lost=listener is not None and self.armed and listener.offboard_lost(now_us),
            manual_lost=listener is not None and self.armed and listener.manual_lost(now_us),
            fence_breach=self.fence_breach,
            terminated=self.terminated,
        )

    def _fence(self, state: VehicleState) -> str | None:
        """Why the position, or with ``GF_PREDICT`` the point where braking now would stop, is outside
        the geofence (None: inside)."""
        self.load_fence(self.geofence)  # a fence uploaded since the last period counts at once
        p = self._params
        home = self.home.pos_enu_m if self.home is not None else None
        limits = (p.get("GF_MAX_HOR_DIST"), p.get("GF_MAX_VER_DIST"))
        why = self.geofence.breach(state.pos_enu_m, home, *limits)
        if why is None and p.get_int("GF_PREDICT") == 1:
            stop = stopping_point(state, p.get("MPC_ACC_HOR"), p.get("MPC_ACC_VERT"), p.get("MPC_JERK_AUTO"))
            why = self.geofence.breach(stop, home, *limits)
            why = None if why is None else f"{why}, predicted"
        return why

    def _run_failsafe(self, now_us: int, state: VehicleState | None) -> None:
        """The failsafe state machine on this period's conditions; its events go out as STATUSTEXT."""
        self.fence_breach = self._fence(state) if state is not None else None
        self.failsafe.set_hold_delay(self._params.get("COM_FAIL_ACT_T"))
        triggers = failsafe_triggers(self._params, self.conditions(now_us))
        self.decision = self.failsafe.update(now_us, triggers, armed=self.armed)
        for text in self.decision.events:
            self._events.add(text)
        action = self.decision.action
        if self.armed and action is Action.TERMINATE:
            self.terminate()
        elif self.armed and action is Action.DISARM:
            self._disarm("Failsafe: disarmed")

    def _disarm(self, text: str) -> None:
        self.armed = False
        self.landed = LandedState.ON_GROUND
        if self._listener is not None:
            self._listener.on_disarmed()
        self._events.add(text)

    def set_home(self, pos_enu_m: Vec3) -> Outcome:
        """DO_SET_HOME (the heading of the previous home is kept)."""
        if not all(math.isfinite(c) for c in pos_enu_m):
            return Outcome(Result.DENIED, "Home not finite")
        yaw = self.home.yaw_rad if self.home is not None else 0.0
        self.home = Home(pos_enu_m, yaw)
        self._home_set_explicitly = True
        self._home_from_arming = True
        return ACCEPTED

    # --- each position-loop period ---------------------------------------------------------------

    def update_home(self, state: VehicleState) -> None:
        """A provisional home at the estimate until arming (PX4 sets home at the first good fix);
        arming replaces it with the arming position."""
        if self.home is None or not self._home_from_arming:
            self.home = Home(state.pos_enu_m, yaw_of(state))

    def update(
        self, now_us: int, state: VehicleState | None, mode: FlightMode, thrust_fraction: float
    ) -> Readiness:
        """Home, landed state and the automatic disarms for this period.

        Args:
            now_us: time [µs].
            state: current estimate, or None if there is none.
            mode: the navigator's current mode (some modes fly from the ground).
            thrust_fraction: last commanded collective thrust over hover thrust (land detector).
        """
        if not self.armed and state is not None:
            self.update_home(state)
        self._run_failsafe(now_us, state)
        if not self.armed or state is None:
            return Readiness.DISARMED
        height = state.pos_enu_m[2] - self.home_z()
        landed_now = bool(self._detector.update(now_us, state.vel_enu_m_s, thrust_fraction, alt_agl_m=height))
        if mode is FlightMode.AUTO_TAKEOFF and height > _TAKEN_OFF_M and self.landed is LandedState.TAKEOFF:
            self.landed = LandedState.IN_AIR
        if self.landed is LandedState.ON_GROUND and mode in (FlightMode.OFFBOARD, FlightMode.AUTO_MISSION):
            self.landed = LandedState.IN_AIR  # these modes fly from the ground on their own setpoints
        listener = self._listener
        manual = listener is not None and mode in MANUAL_MODES
        on_ground = self.landed is LandedState.ON_GROUND
        if manual and on_ground and listener is not None and listener.takeoff_requested(now_us):
            self.landed = LandedState.IN_AIR  # the sticks lift it (PX4's manual takeoff)
        self._left_ground = self._left_ground or not landed_now
        if landed_now and (self.landed is LandedState.LANDING or (manual and self._left_ground)):
            self._disarm("Landed")
            return Readiness.DISARMED
        if self.landed is LandedState.ON_GROUND:
            limit_s = self._params.get("COM_DISARM_PRFLT")
            if limit_s > 0.0 and now_us - self._armed_at_us > limit_s * 1e6:
                self._disarm("Disarmed: no takeoff")
                return Readiness.DISARMED
            return Readiness.IDLE
        if self.landed is LandedState.TAKEOFF and mode is not FlightMode.AUTO_TAKEOFF:
            self.landed = LandedState.IN_AIR
        return Readiness.FLYING
