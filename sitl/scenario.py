"""Scenario files (TOML): one flight to fly and how to judge it; sweeps expand one file into a grid.

A scenario names the vehicle, its home, the wind, the sensor-noise scale, the seed, faults at times,
what to fly (inline waypoints, a QGroundControl ``.plan`` file, or a trajectory) and the pass criteria::

    name = "circle in a breeze"
    [vehicle]
    frame = "x"                       # or file = "my_quad.toml" (relative to this file)
    home = [47.397742, 8.545594, 488.0]
    [environment]
    wind_enu_m_s = [3.0, 0.0, 0.0]    # mean wind, ENU [m/s]
    gust_m_s = 0.0                    # 1-sigma gusts [m/s]
    noise_scale = 1.0                 # multiplies every sensor-noise sigma
    seed = 1
    [params]
    MPC_XY_VEL_MAX = 8.0
    [[faults]]
    at_s = 30.0
    fault = "gps_off"                 # sitl plant --fault's KIND (gps_off, motor2_off, baro_ok ...)
    [fly]
    trajectory = { kind = "circle", radius_m = 1.0, freq_hz = 0.2, alt_m = 5.0, duration_s = 30.0 }
    # or waypoints = [[0.0, 0.0, 10.0], [10.0, 0.0, 10.0]]   (east, north, up about home [m])
    # or plan = "survey.plan"
    [criteria]
    tracking_rmse_m = 0.5
    max_tilt_deg = 35.0
    landing_distance_m = 2.0
    time_limit_s = 120.0
    failsafe = "gps lost"             # a failsafe STATUSTEXT expected to contain this
    [sweep]
    seeds = [1, 2, 3]
    "params.PC_X_P" = [0.8, 0.95]   # grid: 3 x 2 = 6 cases

Every mistake is a :class:`ScenarioError` naming the file, the key and what was expected.
"""

from __future__ import annotations

import itertools
import math
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from autopilot.params import ParamError, ParamStore
from autopilot.trajectories import KINDS as TRAJECTORY_KINDS
from autopilot.trajectories import ReferenceTrajectory, TrajectoryError
from sitl.faults import FaultError, parse_fault
from sitl.link_faults import is_link_fault, parse_link_fault
from sitl.qgc_plan import PlanError, load_plan

_TOP_KEYS = {"name", "vehicle", "environment", "params", "faults", "fly", "criteria", "sweep"}


class ScenarioError(ValueError):
    """A scenario file that cannot be used: ``FILE: KEY: what was expected, what was found``."""


@dataclass(frozen=True, slots=True)
class Criteria:
    """Pass criteria (None: not judged)."""

    tracking_rmse_m: float | None = None
    max_tilt_deg: float | None = None
    landing_distance_m: float | None = None
    time_limit_s: float | None = None
    failsafe: str | None = None


@dataclass(frozen=True, slots=True)
class Scenario:
    """One case to fly (a sweep's cases differ in ``seed``, ``params`` and ``case``)."""

    name: str
    source: Path
    frame: str = "x"
    vehicle_file: Path | None = None
    home: tuple[float, float, float] | None = None
    wind_enu_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    gust_m_s: float = 0.0
    noise_scale: float = 1.0
    seed: int = 0
    params: Mapping[str, float] = field(default_factory=dict)
    faults: tuple[str, ...] = ()  # ``KIND@T`` as ``sitl plant --fault`` takes them
    waypoints: tuple[tuple[float, float, float], ...] = ()
    plan: Path | None = None
    trajectory: ReferenceTrajectory | None = None
    criteria: Criteria = Criteria()
    case: str = ""  # what the sweep set, e.g. "seed=2 PC_X_P=0.8" ("" without a sweep)


