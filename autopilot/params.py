"""The parameter store over the one table of :mod:`autopilot.param_table`: validation on every write,
persistence to a parameter file, and the generated reference (``docs/parameters.md``).

The declarations (:class:`ParamDef`, :data:`PARAMS`) live in :mod:`autopilot.param_table`; they are
re-exported here because the store, the MAVLink parameter service and the tests name them together.
"""

from __future__ import annotations

import contextlib
import math
import os
import re
import tempfile
from collections.abc import Iterator, Mapping
from pathlib import Path

from autopilot.param_table import PARAMS, PARAMS_BY_NAME, ParamDef, ParamType

__all__ = [
    "PARAMS",
    "PARAMS_BY_NAME",
    "ParamDef",
    "ParamError",
    "ParamStore",
    "ParamType",
    "format_params",
    "load_params",
    "markdown_table",
    "parse_params",
    "save_params",
]


class ParamError(ValueError):
    """A parameter name is unknown or a value is outside its declared range."""


class ParamStore:
    """Current values of the parameters in :data:`PARAMS`, validated on every write.

    Index order is declaration order and never changes while a process runs, which is what the
    MAVLink parameter protocol's ``param_index`` needs.
    """

    __slots__ = ("_values",)

    def __init__(self, overrides: Mapping[str, float] | None = None) -> None:
        self._values: dict[str, float] = {p.name: p.default for p in PARAMS}
        for name, value in (overrides or {}).items():
            self.set(name, value)

    def __iter__(self) -> Iterator[ParamDef]:
        return iter(PARAMS)

    def __len__(self) -> int:
        return len(PARAMS)

    def get(self, name: str) -> float:
        """Value of ``name``; raises :class:`ParamError` if unknown."""
        try:
            return self._values[name]
        except KeyError:
            raise ParamError(f"unknown parameter {name!r}") from None

    def get_int(self, name: str) -> int:
        """Value of an integer parameter."""
        return int(self.get(name))

    def validate(self, name: str, value: float) -> float:
        """Return ``value`` coerced to the parameter's type, or raise :class:`ParamError`."""
        definition = PARAMS_BY_NAME.get(name)
        if definition is None:
            raise ParamError(f"unknown parameter {name!r}")
        v = float(value)
        if not math.isfinite(v):
            raise ParamError(f"{name}: value must be finite, got {value!r}")
        if definition.type is ParamType.INT and v != math.floor(v):
            raise ParamError(f"{name}: integer parameter, got {value!r}")
        if not definition.min <= v <= definition.max:
            raise ParamError(
                f"{name}: {v:g} outside [{definition.min:g}, {definition.max:g}] {definition.unit}".rstrip()
            )
        return v

    def set(self, name: str, value: float) -> float:
        """Validate and store; returns the stored value. The old value is kept on error."""
        v = self.validate(name, value)
        self._values[name] = v
        return v

    def snapshot(self) -> dict[str, float]:
        """A copy of all current values."""
        return dict(self._values)


# --- persistence ------------------------------------------------------------------------------------
#
# File format (version 1), a subset of TOML so that any TOML reader can also read it:
#
#     # comment lines and trailing "# ..." comments are ignored, as are blank lines
#     MPC_XY_CRUISE = 7.5
#     SYS_AUTOSTART = 4010
#
# * One ``NAME = value`` per line; NAME is a parameter of :data:`PARAMS` (a TOML bare key).
# * value is a decimal number: an integer (``4010``, ``-3``) or a float with a fraction and/or an
#   exponent (``7.5``, ``1e-05``, ``2.5E+3``); TOML's ``_`` digit separators are allowed. No strings,
#   tables, booleans, ``inf`` or ``nan``.
# * Written files hold only the values that differ from the declared default (as PX4 saves only
#   changed parameters): a parameter left alone follows the default of the software that runs. Floats
#   are written with ``repr`` (shortest text that reads back to the same double), so a save/load round
#   trip is exact.

