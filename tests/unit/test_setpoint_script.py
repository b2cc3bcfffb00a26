"""The ``--script`` setpoints and their feeder (autopilot.setpoint_script)."""

from __future__ import annotations

import logging
from dataclasses import replace

import pytest

from autopilot.nav.navigator import Navigator
from autopilot.nav.safety import HEALTHY
from autopilot.nav.types import FlightMode
from autopilot.params import ParamStore
from autopilot.setpoint_script import ScriptFeeder, SetpointScript, parse_script
from tests.unit.nav_bench import state_at


def test_parse_and_the_item_in_force() -> None:
    script = SetpointScript(parse_script("0:0,0,5;10:10,0,5"))
    first, later = script.setpoint(3.0, 7), script.setpoint(12.0, 8)
    assert first is not None and later is not None
    assert (first.pos_enu_m, first.timestamp_us) == ((0.0, 0.0, 5.0), 7)
    assert later.pos_enu_m == (10.0, 0.0, 5.0)
    assert script.armed(0.0)


def test_an_arming_refusal_is_logged_once_per_reason_and_arming_follows_when_it_clears(
    caplog: pytest.LogCaptureFixture,
) -> None:
    nav = Navigator(ParamStore({}))
    feeder = ScriptFeeder(SetpointScript(parse_script("0:0,0,5")))
    nav.commander.health = replace(HEALTHY, estimate_ok=False)
    caplog.set_level(logging.WARNING, logger="autopilot")
    for k in range(5):
        feeder.feed(nav, 0, 20_000 * k, state_at(20_000 * k))
    refusals = [r.getMessage() for r in caplog.records if r.getMessage().startswith("script:")]
    assert len(refusals) == 1, refusals
    assert "Arming denied" in refusals[0]
    assert not nav.armed
    nav.commander.health = HEALTHY
    feeder.feed(nav, 0, 200_000, state_at(200_000))
    assert nav.armed and nav.mode is FlightMode.OFFBOARD
