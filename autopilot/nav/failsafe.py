"""The failsafe state machine: which action the vehicle takes when things fail (pure, clock-injected).

This follows PX4's failsafe framework (``src/modules/commander/failsafe/framework.cpp`` and
``failsafe.cpp``), without its fallbacks to manual modes (a failsafe flies Hold, Return, Land or Descend):

* Each condition the commander watches (:class:`Cause`) comes with an action (:class:`Action`), a
  clear condition (:class:`Clear`) and whether the action may be deferred. The caller reports, every
  position-loop period, which conditions hold (:meth:`Failsafe.update`); a condition *starting* adds
  its action (edge-triggered, as PX4's ``checkFailsafe`` is), a condition ending removes it only when
  its clear condition is ``WHEN_CONDITION_CLEARS``.
* Actions are ordered by severity, PX4's order: None, Warn, Hold, Return, Land, Descend, Disarm,
  Terminate. The most severe action in force wins.
* A deferrable action above Hold first holds for ``COM_FAIL_ACT_T`` (PX4's hold delay: time for the
  operator to take over); its condition clearing during the delay cancels it, and so does a mode
  change by the operator. Offboard loss, the geofence and the loss of the estimate cannot be deferred
  (PX4's ``cannotBeDeferred``).
* A user mode change clears the actions that clear ``ON_MODE_CHANGE_OR_DISARM``; disarming clears
  everything but ``NEVER`` (Terminate stays until a reboot).

No clock is read here: ``now_us`` comes from the caller, so the unit tests step it by hand.
"""

from __future__ import annotations

import enum
from collections.abc import Callable
from dataclasses import dataclass


class Action(enum.IntEnum):
    """Failsafe actions in PX4's order of severity (``failsafe::Action``; higher wins)."""

    NONE = 0
    WARN = 1
    HOLD = 2
    RTL = 3
    LAND = 4
    DESCEND = 5
    DISARM = 6
    TERMINATE = 7


class Clear(enum.Enum):
    """When an action that has engaged ends (PX4's ``ClearCondition``)."""

    WHEN_CONDITION_CLEARS = "when the condition clears"
    ON_MODE_CHANGE_OR_DISARM = "on mode change or disarm"
    ON_DISARM = "on disarm"
    NEVER = "never"


class Cause(enum.Enum):
    """The conditions that trigger a failsafe; the value is what STATUSTEXT says (kept short: a
    STATUSTEXT holds 50 characters, and "Failsafe cleared (mode changed): " takes 33)."""

    GCS_LINK_LOST = "data link lost"
    OFFBOARD_LOST = "offboard lost"
    MANUAL_CONTROL_LOST = "manual control lost"
    ESTIMATE_LOST = "position lost"
    BATTERY_LOW = "battery low"
    BATTERY_CRITICAL = "battery critical"
    BATTERY_EMERGENCY = "battery emergency"
    GEOFENCE = "geofence breached"
    SIMULATOR_LOST = "simulator lost"
    LOOP_OVERRUN = "control loop overruns"


@dataclass(frozen=True, slots=True)
class Trigger:
    """A condition that holds this period, and what it asks for.

    Attributes:
        cause: the condition.
        action: the action it asks for.
        clear: when the action ends once engaged.
        deferrable: the action waits ``COM_FAIL_ACT_T`` in Hold first (actions above Hold only).
    """

    cause: Cause
    action: Action
    clear: Clear = Clear.ON_MODE_CHANGE_OR_DISARM
    deferrable: bool = True


@dataclass(frozen=True, slots=True)
class Decision:
    """The failsafe's answer for one period.

    Attributes:
        action: the action in force (``NONE``: the user's mode flies).
        cause: the condition behind ``action`` (None with ``NONE``).
        delaying: ``action`` is the Hold of a hold delay; the deferred action follows at ``until_us``.
        until_us: end of the hold delay [µs] (0 when not delaying).
        events: what changed this period, for STATUSTEXT (warnings included).
    """

    action: Action
    cause: Cause | None
    delaying: bool = False
    until_us: int = 0
    events: tuple[str, ...] = ()


NO_FAILSAFE = Decision(Action.NONE, None)


@dataclass(slots=True)
class _Entry:
    trigger: Trigger
    added_us: int
    engage_us: int  # the action engages at this time (later than added_us while delayed)
    condition: bool = True  # the condition still holds


