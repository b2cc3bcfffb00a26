"""The typed messages: frozen, slotted dataclasses, each stamped with ``timestamp_us`` first."""

from __future__ import annotations

import dataclasses
import inspect
from typing import Any

import pytest

from autopilot import messages
from autopilot.messages import MESSAGE_TYPES


def test_message_types_lists_every_message_of_the_module() -> None:
    declared = {
        obj
        for obj in vars(messages).values()
        if isinstance(obj, type) and dataclasses.is_dataclass(obj) and obj.__module__ == messages.__name__
    }
    assert set(MESSAGE_TYPES) == declared


@pytest.mark.parametrize("cls", MESSAGE_TYPES, ids=lambda c: c.__name__)
def test_message_is_frozen_slotted_and_stamped(cls: type[Any]) -> None:
    fields = dataclasses.fields(cls)
    assert fields[0].name == "timestamp_us"
    values = [1.0 for _ in fields]
    msg = cls(*values)
    assert "__slots__" in vars(cls) and not hasattr(msg, "__dict__")
    assert msg == cls(**{f.name: v for f, v in zip(fields, values, strict=True)})
    with pytest.raises(dataclasses.FrozenInstanceError):
        msg.timestamp_us = 7
    changed = dataclasses.replace(msg, timestamp_us=42)
    assert changed.timestamp_us == 42 and msg.timestamp_us == 1.0


@pytest.mark.parametrize("cls", list(messages.FAST_INITS), ids=lambda c: c.__name__)
def test_written_out_constructor_is_the_dataclass_s(cls: type[Any]) -> None:
    """The fast constructors of the hot messages take exactly the fields, with the same defaults, and
    store exactly what they are given (positionally, by keyword, or by default)."""
    fields = dataclasses.fields(cls)
    params = list(inspect.signature(cls.__init__).parameters.values())[1:]
    assert [p.name for p in params] == [f.name for f in fields]
    for p, f in zip(params, fields, strict=True):
        expected = inspect.Parameter.empty if f.default is dataclasses.MISSING else f.default
        assert p.default == expected, f.name
    values = [object() for _ in fields]
    by_position, by_keyword = cls(*values), cls(**{f.name: v for f, v in zip(fields, values, strict=True)})
    for f, v in zip(fields, values, strict=True):
        assert getattr(by_position, f.name) is v
        assert getattr(by_keyword, f.name) is v
    required = [v for f, v in zip(fields, values, strict=True) if f.default is dataclasses.MISSING]
    defaulted = cls(*required)
    for f in fields:
        if f.default is not dataclasses.MISSING:
            assert getattr(defaulted, f.name) is f.default
    with pytest.raises(TypeError):
        cls(*values, 1.0)  # one argument too many
    assert cls.__init__.__qualname__ == f"{cls.__qualname__}.__init__"
