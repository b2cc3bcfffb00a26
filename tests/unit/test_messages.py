"""The typed messages: frozen, slotted dataclasses, each stamped with ``timestamp_us`` first."""

from __future__ import annotations

import dataclasses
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
