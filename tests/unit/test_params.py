"""The parameter table: declared once, validated on every write."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from autopilot.control.gains import AttitudeGains, PositionGains
from autopilot.params import PARAMS, ParamError, ParamStore, ParamType, markdown_table


def test_every_declaration_is_complete_and_unique() -> None:
    names = [p.name for p in PARAMS]
    assert len(names) == len(set(names))
    for p in PARAMS:
        assert len(p.name) <= 16, p.name  # MAVLink param_id is 16 bytes
        assert p.name == p.name.upper()
        assert p.min <= p.default <= p.max
        assert p.description and p.group
        if p.type is ParamType.INT:
            assert p.default == int(p.default)


def test_defaults_and_set_get() -> None:
    store = ParamStore()
    assert store.get("MPC_TILTMAX_AIR") == 35.0
    assert store.set("MPC_TILTMAX_AIR", 40) == 40.0
    assert store.get("MPC_TILTMAX_AIR") == 40.0


@pytest.mark.parametrize(
    ("name", "value", "message"),
    [
        ("MPC_TILTMAX_AIR", 90.0, "outside"),
        ("MPC_TILTMAX_AIR", math.nan, "finite"),
        ("ATT_LAW", 0.5, "integer"),
        ("ATT_LAW", 2, "outside"),
        ("NO_SUCH_PARAM", 1.0, "unknown"),
    ],
)
def test_bad_writes_are_refused_and_keep_the_old_value(name: str, value: float, message: str) -> None:
    store = ParamStore()
    before = store.snapshot()
    with pytest.raises(ParamError, match=message):
        store.set(name, value)
    assert store.snapshot() == before


def test_gains_convert_units_once() -> None:
    store = ParamStore({"MPC_TILTMAX_AIR": 30.0, "PC_Y_P": 2.0, "ATT_LAW": 1})
    pos = PositionGains.from_params(store)
    att = AttitudeGains.from_params(store)
    assert pos.tilt_max_rad == pytest.approx(math.radians(30.0))
    assert pos.kp[1] == 2.0
    assert att.geometric


def test_parameter_docs_are_generated_from_the_table() -> None:
    doc = Path(__file__).resolve().parents[2] / "docs" / "parameters.md"
    assert doc.read_text(encoding="utf-8") == markdown_table(), (
        "run: python -m autopilot.params > docs/parameters.md"
    )
