"""The typed messages' direct ``__init__`` (autopilot.messages.direct_init) against the dataclass's own."""

from __future__ import annotations

import dataclasses
import inspect
from dataclasses import MISSING, dataclass, fields
from typing import Any

import pytest

from autopilot.messages import MESSAGE_TYPES, direct_init


def _reference(cls: type[Any]) -> type[Any]:
    """The same fields as ``cls`` in a plain frozen slotted dataclass (the dataclass's own __init__)."""
    spec = [
        (
            f.name,
            f.type,
            dataclasses.field(default=f.default) if f.default is not MISSING else dataclasses.field(),
        )
        for f in fields(cls)
    ]
    return dataclasses.make_dataclass(f"Ref{cls.__name__}", spec, frozen=True, slots=True)


def _values(cls: type[Any], salt: int) -> dict[str, Any]:
    """Distinct, type-shaped values for every field of ``cls``."""
    out: dict[str, Any] = {}
    for i, f in enumerate(fields(cls)):
        x = salt * 100 + i
        out[f.name] = (
            (x + 0.5, x + 1.5, x + 2.5) if "tuple" in str(f.type) or "Vec" in str(f.type) else x + 0.25
        )
    return out


@pytest.mark.parametrize("cls", MESSAGE_TYPES, ids=lambda c: c.__name__)
def test_direct_init_stores_what_the_dataclass_init_stores(cls: type[Any]) -> None:
    ref = _reference(cls)
    names = [f.name for f in fields(cls)]
    assert list(inspect.signature(cls.__init__).parameters)[1:] == names
    values = _values(cls, 3)
    positional = cls(*values.values())
    keywords = cls(**values)
    expected = ref(**values)
    for name in names:
        assert getattr(positional, name) == getattr(keywords, name) == getattr(expected, name)
    assert positional == keywords and hash(positional) == hash(keywords)
    required = {f.name: values[f.name] for f in fields(cls) if f.default is MISSING}
    with_defaults, ref_defaults = cls(**required), ref(**required)
    for name in names:
        assert getattr(with_defaults, name) == getattr(ref_defaults, name)
    changed = dataclasses.replace(positional, **{names[0]: 42})
    assert getattr(changed, names[0]) == 42 and getattr(positional, names[0]) != 42
    with pytest.raises(dataclasses.FrozenInstanceError):
        setattr(positional, names[0], 7)
    with pytest.raises(TypeError):
        cls(*values.values(), 1.0)  # one argument too many, as with the dataclass's __init__


def test_direct_init_refuses_what_it_cannot_reproduce() -> None:
    @dataclass(frozen=True, slots=True)
    class WithFactory:
        a: list[int] = dataclasses.field(default_factory=list)

    @dataclass(frozen=True, slots=True)
    class WithPostInit:
        a: int

        def __post_init__(self) -> None:
            pass

    for cls in (WithFactory, WithPostInit):
        with pytest.raises(TypeError):
            direct_init(cls)
