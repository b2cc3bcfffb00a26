"""Process runtime helpers: niceness (the real-time loop's scheduling share) and pair placement."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from autopilot import runtime
from sitl import placement


def test_raise_priority_sets_the_niceness_or_reports_that_it_could_not() -> None:
    """Run in a child so this test process keeps its own niceness."""
    code = (
        "import os; from autopilot import runtime; "
        "ok = runtime.raise_priority(-3); print(ok, os.getpriority(os.PRIO_PROCESS, 0))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=60)
    ok, nice = out.stdout.split()
    if ok == "True":
        assert int(nice) == -3
    else:  # not permitted (no root, no CAP_SYS_NICE): left as inherited
        assert int(nice) == os.getpriority(os.PRIO_PROCESS, 0)
    if os.geteuid() == 0:
        assert ok == "True"  # root may always lower it


@pytest.mark.parametrize("value", [-21, 20, 100])
def test_niceness_outside_the_linux_range_is_refused(value: int) -> None:
    with pytest.raises(ValueError, match="--nice"):
        runtime.raise_priority(value)


def test_placement_without_busy_polling_shares_one_cpu_in_lockstep_and_none_in_real_time() -> None:
    assert placement.place_pair("auto", lockstep=True, auto_busy=False) == placement.PairPlacement(
        placement.lockstep_cpu(), None
    )
    assert placement.place_pair("auto", lockstep=False) == placement.PairPlacement(None, None)
    assert placement.place_pair("none", lockstep=True) == placement.PairPlacement(None, None)


@pytest.mark.parametrize(
    ("choice", "lockstep", "busy_poll", "message"),
    [
        ("999", True, False, "--cpu"),
        ("fast", True, False, "--cpu"),
        ("auto", False, True, "--busy-poll is for lockstep"),
    ],
)
def test_bad_placements_are_refused_naming_the_option(
    choice: str, lockstep: bool, busy_poll: bool, message: str
) -> None:
    with pytest.raises(ValueError, match=message):
        placement.place_pair(choice, lockstep=lockstep, busy_poll=busy_poll)
