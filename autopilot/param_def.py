"""What a parameter declaration is: :class:`ParamDef` and the two shorthands the tables write it with.

The tables themselves are :mod:`autopilot.param_table` (flight control, navigation, failsafes) and
:mod:`autopilot.param_manual` (stick input and the manual modes).
"""

from __future__ import annotations

import enum
from dataclasses import dataclass


class ParamType(enum.Enum):
    """Storage type on the wire (MAVLink MAV_PARAM_TYPE_REAL32 / INT32)."""

    FLOAT = "float"
    INT = "int"


@dataclass(frozen=True, slots=True)
class ParamDef:
    """Declaration of one parameter.

    Attributes:
        name: MAVLink name, at most 16 characters, upper snake case.
        type: float or int.
        default: value at first boot.
        min: smallest accepted value (inclusive).
        max: largest accepted value (inclusive).
        unit: display unit ("" when dimensionless).
        description: physical meaning, one sentence.
        group: documentation group.
    """

    name: str
    type: ParamType
    default: float
    min: float
    max: float
    unit: str
    description: str
    group: str


def float_param(
    name: str, default: float, lo: float, hi: float, unit: str, group: str, description: str
) -> ParamDef:
    """A float parameter."""
    return ParamDef(name, ParamType.FLOAT, default, lo, hi, unit, description, group)


def int_param(name: str, default: int, lo: int, hi: int, unit: str, group: str, description: str) -> ParamDef:
    """An int parameter."""
    return ParamDef(name, ParamType.INT, float(default), float(lo), float(hi), unit, description, group)