_DIGITS = r"[0-9](?:_?[0-9])*"
_NUMBER_RE = re.compile(rf"[+-]?(?:0|[1-9](?:_?[0-9])*)(?:\.{_DIGITS})?(?:[eE][+-]?{_DIGITS})?", re.ASCII)
_NAME_RE = re.compile(r"[A-Za-z0-9_-]+", re.ASCII)
_FILE_HEADER = (
    "# pyquad-autopilot parameters, format 1: NAME = value per line (a TOML subset).\n"
    "# Only values that differ from the default are listed.\n"
)


def format_params(store: ParamStore) -> str:
    """The text :func:`save_params` writes for ``store`` (header comment + non-default values)."""
    lines = [_FILE_HEADER]
    for p in PARAMS:
        value = store.get(p.name)
        if value == p.default:
            continue
        text = str(int(value)) if p.type is ParamType.INT else repr(float(value))
        lines.append(f"{p.name} = {text}\n")
    return "".join(lines)


def save_params(store: ParamStore, path: str | os.PathLike[str]) -> None:
    """Write the non-default values of ``store`` to ``path`` atomically (format above).

    The text goes to a temporary file in the same directory, is flushed to disk, and then replaces
    ``path`` with :func:`os.replace`, so a reader or a crash sees either the old file or the new one,
    never half of one. The file is created with mode 0600 (``tempfile.mkstemp``).
    """
    target = Path(path)
    text = format_params(store)
    fd, tmp_name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="\n") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp_name, target)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp_name)
        raise
    # make the rename itself durable (POSIX; not possible on every platform or file system)
    with contextlib.suppress(OSError):
        dir_fd = os.open(target.parent, os.O_RDONLY)
        try:
            os.fsync(dir_fd)
        finally:
            os.close(dir_fd)


def parse_params(text: str, source: str = "<params>") -> dict[str, float]:
    """Validated values of a parameter file's ``text``; :class:`ParamError` names the line and parameter.

    Every value is checked by :meth:`ParamStore.validate` (range, type, finite). Unknown names and
    names given twice are errors too. ``source`` only labels the messages.
    """
    checker = ParamStore()
    values: dict[str, float] = {}
    for lineno, raw in enumerate(text.splitlines(), start=1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        name, eq, value_text = (part.strip() for part in line.partition("="))
        where = f"{source}:{lineno}"
        if not eq or not _NAME_RE.fullmatch(name):
            raise ParamError(f"{where}: expected 'NAME = value', got {raw.strip()!r}")
        if name not in PARAMS_BY_NAME:
            raise ParamError(f"{where}: unknown parameter {name!r}")
        if name in values:
            raise ParamError(f"{where}: {name} given twice")
        if not _NUMBER_RE.fullmatch(value_text):
            raise ParamError(f"{where}: {name}: not a number: {value_text!r}")
        try:
            values[name] = checker.validate(name, float(value_text))
        except (ParamError, OverflowError) as err:
            raise ParamError(f"{where}: {err}") from None
    return values


def load_params(path: str | os.PathLike[str]) -> ParamStore:
    """A store with the defaults overridden by the file at ``path``; defaults when there is no file.

    Raises :class:`ParamError` (naming file, line and parameter) on content that is not valid: bad
    syntax, an unknown or repeated name, or a value the table refuses. Other I/O errors propagate.
    """
    target = Path(path)
    try:
        text = target.read_text(encoding="utf-8")
    except FileNotFoundError:
        return ParamStore()
    except UnicodeDecodeError as err:
        raise ParamError(f"{target}: not UTF-8 text ({err.reason} at byte {err.start})") from None
    return ParamStore(parse_params(text, str(target)))


def markdown_table() -> str:
    """The parameter reference (docs/parameters.md) generated from :data:`PARAMS`."""
    lines = [
        "# Parameters",
        "",
        "Generated from `autopilot/params.py` by `python -m autopilot.params`; do not edit.",
        "",
    ]
    group = None
    for p in PARAMS:
        if p.group != group:
            group = p.group
            lines += [
                "",
                f"## {group}",
                "",
                "| name | type | default | min | max | unit | meaning |",
                "|---|---|---|---|---|---|---|",
            ]
        cells = (
            f"`{p.name}`",
            p.type.value,
            f"{p.default:g}",
            f"{p.min:g}",
            f"{p.max:g}",
            p.unit,
            p.description,
        )
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    print(markdown_table(), end="")