class _Reader:
    """Typed access to one TOML table, every error naming the file and the dotted key."""

    def __init__(self, source: Path, table: Mapping[str, Any], prefix: str = "") -> None:
        self.source, self.table, self.prefix = source, table, prefix

    def error(self, key: str, expected: str, got: object = None) -> ScenarioError:
        found = "" if got is None else f", got {got!r}"
        return ScenarioError(f"{self.source}: {self.prefix}{key}: expected {expected}{found}")

    def only(self, allowed: set[str]) -> None:
        for key in self.table:
            if key not in allowed:
                raise self.error(key, f"one of the keys {', '.join(sorted(allowed))}", "an unknown key")

    def sub(self, key: str) -> _Reader:
        value = self.table.get(key, {})
        if not isinstance(value, Mapping):
            raise self.error(key, "a table", value)
        return _Reader(self.source, value, f"{self.prefix}{key}.")

    def number(self, key: str, default: float | None = None, *, low: float = -math.inf,
               high: float = math.inf) -> float | None:  # fmt: skip
        value = self.table.get(key, default)
        if value is None:
            return None
        if isinstance(value, bool) or not isinstance(value, int | float) or not low <= value <= high:
            raise self.error(key, f"a number in [{low:g}, {high:g}]", value)
        return float(value)

    def vector(
        self, key: str, default: tuple[float, float, float] | None = None
    ) -> tuple[float, float, float] | None:
        if key not in self.table:
            return default
        value = self.table[key]
        if not _is_vec3(value):
            raise self.error(key, "three numbers [a, b, c]", value)
        return (float(value[0]), float(value[1]), float(value[2]))

    def text(self, key: str, default: str | None = None) -> str | None:
        value = self.table.get(key, default)
        if value is not None and not isinstance(value, str):
            raise self.error(key, "a string", value)
        return value


def _is_vec3(value: object) -> bool:
    return (
        isinstance(value, list)
        and len(value) == 3
        and all(isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) for v in value)
    )


def load(path: Path) -> list[Scenario]:
    """The cases of scenario file ``path``: one, or the grid its ``[sweep]`` expands to.

    Raises:
        ScenarioError: the file is missing, not TOML, or a key is wrong (the message names it).
    """
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot be read ({exc.strerror})") from None
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{path}: not TOML ({exc})") from None
    top = _Reader(path, data)
    top.only(_TOP_KEYS)
    base = _scenario(top)
    return _expand(base, top.sub("sweep"))


def _scenario(top: _Reader) -> Scenario:
    source = top.source
    name = top.text("name", source.stem) or source.stem
    vehicle = top.sub("vehicle")
    vehicle.only({"frame", "file", "home"})
    frame = vehicle.text("frame", "x") or "x"
    if frame not in ("x", "+"):
        raise vehicle.error("frame", '"x" or "+"', frame)
    file = vehicle.text("file")
    home = vehicle.vector("home")
    if home is not None and not (-90.0 <= home[0] <= 90.0 and -180.0 <= home[1] <= 180.0):
        raise vehicle.error("home", "[lat in -90..90, lon in -180..180, alt m AMSL]", list(home))
    env = top.sub("environment")
    env.only({"wind_enu_m_s", "gust_m_s", "noise_scale", "seed"})
    seed = env.table.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise env.error("seed", "an integer >= 0", seed)
    scenario = Scenario(
        name=name,
        source=source,
        frame=frame,
        vehicle_file=(source.parent / file) if file else None,
        home=home,
        wind_enu_m_s=env.vector("wind_enu_m_s", (0.0, 0.0, 0.0)) or (0.0, 0.0, 0.0),
        gust_m_s=env.number("gust_m_s", 0.0, low=0.0, high=30.0) or 0.0,
        noise_scale=_or(env.number("noise_scale", 1.0, low=0.0, high=100.0), 1.0),
        seed=seed,
        params=_params(top.sub("params"), top.sub("params").table),
        faults=_faults(top),
        criteria=_criteria(top.sub("criteria")),
    )
    return _fly(top.sub("fly"), scenario)


def _or(value: float | None, default: float) -> float:
    return default if value is None else value


def _params(reader: _Reader, values: Mapping[str, Any]) -> dict[str, float]:
    return {key: _param(reader, key, key, value) for key, value in values.items()}


