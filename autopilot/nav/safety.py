"""The commander's conditions: what triggers a failsafe, and what refuses arming (pure functions).

Each position-loop period the commander gathers a :class:`Conditions` (the flight core's health of its
inputs, the link and offboard timers, the battery, the fence) and asks :func:`failsafe_triggers` for the
:class:`~autopilot.nav.failsafe.Trigger` list that :class:`~autopilot.nav.failsafe.Failsafe` decides
on, and :func:`arming_refusal` whether arming is allowed. The parameter meanings are PX4's
(``commander_params.yaml``, ``failsafe.cpp``); the action numbers are PX4's, mapped here to
:class:`~autopilot.nav.failsafe.Action`.
"""

from __future__ import annotations

from dataclasses import dataclass

from autopilot.nav.failsafe import Action, Cause, Clear, Trigger
from autopilot.nav.types import FlightMode
from autopilot.params import ParamStore

# NAV_DLL_ACT and NAV_RCL_ACT: 0 disabled, 1 Hold, 2 Return, 3 Land, 5 Terminate, 6 Disarm
# (4 unused: Manual in PX4)
_DLL_ACTIONS = {
    0: Action.NONE,
    1: Action.HOLD,
    2: Action.RTL,
    3: Action.LAND,
    5: Action.TERMINATE,
    6: Action.DISARM,
}
# COM_OBL_RC_ACT: 0 Position, 1 Altitude, 2 Manual (no RC, no manual modes: Hold), 3 Return, 4 Land,
# 5 Hold, 6 Terminate, 7 Disarm
_OBL_ACTIONS = {3: Action.RTL, 4: Action.LAND, 6: Action.TERMINATE, 7: Action.DISARM}
# GF_ACTION: 0 none, 1 warn, 2 Hold, 3 Return, 4 Terminate, 5 Land
_GF_ACTIONS = {
    0: Action.NONE,
    1: Action.WARN,
    2: Action.HOLD,
    3: Action.RTL,
    4: Action.TERMINATE,
    5: Action.LAND,
}
# COM_DLL_EXCEPT bits: the modes without a link-loss action
_DLL_EXCEPT_BITS = {FlightMode.AUTO_MISSION: 1, FlightMode.AUTO_LOITER: 2, FlightMode.OFFBOARD: 4}


@dataclass(frozen=True, slots=True)
class Health:
    """What the flight core knows of its inputs this period (all fine by default).

    Attributes:
        sensors_ok: simulator data arrives (False from the wall-clock watchdog's alarm on).
        simulator_lost: the simulator stopped while armed (latched until disarm).
        estimate_ok: the position estimate is valid (GNSS fused within ``EKF2_NOAID_TOUT``).
        local_position: some local position remains (False: only attitude; Descend).
        battery_remaining: charge fraction in [0, 1].
        loop_overrun: the control loop has been overrunning its period.
    """

    sensors_ok: bool = True
    simulator_lost: bool = False
    estimate_ok: bool = True
    local_position: bool = True
    battery_remaining: float = 1.0
    loop_overrun: bool = False


HEALTHY = Health()


@dataclass(frozen=True, slots=True)
class Conditions:
    """Everything the checks read, for one period.

    Attributes:
        health: the core's inputs.
        mode: the mode the operator chose (failsafe actions aside).
        landing: a landing is under way (no link-loss action then, as PX4).
        gcs_lost: a ground station was seen and its HEARTBEATs stopped for ``COM_DL_LOSS_T``.
        offboard_lost: in OFFBOARD, no setpoint for ``COM_OF_LOSS_T``.
        manual_lost: stick input came once and stopped for ``COM_RC_LOSS_T``.
        fence_breach: why the position is outside the geofence, or None.
        terminated: flight termination is in force (only a reboot ends it).
    """

    health: Health
    mode: FlightMode
    landing: bool = False
    gcs_lost: bool = False
    offboard_lost: bool = False
    manual_lost: bool = False
    fence_breach: str | None = None
    terminated: bool = False


