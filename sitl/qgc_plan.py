"""QGroundControl ``.plan`` files: the mission items a scenario flies, as MISSION_ITEM_INT would carry them.

A ``.plan`` is JSON (``fileType`` "Plan"); its ``mission.items`` are ``SimpleItem`` entries (one MAVLink
mission item each: ``command``, ``frame``, the seven ``params`` with ``null`` for NaN, ``autoContinue``)
and ``ComplexItem`` entries (survey, corridor scan, structure scan) whose generated items QGroundControl
stores under ``TransectStyleComplexItem.Items`` (or ``Items``); those are flattened in order. The planned
home is ``mission.plannedHomePosition`` ([lat, lon, alt AMSL]).

Every mistake is a :class:`PlanError` naming the file and the item.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from autopilot.geodesy import LocalFrame

# MAV_FRAME values a mission item may use here: global (AMSL), relative to home, relative to terrain
# (the _INT variants too), and MISSION for commands without a position
_FRAMES = {0, 2, 3, 5, 6, 10, 11}
_NAV_WAYPOINT, _NAV_RTL, _NAV_TAKEOFF = 16, 20, 22
_FRAME_GLOBAL_RELATIVE_ALT_INT = 6


class PlanError(ValueError):
    """A ``.plan`` file that cannot be flown: ``FILE: WHERE: what was expected``."""


@dataclass(frozen=True, slots=True)
class PlanItem:
    """One mission item (MISSION_ITEM_INT's fields; ``lat_deg``/``lon_deg`` in degrees)."""

    command: int
    frame: int
    param1: float
    param2: float
    param3: float
    param4: float
    lat_deg: float
    lon_deg: float
    alt_m: float
    autocontinue: bool = True


@dataclass(frozen=True, slots=True)
class Plan:
    """The mission of a ``.plan`` file and its planned home ``(lat, lon, alt AMSL)`` (None if absent)."""

    items: tuple[PlanItem, ...]
    home: tuple[float, float, float] | None


def load_plan(path: Path) -> Plan:
    """The mission of ``path``.

    Raises:
        PlanError: unreadable, not JSON, not a Plan, or an item that is not a usable mission item.
    """
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise PlanError(f"{path}: cannot be read ({exc.strerror})") from None
    except json.JSONDecodeError as exc:
        raise PlanError(f"{path}: not JSON ({exc})") from None
    if not isinstance(data, Mapping) or data.get("fileType") != "Plan":
        raise PlanError(f'{path}: expected a QGroundControl plan ("fileType": "Plan")')
    mission = data.get("mission")
    if not isinstance(mission, Mapping) or not isinstance(mission.get("items"), list):
        raise PlanError(f"{path}: mission.items: expected a list of mission items")
    items: list[PlanItem] = []
    for i, entry in enumerate(mission["items"]):
        where = f"mission.items[{i}]"
        generated = _generated_items(path, entry, where)
        if generated is None:
            items.append(_item(path, entry, where))
        else:
            items.extend(_item(path, g, f"{where}.Items[{j}]") for j, g in enumerate(generated))
    if not items:
        raise PlanError(f"{path}: mission.items: expected at least one mission item")
    return Plan(tuple(items), _home(path, mission.get("plannedHomePosition")))


def _generated_items(path: Path, entry: object, where: str) -> Sequence[Mapping[str, Any]] | None:
    """None for a SimpleItem; a ComplexItem's generated items."""
    if not isinstance(entry, Mapping):
        raise PlanError(f"{path}: {where}: expected an object")
    kind = entry.get("type")
    if kind == "SimpleItem":
        return None
    if kind == "ComplexItem":
        inner = entry.get("TransectStyleComplexItem", entry)
        generated = inner.get("Items") if isinstance(inner, Mapping) else None
        if not isinstance(generated, list) or not all(isinstance(g, Mapping) for g in generated):
            raise PlanError(
                f"{path}: {where}: a {entry.get('complexItemType', 'complex')} item without its generated "
                "Items (save the plan again from QGroundControl)"
            )
        return generated
    raise PlanError(f"{path}: {where}.type: expected SimpleItem or ComplexItem, got {kind!r}")


def _number(value: object) -> float | None:
    if value is None:
        return math.nan  # QGroundControl writes NaN as null
    if isinstance(value, bool) or not isinstance(value, int | float):
        return None
    return float(value)


def _item(path: Path, entry: Mapping[str, Any], where: str) -> PlanItem:
    command, frame, params = entry.get("command"), entry.get("frame"), entry.get("params")
    if isinstance(command, bool) or not isinstance(command, int) or not 0 <= command < 65536:
        raise PlanError(f"{path}: {where}.command: expected a MAV_CMD number, got {command!r}")
    if frame not in _FRAMES:
        raise PlanError(f"{path}: {where}.frame: expected a MAV_FRAME of {sorted(_FRAMES)}, got {frame!r}")
    values = [_number(p) for p in params] if isinstance(params, list) and len(params) == 7 else None
    if values is None or any(v is None for v in values):
        raise PlanError(f"{path}: {where}.params: expected 7 numbers (null for NaN), got {params!r}")
    p1, p2, p3, p4, lat, lon, alt = (float(v) for v in values if v is not None)
    positioned = frame != 2  # MAV_FRAME_MISSION: a command without a position
    if positioned and not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0 and math.isfinite(alt)):
        raise PlanError(
            f"{path}: {where}.params: latitude, longitude or altitude out of range: {lat, lon, alt}"
        )
    return PlanItem(command, int(frame), p1, p2, p3, p4, lat, lon, alt, bool(entry.get("autoContinue", True)))


def _home(path: Path, value: object) -> tuple[float, float, float] | None:
    if value is None:
        return None
    if (
        not isinstance(value, list)
        or len(value) != 3
        or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in value)
    ):
        raise PlanError(f"{path}: mission.plannedHomePosition: expected [lat, lon, alt], got {value!r}")
    return (float(value[0]), float(value[1]), float(value[2]))


def waypoint_mission(
    waypoints: Sequence[tuple[float, float, float]], home: tuple[float, float, float]
) -> list[PlanItem]:
    """Takeoff to the first waypoint's height, the waypoints (E, N, U about ``home`` [m]; relative
    altitude items, 0.5 m acceptance), return to launch: what a scenario's inline waypoints fly."""
    frame = LocalFrame(*home)
    items = [PlanItem(_NAV_TAKEOFF, _FRAME_GLOBAL_RELATIVE_ALT_INT, 0.0, 0.0, 0.0, math.nan,
                      home[0], home[1], waypoints[0][2])]  # fmt: skip
    for e, n, u in waypoints:
        lat, lon, _ = frame.enu_to_geodetic(e, n, 0.0)
        items.append(
            PlanItem(_NAV_WAYPOINT, _FRAME_GLOBAL_RELATIVE_ALT_INT, 0.0, 0.5, 0.0, math.nan, lat, lon, u)
        )
    items.append(PlanItem(_NAV_RTL, 2, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))
    return items