def _param(reader: _Reader, key: str, name: str, value: object) -> float:
    """``value`` of parameter ``name`` checked against the parameter table (errors name ``key``)."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise reader.error(key, "a number", value)
    try:
        return ParamStore().validate(name, float(value))
    except ParamError as exc:
        raise reader.error(key, f"a valid parameter value ({exc})", value) from None


def _faults(top: _Reader) -> tuple[str, ...]:
    items = top.table.get("faults", [])
    if not isinstance(items, list):
        raise top.error("faults", "an array of tables [[faults]] with at_s and fault", items)
    out = []
    for i, item in enumerate(items):
        reader = _Reader(top.source, item if isinstance(item, Mapping) else {}, f"faults[{i}].")
        if not isinstance(item, Mapping):
            raise top.error(f"faults[{i}]", "a table with at_s and fault", item)
        reader.only({"at_s", "fault"})
        at_s = reader.number("at_s", low=0.0)
        kind = reader.text("fault")
        if at_s is None or kind is None:
            raise reader.error("at_s" if at_s is None else "fault", "a value (both at_s and fault)")
        text = f"{kind}@{at_s:g}"
        try:
            parse_link_fault(text) if is_link_fault(text) else parse_fault(text)
        except (FaultError, ValueError) as exc:
            raise reader.error("fault", f"a fault sitl plant --fault knows ({exc})", kind) from None
        out.append(text)
    return tuple(out)


def _criteria(reader: _Reader) -> Criteria:
    reader.only({"tracking_rmse_m", "max_tilt_deg", "landing_distance_m", "time_limit_s", "failsafe"})
    return Criteria(
        tracking_rmse_m=reader.number("tracking_rmse_m", low=0.0),
        max_tilt_deg=reader.number("max_tilt_deg", low=0.0, high=180.0),
        landing_distance_m=reader.number("landing_distance_m", low=0.0),
        time_limit_s=reader.number("time_limit_s", low=0.0),
        failsafe=reader.text("failsafe"),
    )


def _fly(reader: _Reader, scenario: Scenario) -> Scenario:
    reader.only({"waypoints", "plan", "trajectory"})
    given = [k for k in ("waypoints", "plan", "trajectory") if k in reader.table]
    if len(given) != 1:
        raise reader.error("", "exactly one of waypoints, plan, trajectory", given or "none")
    if given == ["waypoints"]:
        points = reader.table["waypoints"]
        if not isinstance(points, list) or not points or not all(_is_vec3(p) for p in points):
            raise reader.error("waypoints", "a non-empty array of [east, north, up] in m", points)
        return replace(scenario, waypoints=tuple((float(p[0]), float(p[1]), float(p[2])) for p in points))
    if given == ["plan"]:
        plan = reader.text("plan")
        path = scenario.source.parent / (plan or "")
        if not plan or not path.is_file():
            raise reader.error("plan", "a QGroundControl .plan file next to the scenario", plan)
        try:
            load_plan(path)  # refused now, with the item, rather than when the case flies
        except PlanError as exc:
            raise reader.error("plan", f"a usable mission ({exc})", plan) from None
        return replace(scenario, plan=path)
    return replace(scenario, trajectory=_trajectory(reader.sub("trajectory")))


def _trajectory(reader: _Reader) -> ReferenceTrajectory:
    reader.only({"kind", "alt_m", "duration_s", "radius_m", "freq_hz", "step_enu_m", "hover_s"})
    kind = reader.text("kind")
    if kind not in TRAJECTORY_KINDS:
        raise reader.error("kind", f"one of {', '.join(TRAJECTORY_KINDS)}", kind)
    try:
        return ReferenceTrajectory(
            kind=kind,
            alt_m=_or(reader.number("alt_m", 5.0, low=0.5, high=500.0), 5.0),
            duration_s=_or(reader.number("duration_s", 20.0, low=0.1, high=3600.0), 20.0),
            radius_m=_or(reader.number("radius_m", 1.0, low=0.0, high=1000.0), 1.0),
            freq_hz=_or(reader.number("freq_hz", 0.2, low=0.0, high=5.0), 0.2),
            step_enu_m=reader.vector("step_enu_m", (1.0, 0.0, 0.0)) or (1.0, 0.0, 0.0),
            hover_s=_or(reader.number("hover_s", 5.0, low=0.0, high=600.0), 5.0),
        )
    except TrajectoryError as exc:  # what only the trajectory itself checks (a step below ground)
        raise ScenarioError(f"{reader.source}: {reader.prefix}{exc}") from None


_SWEEP_HELP = 'seeds, "params.NAME", "environment.wind_enu_m_s", "environment.gust_m_s" or faults'


def _expand(base: Scenario, sweep: _Reader) -> list[Scenario]:
    """The grid of ``[sweep]``, every combination of its axes: ``seeds = [...]``, ``"params.NAME" =
    [...]``, ``"environment.wind_enu_m_s" = [[E, N, U], ...]``, ``"environment.gust_m_s" = [...]`` and
    ``faults = ["KIND@T", ...]`` (each case adds one of them to the file's faults; "" adds none)."""
    axes: list[tuple[str, Sequence[Any]]] = []
    for key, values in sweep.table.items():
        if not isinstance(values, list) or not values:
            raise sweep.error(key, "a non-empty array of values", values)
        if key == "seeds":
            if not all(isinstance(v, int) and not isinstance(v, bool) and v >= 0 for v in values):
                raise sweep.error(key, "integers >= 0", values)
        elif key.startswith("params."):
            for value in values:
                _param(sweep, key, key.removeprefix("params."), value)
        elif key == "environment.wind_enu_m_s":
            if not all(_is_vec3(v) for v in values):
                raise sweep.error(key, "an array of [east, north, up] winds in m/s", values)
        elif key == "environment.gust_m_s":
            if not all(_number(v) and 0 <= v <= 30 for v in values):
                raise sweep.error(key, "numbers in [0, 30] m/s", values)
        elif key == "faults":
            for value in values:
                _sweep_fault(sweep, value)
        else:
            raise sweep.error(key, _SWEEP_HELP, "an unknown key")
        axes.append((key, values))
    if not axes:
        return [base]
    cases = []
    for combo in itertools.product(*(values for _, values in axes)):
        case, parts = base, []
        for (key, _), value in zip(axes, combo, strict=True):
            case, part = _apply(case, key, value)
            parts.append(part)
        cases.append(replace(case, case=" ".join(parts)))
    return cases


def _apply(case: Scenario, key: str, value: Any) -> tuple[Scenario, str]:
    """``case`` with one sweep axis set to ``value``, and how the case's title says it."""
    if key == "seeds":
        return replace(case, seed=int(value)), f"seed={value}"
    if key == "environment.wind_enu_m_s":
        wind = (float(value[0]), float(value[1]), float(value[2]))
        return replace(case, wind_enu_m_s=wind), f"wind={'/'.join(f'{v:g}' for v in wind)}"
    if key == "environment.gust_m_s":
        return replace(case, gust_m_s=float(value)), f"gust={value:g}"
    if key == "faults":
        faults = (*case.faults, value) if value else case.faults
        return replace(case, faults=faults), f"fault={value or 'none'}"
    name = key.removeprefix("params.")
    return replace(case, params={**case.params, name: float(value)}), f"{name}={value:g}"


def _number(value: object) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _sweep_fault(sweep: _Reader, value: object) -> None:
    if not isinstance(value, str):
        raise sweep.error("faults", 'fault texts "KIND@SECONDS" ("" for none)', value)
    if value:
        try:
            parse_link_fault(value) if is_link_fault(value) else parse_fault(value)
        except (FaultError, ValueError) as exc:
            raise sweep.error("faults", f"faults sitl plant --fault knows ({exc})", value) from None
