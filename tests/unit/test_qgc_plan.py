"""QGroundControl .plan files (sitl.qgc_plan): simple and complex items, NaN as null, the planned home,
and errors that name the file and the item."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import pytest

from sitl.qgc_plan import PlanError, PlanItem, load_plan


def _takeoff(alt: float = 10.0) -> dict[str, Any]:
    return {"type": "SimpleItem", "command": 22, "frame": 3, "autoContinue": True,
            "params": [0, 0, 0, None, 47.3977, 8.5456, alt]}  # fmt: skip


def _waypoint(lat: float, lon: float, alt: float = 10.0) -> dict[str, Any]:
    return {"type": "SimpleItem", "command": 16, "frame": 3, "autoContinue": True,
            "params": [0, 0, 0, None, lat, lon, alt]}  # fmt: skip


def _plan(tmp_path: Path, items: list[Any], home: Any = (47.3977, 8.5456, 488.0)) -> Path:
    mission: dict[str, Any] = {"items": items, "version": 2, "firmwareType": 12, "vehicleType": 2}
    if home is not None:
        mission["plannedHomePosition"] = list(home)
    path = tmp_path / "m.plan"
    path.write_text(json.dumps({"fileType": "Plan", "version": 1, "groundStation": "QGroundControl",
                                "mission": mission}), encoding="utf-8")  # fmt: skip
    return path


def test_simple_items_with_null_as_nan_and_the_planned_home(tmp_path: Path) -> None:
    rtl = {"type": "SimpleItem", "command": 20, "frame": 2, "params": [0, 0, 0, 0, 0, 0, 0]}
    plan = load_plan(_plan(tmp_path, [_takeoff(), _waypoint(47.3980, 8.5460), rtl]))
    assert plan.home == (47.3977, 8.5456, 488.0)
    assert [i.command for i in plan.items] == [22, 16, 20]
    takeoff = plan.items[0]
    assert math.isnan(takeoff.param4) and (takeoff.lat_deg, takeoff.alt_m, takeoff.frame) == (
        47.3977,
        10.0,
        3,
    )
    assert plan.items[2] == PlanItem(20, 2, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, True)


def test_a_survey_is_flattened_into_its_generated_items(tmp_path: Path) -> None:
    generated = [_waypoint(47.1, 8.1), _waypoint(47.2, 8.2)]
    survey = {
        "type": "ComplexItem",
        "complexItemType": "survey",
        "TransectStyleComplexItem": {"Items": generated},
    }
    plan = load_plan(_plan(tmp_path, [_takeoff(), survey, _waypoint(47.3, 8.3)], home=None))
    assert [(i.lat_deg, i.lon_deg) for i in plan.items[1:]] == [(47.1, 8.1), (47.2, 8.2), (47.3, 8.3)]
    assert plan.home is None


@pytest.mark.parametrize(
    ("items", "where"),
    [
        ([], "mission.items: expected at least one"),
        ([{"type": "Fence"}], "mission.items[0].type: expected SimpleItem or ComplexItem"),
        ([{**_takeoff(), "command": "takeoff"}], "mission.items[0].command: expected a MAV_CMD number"),
        ([{**_takeoff(), "frame": 99}], "mission.items[0].frame: expected a MAV_FRAME"),
        ([{**_takeoff(), "params": [0, 0, 0]}], "mission.items[0].params: expected 7 numbers"),
        ([{**_takeoff(), "params": [0, 0, 0, "x", 47, 8, 10]}], "mission.items[0].params: expected 7"),
        ([_takeoff(), _waypoint(95.0, 8.0)], "mission.items[1].params: latitude, longitude or altitude"),
        ([{"type": "ComplexItem", "complexItemType": "survey"}], "mission.items[0]: a survey item without"),
        ([{"type": "ComplexItem", "Items": [{**_waypoint(47, 8), "frame": 42}]}],
         "mission.items[0].Items[0].frame"),
    ],
)  # fmt: skip
def test_a_bad_item_is_named(tmp_path: Path, items: list[Any], where: str) -> None:
    path = _plan(tmp_path, items)
    with pytest.raises(PlanError) as err:
        load_plan(path)
    assert str(err.value).startswith(f"{path}: {where}"), str(err.value)


def test_not_a_plan(tmp_path: Path) -> None:
    path = tmp_path / "x.plan"
    path.write_text('{"fileType": "GeoFence"}', encoding="utf-8")
    with pytest.raises(PlanError, match=r"expected a QGroundControl plan"):
        load_plan(path)
    path.write_text("{", encoding="utf-8")
    with pytest.raises(PlanError, match=r"x\.plan: not JSON"):
        load_plan(path)
    with pytest.raises(PlanError, match=r"cannot be read"):
        load_plan(tmp_path / "none.plan")
    bad_home = _plan(tmp_path, [_takeoff()], home=("a", 1, 2))
    with pytest.raises(PlanError, match=r"plannedHomePosition: expected \[lat, lon, alt\]"):
        load_plan(bad_home)