def failsafe_triggers(params: ParamStore, c: Conditions) -> tuple[Trigger, ...]:
    """The conditions that hold now, each with the action its parameters give."""
    out: list[Trigger] = []
    h = c.health
    if h.simulator_lost:
        # data came back after a loss: land on what estimate there is (the core stops the motors if none)
        out.append(Trigger(Cause.SIMULATOR_LOST, Action.LAND, Clear.ON_DISARM, deferrable=False))
    if not h.estimate_ok:
        action = Action.LAND if h.local_position else Action.DESCEND
        out.append(Trigger(Cause.ESTIMATE_LOST, action, Clear.ON_DISARM, deferrable=False))
    if (
        c.gcs_lost
        and not c.landing
        and not params.get_int("COM_DLL_EXCEPT") & _DLL_EXCEPT_BITS.get(c.mode, 0)
    ):
        action = _DLL_ACTIONS.get(params.get_int("NAV_DLL_ACT"), Action.NONE)
        out.append(Trigger(Cause.GCS_LINK_LOST, action))
    if c.offboard_lost:
        action = _OBL_ACTIONS.get(params.get_int("COM_OBL_RC_ACT"), Action.HOLD)
        # PX4: a mode fallback, not deferred; the user's offboard resumes when setpoints return
        out.append(Trigger(Cause.OFFBOARD_LOST, action, Clear.WHEN_CONDITION_CLEARS, deferrable=False))
    if c.manual_lost and not c.landing:
        # PX4: NAV_RCL_ACT through the link-loss mapping, deferred by the hold delay, cleared by a
        # mode change or disarm once engaged (failsafe.cpp fromNavDllOrRclActParam)
        action = _DLL_ACTIONS.get(params.get_int("NAV_RCL_ACT"), Action.NONE)
        out.append(Trigger(Cause.MANUAL_CONTROL_LOST, action))
    out.extend(_battery(params, h.battery_remaining))
    if c.fence_breach is not None:
        action = _GF_ACTIONS.get(params.get_int("GF_ACTION"), Action.HOLD)
        out.append(Trigger(Cause.GEOFENCE, action, deferrable=False))
    if h.loop_overrun:
        out.append(Trigger(Cause.LOOP_OVERRUN, Action.WARN))
    return tuple(out)


def _battery(params: ParamStore, remaining: float) -> list[Trigger]:
    """Every level reached holds (an emergency is critical and low too: none of them "clears")."""
    act = params.get_int("COM_LOW_BAT_ACT")
    out: list[Trigger] = []
    if remaining <= params.get("BAT_LOW_THR"):
        out.append(Trigger(Cause.BATTERY_LOW, Action.WARN))
    if remaining <= params.get("BAT_CRIT_THR"):
        out.append(Trigger(Cause.BATTERY_CRITICAL, {2: Action.LAND, 3: Action.RTL}.get(act, Action.WARN)))
    if remaining <= params.get("BAT_EMERGEN_THR"):
        action = Action.LAND if act in (2, 3) else Action.WARN
        out.append(Trigger(Cause.BATTERY_EMERGENCY, action, Clear.ON_DISARM, deferrable=False))
    return out


def arming_refusal(params: ParamStore, c: Conditions, *, has_state: bool, has_home: bool) -> str | None:
    """The first failed pre-arm check, named for STATUSTEXT (PX4 words it "Arming denied: …"), or None.

    Args:
        params: the parameter table.
        c: this period's conditions.
        has_state: a state estimate exists.
        has_home: a home position exists.
    """
    h = c.health
    if c.terminated:
        return "Arming denied: flight terminated, reboot first"
    if not h.sensors_ok:
        return "Arming denied: sensors not healthy (no simulator data)"
    if not has_state or not h.estimate_ok:
        return "Arming denied: no valid position estimate"
    if not has_home:
        return "Arming denied: no home position"
    if h.battery_remaining < params.get("BAT_LOW_THR"):
        return f"Arming denied: battery low ({100.0 * h.battery_remaining:.0f} %)"
    if c.fence_breach is not None:
        return f"Arming denied: vehicle outside the geofence ({c.fence_breach})"
    if h.loop_overrun:
        return "Arming denied: control loop overrunning"
    return None
