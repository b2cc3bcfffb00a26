"""The failsafe state machine stepped by hand with an injected clock (after PX4's ``failsafe_test.cpp``:
general, takeover, takeover denied, degraded), no sleeps."""

from __future__ import annotations

from autopilot.nav.failsafe import Action, Cause, Clear, Failsafe, Trigger

S = 1_000_000  # µs per second
DLL = Trigger(Cause.GCS_LINK_LOST, Action.RTL)
OFFBOARD = Trigger(Cause.OFFBOARD_LOST, Action.HOLD, Clear.WHEN_CONDITION_CLEARS, deferrable=False)
FENCE = Trigger(Cause.GEOFENCE, Action.HOLD, deferrable=False)
BAT_CRIT = Trigger(Cause.BATTERY_CRITICAL, Action.RTL)
BAT_EMERG = Trigger(Cause.BATTERY_EMERGENCY, Action.LAND, Clear.ON_DISARM, deferrable=False)
BAT_LOW = Trigger(Cause.BATTERY_LOW, Action.WARN)
TERM = Trigger(Cause.SIMULATOR_LOST, Action.TERMINATE, Clear.NEVER, deferrable=False)


def step(fs: Failsafe, t_s: float, *triggers: Trigger, armed: bool = True) -> tuple[Action, bool]:
    d = fs.update(round(t_s * S), tuple(triggers), armed=armed)
    return d.action, d.delaying


def test_nothing_holds_nothing_happens() -> None:
    fs = Failsafe(5.0)
    for k in range(10):
        assert step(fs, k * 0.02) == (Action.NONE, False)
    assert fs.active == ()


def test_link_loss_holds_for_the_delay_then_returns_and_stays_after_the_link_comes_back() -> None:
    fs = Failsafe(5.0)
    assert step(fs, 0.0) == (Action.NONE, False)
    d = fs.update(1 * S, (DLL,), armed=True)
    assert (d.action, d.delaying, d.until_us, d.cause) == (Action.HOLD, True, 6 * S, Cause.GCS_LINK_LOST)
    assert d.events == ("Failsafe: data link lost: hold, return in 5 s",)
    assert step(fs, 5.98, DLL) == (Action.HOLD, True)
    assert step(fs, 6.0, DLL) == (Action.RTL, False)
    # the link returns: the Return stays until a mode change or disarm (ClearCondition::OnModeChangeOrDisarm)
    assert step(fs, 7.0) == (Action.RTL, False)
    assert fs.on_user_mode_change() == ("Failsafe cleared (mode changed): data link lost",)
    assert step(fs, 7.02) == (Action.NONE, False)


def test_link_returning_during_the_hold_delay_cancels_the_failsafe() -> None:
    fs = Failsafe(5.0)
    step(fs, 0.0, DLL)
    assert step(fs, 3.0, DLL) == (Action.HOLD, True)
    d = fs.update(3 * S + 20_000, (), armed=True)
    assert (d.action, d.events) == (Action.NONE, ("Failsafe cleared: data link lost",))
    assert step(fs, 10.0) == (Action.NONE, False)


def test_takeover_during_the_hold_delay() -> None:
    """PX4 ``takeover``: the operator changes mode during the delay: the failsafe is theirs to end."""
    fs = Failsafe(5.0)
    step(fs, 0.0, DLL)
    assert fs.user_may_change_mode()
    fs.on_user_mode_change()
    # the condition still holds but started before: edge-triggered, no new action
    for t in (0.1, 5.0, 6.0, 30.0):
        assert step(fs, t, DLL) == (Action.NONE, False)
    # it ends and starts again: a new failsafe
    step(fs, 31.0)
    assert step(fs, 32.0, DLL) == (Action.HOLD, True)


