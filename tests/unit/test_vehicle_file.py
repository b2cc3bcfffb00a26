"""The vehicle description file: loading, and errors that name the offending key."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path
from typing import Any

import pytest

from autopilot.airframe import (
    Frame,
    VehicleFileError,
    builtin_vehicle_path,
    load_builtin_vehicle,
    load_vehicle,
)


def builtin_data() -> dict[str, Any]:
    return tomllib.loads(builtin_vehicle_path(Frame.X).read_text())


def write(tmp_path: Path, data: dict[str, Any]) -> Path:
    """Serialise a (two-level) TOML mapping."""
    lines: list[str] = []
    for key, value in data.items():
        if not isinstance(value, dict):
            lines.append(f"{key} = {_toml(value)}")
    for key, value in data.items():
        if isinstance(value, dict):
            lines.append(f"[{key}]")
            lines.extend(f"{k} = {_toml(v)}" for k, v in value.items())
    path = tmp_path / "vehicle.toml"
    path.write_text("\n".join(lines) + "\n")
    return path


def _toml(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, list):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    return repr(value)


@pytest.mark.parametrize("frame", [Frame.X, Frame.PLUS])
def test_builtin_vehicles_load(frame: Frame) -> None:
    v = load_builtin_vehicle(frame)
    assert v.frame is frame
    assert v.mass_kg == 1.5
    assert 4 * v.thrust_max_per_rotor_n > 1.5 * v.weight_n


def test_round_trip_of_written_file(tmp_path: Path) -> None:
    v = load_vehicle(write(tmp_path, builtin_data()))
    assert v == load_builtin_vehicle(Frame.X)


@pytest.mark.parametrize(
    ("section", "key"),
    [
        ("mass", "mass_kg"),
        ("mass", "izz_kg_m2"),
        ("airframe", "frame"),
        ("rotor", "kf_n_s2"),
        ("airframe", "centre_to_rotor_m"),
        ("rotor", "time_constant_s"),
    ],
)
def test_missing_key_is_named(tmp_path: Path, section: str, key: str) -> None:
    data = builtin_data()
    del data[section][key]
    with pytest.raises(VehicleFileError, match=re.escape(f"missing key '{section}.{key}'")):
        load_vehicle(write(tmp_path, data))


@pytest.mark.parametrize(
    ("section", "key", "value", "message"),
    [
        ("mass", "mass_kg", -1.5, "'mass.mass_kg' must be > 0"),
        ("mass", "mass_kg", 0.0, "'mass.mass_kg' must be > 0"),
        ("mass", "ixx_kg_m2", 0.0, "'mass.ixx_kg_m2' must be > 0"),
        ("mass", "izz_kg_m2", 1.0, "'mass.izz_kg_m2'"),  # triangle inequality of principal moments
        ("airframe", "frame", "hexa", "'airframe.frame': unknown frame 'hexa'"),
        ("rotor", "kf_n_s2", "big", "'rotor.kf_n_s2' must be a number"),
        ("rotor", "speed_max_rad_s", 100.0, "'rotor.speed_max_rad_s': four rotors at full speed"),
        ("rotor", "inertia_kg_m2", -1e-5, "'rotor.inertia_kg_m2' must be >= 0"),
        ("model", "drag", "yes", "'model.drag' must be true or false"),
        ("drag", "linear_n_per_m_s", [0.1, 0.1], "'drag.linear_n_per_m_s' must be a list of 3 numbers"),
        ("drag", "linear_n_per_m_s", [0.1, -0.1, 0.1], "'drag.linear_n_per_m_s[1]' must be >= 0"),
        ("battery", "voltage_empty_v", 20.0, "'battery.voltage_empty_v' must be below"),
    ],
)
def test_non_physical_value_is_named(
    tmp_path: Path, section: str, key: str, value: Any, message: str
) -> None:
    data = builtin_data()
    data[section][key] = value
    with pytest.raises(VehicleFileError, match=re.escape(message)):
        load_vehicle(write(tmp_path, data))


def test_unreadable_and_invalid_toml(tmp_path: Path) -> None:
    with pytest.raises(VehicleFileError, match="cannot read"):
        load_vehicle(tmp_path / "nope.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[mass\nmass_kg = 1")
    with pytest.raises(VehicleFileError, match="not valid TOML"):
        load_vehicle(bad)


def test_plant_options_toggle(tmp_path: Path) -> None:
    data = builtin_data()
    data["model"] = {"motor_lag": False, "wind": True, "battery_sag": True}
    v = load_vehicle(write(tmp_path, data))
    assert not v.options.motor_lag
    assert v.options.wind and v.options.battery_sag
    assert v.options.ground_contact  # unspecified options keep their defaults
