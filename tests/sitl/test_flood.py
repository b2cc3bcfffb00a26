"""A MAVLink flood against a hovering vehicle (safety matrix A7, reduced for CI).

``tools/bench_flood.py`` at 3 s per phase instead of 60 (its ``--seconds 60`` is the matrix's size; the
loop-lateness figures it prints belong to the benchmark): foreign HEARTBEATs as fast as one loopback
socket sends, then 1000 refused COMMAND_LONGs a second, while the ground station keeps its 1 Hz
HEARTBEAT. The behaviour must hold whatever the timing: exactly one COMMAND_ACK per command, no
failsafe, at most 10 STATUSTEXT a second once the burst allowance is spent, memory bounded.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from tools.bench_flood import one_run

pytestmark = pytest.mark.sitl


def test_a_flood_gets_one_answer_per_command_and_no_failsafe(tmp_path: Path) -> None:
    flood = one_run(tmp_path, 3.0, True, 1.0)
    assert flood.heartbeats_per_s > 25_000, flood  # the flood did flood (50 000/s asked)
    assert flood.commands_sent >= 2_900, flood
    assert flood.commands_handled >= 2_900, flood  # a few may be lost on UDP (counted, not answered)
    assert flood.acks == flood.commands_handled, flood
    assert not flood.failsafe, flood
    assert flood.texts_per_s_max <= 10, flood
    assert flood.rss_growth_mb < 10.0, flood
    print(f"flood: {flood}")