def test_takeover_denied_once_an_on_disarm_or_never_action_engaged() -> None:
    """PX4 ``takeover_denied``: a battery-emergency landing and a termination cannot be taken over."""
    fs = Failsafe(5.0)
    assert step(fs, 0.0, BAT_EMERG) == (Action.LAND, False)
    assert not fs.user_may_change_mode()
    fs.on_user_mode_change()
    assert step(fs, 0.02, BAT_EMERG) == (Action.LAND, False)
    fs2 = Failsafe(5.0)
    assert step(fs2, 0.0, TERM) == (Action.TERMINATE, False)
    step(fs2, 1.0, armed=False)  # terminate never clears, not even on disarm
    assert step(fs2, 2.0, armed=False) == (Action.TERMINATE, False)
    fs2.reset()
    assert step(fs2, 3.0) == (Action.NONE, False)


def test_degraded_the_most_severe_action_wins() -> None:
    """PX4 ``degraded``: several failsafes at once; the most severe is flown, the others wait."""
    fs = Failsafe(5.0)
    step(fs, 0.0, DLL)
    assert step(fs, 6.0, DLL) == (Action.RTL, False)
    # battery emergency on top: Land at once (an action already engaged, no second delay)
    d = fs.update(7 * S, (DLL, BAT_EMERG), armed=True)
    assert (d.action, d.cause) == (Action.LAND, Cause.BATTERY_EMERGENCY)
    assert fs.active == (Cause.GCS_LINK_LOST, Cause.BATTERY_EMERGENCY)
    # a lesser one meanwhile changes nothing
    assert step(fs, 8.0, DLL, BAT_EMERG, FENCE) == (Action.LAND, False)


def test_rc_return_and_link_land_together_lands() -> None:
    """Matrix D9: two failsafes together, Return and Land: Land."""
    fs = Failsafe(0.0)
    dll_land = Trigger(Cause.GCS_LINK_LOST, Action.LAND)
    assert step(fs, 0.0, BAT_CRIT, dll_land) == (Action.LAND, False)


def test_offboard_loss_is_not_deferred_and_clears_with_its_condition() -> None:
    fs = Failsafe(5.0)
    assert step(fs, 0.0, OFFBOARD) == (Action.HOLD, False)
    assert step(fs, 1.0, OFFBOARD) == (Action.HOLD, False)
    assert step(fs, 1.02) == (Action.NONE, False)


def test_geofence_is_immediate_and_clears_on_mode_change() -> None:
    fs = Failsafe(5.0)
    assert step(fs, 0.0, FENCE) == (Action.HOLD, False)
    assert step(fs, 1.0) == (Action.HOLD, False)  # back inside: still holding until the operator acts
    fs.on_user_mode_change()
    assert step(fs, 1.02) == (Action.NONE, False)


def test_warnings_warn_once_and_fly_nothing() -> None:
    fs = Failsafe(5.0)
    d = fs.update(0, (BAT_LOW,), armed=True)
    assert (d.action, d.events) == (Action.NONE, ("Warning: battery low",))
    assert fs.update(S, (BAT_LOW,), armed=True).events == ()


def test_disarm_clears_everything_but_terminate_and_conditions_start_again_at_arming() -> None:
    fs = Failsafe(0.0)
    assert step(fs, 0.0, BAT_CRIT) == (Action.RTL, False)
    d = fs.update(S, (BAT_CRIT,), armed=False)
    assert d.action is Action.NONE
    assert "Failsafe cleared (disarmed): battery critical" in d.events
    assert step(fs, 2.0, BAT_CRIT, armed=False) == (Action.NONE, False)
    # armed with the condition still there: it starts now
    assert step(fs, 3.0, BAT_CRIT) == (Action.RTL, False)


def test_zero_hold_delay_engages_at_once() -> None:
    fs = Failsafe(0.0)
    assert step(fs, 0.0, DLL) == (Action.RTL, False)


def test_hold_delay_is_read_when_a_condition_starts() -> None:
    fs = Failsafe(5.0)
    fs.set_hold_delay(2.0)
    step(fs, 0.0, DLL)
    assert step(fs, 1.98, DLL) == (Action.HOLD, True)
    assert step(fs, 2.0, DLL) == (Action.RTL, False)
