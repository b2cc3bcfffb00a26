"""The seeded, bounded fuzz run of ``tools/fuzz_mavlink.py`` against a real vehicle (matrix A1/A2 in CI
size; ``python tools/fuzz_mavlink.py --datagrams 1000000`` is the full one)."""

from __future__ import annotations

from pathlib import Path

import pytest

from tools.fuzz_mavlink import run
from tools.mavlink_mutations import MUTATIONS

pytestmark = pytest.mark.sitl


def test_hostile_datagrams_change_nothing_and_are_counted_by_kind(tmp_path: Path) -> None:
    result = run(6000, seed=3, out_dir=tmp_path)
    assert result["processes_alive"]
    assert result["exceptions"] == 0
    assert result["state_changes"] == 0, (result["before"], result["after"])
    sent = result["sent_by_mutation"]
    refused = result["refused_by_kind"]
    # every structured mutation was counted under its kind, once (random bytes add to the kinds too)
    for mutation, kind in MUTATIONS.items():
        assert refused.get(kind, 0) >= sum(n for m, n in sent.items() if MUTATIONS.get(m) == kind), (
            mutation,
            refused,
        )
    structured = sum(n for m, n in sent.items() if m != "random")
    assert result["bad_datagrams"] >= structured
    assert set(sent) == {*MUTATIONS, "random"}