class Failsafe:
    """The active failsafe actions of one vehicle and the one in force.

    Args:
        hold_delay_s: ``COM_FAIL_ACT_T`` [s] (:meth:`set_hold_delay` changes it).
    """

    def __init__(self, hold_delay_s: float = 5.0) -> None:
        self._delay_s = hold_delay_s
        self._entries: dict[Cause, _Entry] = {}
        self._held: frozenset[Cause] = frozenset()  # conditions that held last period (edges)
        self._now_us = 0
        self.decision = NO_FAILSAFE

    def set_hold_delay(self, hold_delay_s: float) -> None:
        """``COM_FAIL_ACT_T`` [s] for conditions that start from now on."""
        self._delay_s = hold_delay_s

    @property
    def active(self) -> tuple[Cause, ...]:
        """Conditions whose actions are in force or waiting, in the order they started."""
        return tuple(self._entries)

    def update(self, now_us: int, triggers: tuple[Trigger, ...], *, armed: bool) -> Decision:
        """This period's decision.

        Args:
            now_us: time [µs].
            triggers: the conditions that hold now, each with its action.
            armed: the vehicle is armed (disarmed: nothing but Terminate stays in force, and new
                conditions only warn).
        """
        self._now_us = now_us
        events: list[str] = []
        held = frozenset(t.cause for t in triggers)
        for t in triggers:
            if t.cause in self._held:
                continue  # edge-triggered: a condition that already held adds nothing new
            if t.action is Action.NONE or (not armed and t.action > Action.WARN):
                continue  # a disarmed vehicle is not flown by a failsafe: arming checks refuse instead
            engaged = any(self._engaged(e) and e.trigger.action > Action.WARN for e in self._entries.values())
            delayed = t.deferrable and t.action > Action.HOLD and self._delay_s > 0.0 and not engaged
            engage = now_us + round(self._delay_s * 1e6) if delayed else now_us
            self._entries[t.cause] = _Entry(t, now_us, engage)
            events.append(self._started_text(t, delayed))
        for cause, entry in list(self._entries.items()):
            entry.condition = cause in held
            if entry.condition:
                continue
            t = entry.trigger
            if t.clear is Clear.WHEN_CONDITION_CLEARS or not self._engaged(entry) or t.action <= Action.WARN:
                del self._entries[cause]  # gone before its action engaged, or an action that follows it
                if t.action > Action.WARN:
                    events.append(f"Failsafe cleared: {cause.value}")
        if not armed:  # warnings stay (said once); actions end, but Terminate
            self._clear(
                lambda e: e.trigger.clear is not Clear.NEVER and e.trigger.action > Action.WARN,
                events,
                "disarmed",
            )
        # disarmed, only the warnings count as seen: a condition still holding at arming starts then
        self._held = held if armed else frozenset(c for c in held if c in self._entries)
        self.decision = self._decide(tuple(events))
        return self.decision

    def on_user_mode_change(self) -> tuple[str, ...]:
        """The operator chose a mode: the actions that clear on a mode change end, and so does any
        action still in its hold delay (the operator took over, as PX4 lets them). Returns the events."""
        events: list[str] = []
        self._clear(
            lambda e: (
                e.trigger.clear is Clear.ON_MODE_CHANGE_OR_DISARM
                or (e.trigger.clear is not Clear.NEVER and not self._engaged(e))
            ),
            events,
            "mode changed",
        )
        self.decision = self._decide(tuple(events))
        return tuple(events)

    def user_may_change_mode(self) -> bool:
        """Whether an operator's mode change is let through: not while an engaged action clears only on
        disarm or never (Terminate)."""
        return not any(
            e.trigger.clear in (Clear.NEVER, Clear.ON_DISARM) and self._engaged(e)
            for e in self._entries.values()
        )

    def reset(self) -> None:
        """Nothing active (PREFLIGHT_REBOOT)."""
        self._entries.clear()
        self._held = frozenset()
        self.decision = NO_FAILSAFE

    # --- internals -------------------------------------------------------------------------------

    def _engaged(self, entry: _Entry) -> bool:
        return self._now_us >= entry.engage_us

    def _clear(self, pick: Callable[[_Entry], bool], events: list[str], why: str) -> None:
        for cause, entry in list(self._entries.items()):
            if pick(entry):
                del self._entries[cause]
                if entry.trigger.action > Action.WARN:
                    events.append(f"Failsafe cleared ({why}): {cause.value}")

    def _started_text(self, t: Trigger, delayed: bool) -> str:
        if t.action is Action.WARN:
            return f"Warning: {t.cause.value}"
        act = "return" if t.action is Action.RTL else t.action.name.lower()
        if delayed:
            return f"Failsafe: {t.cause.value}: hold, {act} in {self._delay_s:g} s"
        return f"Failsafe: {t.cause.value}: {act}"

    def _decide(self, events: tuple[str, ...]) -> Decision:
        best = NO_FAILSAFE
        for cause, entry in self._entries.items():
            if entry.trigger.action <= Action.WARN:
                continue
            waiting = not self._engaged(entry)
            effective = Action.HOLD if waiting else entry.trigger.action
            if effective > best.action or (effective == best.action and best.delaying and not waiting):
                best = Decision(effective, cause, waiting, entry.engage_us if waiting else 0)
        return Decision(best.action, best.cause, best.delaying, best.until_us, events)
