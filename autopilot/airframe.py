"""Airframe geometry as data, the vehicle description file, and the mixer derived from them.

Both processes read this module: the controller derives its mixer from the rotor table, the plant
sums the same rotors' forces and moments, so the two cannot drift apart.

Seed references: rotor positions (step 1), rotor thrust and drag moment (eq. 6), spin directions and
yaw torque (step 5, eq. 7), moment of one rotor (eq. 8), the four demands (eq. 31), the mixer
matrices and inverses (eq. 32–34).
"""

from __future__ import annotations

import enum
import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from autopilot.rotation import Vec3

STANDARD_GRAVITY_M_S2 = 9.80665
"""g, used by controller and plant alike (one value, not 9.8 here and 9.81 there)."""

FloatArray = NDArray[np.float64]


class Frame(enum.Enum):
    """The two airframe layouts of seed step 1."""

    PLUS = "+"
    X = "x"

    @classmethod
    def parse(cls, text: str) -> Frame:
        """Accept ``"+"``/``"plus"`` and ``"x"``; anything else raises ``ValueError``."""
        key = text.strip().lower()
        if key in ("+", "plus"):
            return cls.PLUS
        if key == "x":
            return cls.X
        raise ValueError(f"unknown frame {text!r}: expected 'x' or '+'")


class Spin(enum.IntEnum):
    """Rotor spin seen from above, as the sense about +z_b (seed step 5 table)."""

    CW = -1  # clockwise from above: spins in the −z_b sense, yaws the airframe +z_b
    CCW = +1


@dataclass(frozen=True, slots=True)
class RotorSpec:
    """One rotor: hub position in the body FLU frame, spin, and its coefficients (seed eq. 6).

    Attributes:
        position_flu_m: hub position (x forward, y left, z up) in m.
        spin: spin direction seen from above.
        kf_n_s2: thrust coefficient, F = kf ω² [N/(rad/s)²].
        km_nm_s2: drag-moment coefficient, M = km ω² [N·m/(rad/s)²].
    """

    position_flu_m: Vec3
    spin: Spin
    kf_n_s2: float
    km_nm_s2: float

    @property
    def yaw_moment_per_thrust_m(self) -> float:
        """Yaw torque on the airframe per newton of this rotor's thrust (seed eq. 7).

        The reaction opposes the spin, so a CW rotor (spin −1) contributes +km/kf.
        """
        return -float(self.spin) * self.km_nm_s2 / self.kf_n_s2


def moment_arm_m(frame: Frame, centre_to_rotor_m: float) -> float:
    """The seed's ``l`` for a frame with centre-to-rotor distance ``L`` (seed step 1).

    On + ``l`` is the arm length (``l = L``); on X it is the half-span, the projection of an arm on a
    body axis (``l = L/√2``). Keeping the two names apart avoids the √2 error of step 1's warning.
    """
    return centre_to_rotor_m if frame is Frame.PLUS else centre_to_rotor_m / math.sqrt(2.0)


def rotor_table(
    frame: Frame, centre_to_rotor_m: float, kf_n_s2: float, km_nm_s2: float
) -> tuple[RotorSpec, ...]:
    """The seed's rotor table for ``frame`` (step 1 positions, step 5 spins), seed numbering 1..4."""
    l_m = moment_arm_m(frame, centre_to_rotor_m)
    if frame is Frame.PLUS:
        xy = ((l_m, 0.0), (0.0, l_m), (-l_m, 0.0), (0.0, -l_m))
    else:
        xy = ((l_m, l_m), (l_m, -l_m), (-l_m, -l_m), (-l_m, l_m))
    spins = (Spin.CW, Spin.CCW, Spin.CW, Spin.CCW)  # rotors 1 and 3 clockwise, 2 and 4 counter-clockwise
    return tuple(RotorSpec((x, y, 0.0), s, kf_n_s2, km_nm_s2) for (x, y), s in zip(xy, spins, strict=True))


def effectiveness_matrix(rotors: tuple[RotorSpec, ...]) -> FloatArray:
    """The 4×N map from rotor thrusts F_i [N] to (ΣF [N], τx, τy, τz [N·m]) in FLU.

    Derived, never typed in: thrust along +z_b, moment ``r_i × F_i = (y_i F_i, −x_i F_i, 0)`` (seed
    eq. 8) and the reaction yaw moment of eq. (7). This is PX4's ``computeEffectivenessMatrix``.
    """
    B = np.zeros((4, len(rotors)))
    for i, rotor in enumerate(rotors):
        x, y, _ = rotor.position_flu_m
        B[0, i] = 1.0
        B[1, i] = y
        B[2, i] = -x
        B[3, i] = rotor.yaw_moment_per_thrust_m
    return B


def demand_scaling(frame: Frame, centre_to_rotor_m: float, km_over_kf_m: float) -> FloatArray:
    """Diagonal ``S`` with ``u = S (ΣF, τx, τy, τz)`` the seed's four demands (eq. 31).

    ``u = (ΣF, τx/l, τy/l, τz kf/km)``; with it ``S · B`` is the seed's mixer matrix (eq. 32).
    """
    l_m = moment_arm_m(frame, centre_to_rotor_m)
    return np.diag([1.0, 1.0 / l_m, 1.0 / l_m, 1.0 / km_over_kf_m])


@dataclass(frozen=True, slots=True)
class PlantOptions:
    """Which of the seed's "Limitations" the plant models (each switched by the vehicle file)."""

    motor_lag: bool = True
    rotor_gyro: bool = True
    drag: bool = True
    wind: bool = False
    ground_contact: bool = True
    battery_sag: bool = False


@dataclass(frozen=True, slots=True)
class Battery:
    """Battery model for kf sag (seed "Limitations": battery sag drifts kf).

    The pack's open-circuit voltage falls linearly from ``voltage_full_v`` to ``voltage_empty_v`` as
    the drawn energy reaches ``capacity_wh``; the electrical power is the rotors' mechanical power
    ``Σ km ω³`` divided by ``efficiency``. The thrust coefficient scales as ``(V/V_full)²`` because
    at a fixed command the achievable rotor speed scales with voltage.
    """

    voltage_full_v: float = 16.8
    voltage_empty_v: float = 13.2
    capacity_wh: float = 75.0
    efficiency: float = 0.7


@dataclass(frozen=True, slots=True)
class Vehicle:
    """The physical description shared by controller and plant (SI units, body FLU frame).

    Attributes:
        name: label for logs.
        frame: + or X layout.
        centre_to_rotor_m: ``L``, centre of mass to rotor hub [m].
        mass_kg: ``m`` [kg].
        inertia_kg_m2: principal inertia ``(ixx, iyy, izz)`` [kg·m²].
        kf_n_s2: thrust coefficient [N/(rad/s)²].
        km_nm_s2: drag moment coefficient [N·m/(rad/s)²].
        rotor_speed_max_rad_s: ω_max [rad/s].
        motor_time_constant_s: first-order lag of rotor speed [s].
        rotor_inertia_kg_m2: ``J_r`` polar inertia of one rotor [kg·m²].
        drag_linear_n_per_m_s: body-axis linear drag ``(dx, dy, dz)`` [N/(m/s)].
        drag_quadratic_n_per_m2_s2: body-axis quadratic drag [N/(m/s)²].
        wind_enu_m_s: steady wind, used when ``options.wind`` [m/s, ENU].
        battery: battery sag model, used when ``options.battery_sag``.
        options: which limitations the plant models.
    """

    name: str
    frame: Frame
    centre_to_rotor_m: float
    mass_kg: float
    inertia_kg_m2: Vec3
    kf_n_s2: float
    km_nm_s2: float
    rotor_speed_max_rad_s: float
    motor_time_constant_s: float
    rotor_inertia_kg_m2: float
    drag_linear_n_per_m_s: Vec3 = (0.0, 0.0, 0.0)
    drag_quadratic_n_per_m2_s2: Vec3 = (0.0, 0.0, 0.0)
    wind_enu_m_s: Vec3 = (0.0, 0.0, 0.0)
    battery: Battery = field(default_factory=Battery)
    options: PlantOptions = field(default_factory=PlantOptions)

    @property
    def moment_arm_m(self) -> float:
        """The seed's ``l`` (arm length on +, half-span on X)."""
        return moment_arm_m(self.frame, self.centre_to_rotor_m)

    @property
    def rotors(self) -> tuple[RotorSpec, ...]:
        """The rotor table, seed numbering."""
        return rotor_table(self.frame, self.centre_to_rotor_m, self.kf_n_s2, self.km_nm_s2)

    @property
    def thrust_max_per_rotor_n(self) -> float:
        """``F_max = kf ω_max²`` [N]."""
        return self.kf_n_s2 * self.rotor_speed_max_rad_s**2

    @property
    def weight_n(self) -> float:
        """``m g`` [N]."""
        return self.mass_kg * STANDARD_GRAVITY_M_S2

    @property
    def hover_rotor_speed_rad_s(self) -> float:
        """Rotor speed that carries the weight on four equal rotors [rad/s]."""
        return math.sqrt(self.weight_n / (4.0 * self.kf_n_s2))

    def effectiveness(self) -> FloatArray:
        """Effectiveness matrix of this vehicle's rotor table (see :func:`effectiveness_matrix`)."""
        return effectiveness_matrix(self.rotors)

    def seed_mixer(self) -> FloatArray:
        """The seed's dimensionless mixer ``M`` with ``M F = u`` (eq. 32), derived from geometry."""
        return demand_scaling(self.frame, self.centre_to_rotor_m, self.km_nm_s2 / self.kf_n_s2) @ (
            self.effectiveness()
        )


class VehicleFileError(ValueError):
    """A vehicle description is missing a key or holds a non-physical value; the message names the key."""


_BUILTIN = {Frame.X: "quad_x.toml", Frame.PLUS: "quad_plus.toml"}


def builtin_vehicle_path(frame: Frame) -> Path:
    """Path of the packaged vehicle description for ``frame``."""
    return Path(str(resources.files("autopilot") / "vehicles" / _BUILTIN[frame]))


def load_vehicle(path: str | Path) -> Vehicle:
    """Read and validate a vehicle TOML file (format documented in ``autopilot/vehicles/quad_x.toml``).

    Raises:
        VehicleFileError: unreadable file, missing key, wrong type or non-physical value.
    """
    p = Path(path)
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except OSError as exc:
        raise VehicleFileError(f"{p}: cannot read vehicle file: {exc}") from exc
    except tomllib.TOMLDecodeError as exc:
        raise VehicleFileError(f"{p}: not valid TOML: {exc}") from exc
    try:
        return vehicle_from_mapping(data)
    except VehicleFileError as exc:
        raise VehicleFileError(f"{p}: {exc}") from exc


def load_builtin_vehicle(frame: Frame) -> Vehicle:
    """The packaged description for ``frame``."""
    return load_vehicle(builtin_vehicle_path(frame))


class _Reader:
    """Typed access to a nested TOML table with key-naming errors."""

    def __init__(self, data: Mapping[str, Any]) -> None:
        self._data = data

    def _get(self, key: str, *, required: bool = True, default: Any = None) -> Any:
        node: Any = self._data
        for part in key.split("."):
            if not isinstance(node, Mapping) or part not in node:
                if required:
                    raise VehicleFileError(f"missing key '{key}'")
                return default
            node = node[part]
        return node

    def number(
        self, key: str, *, positive: bool = False, non_negative: bool = False, default: float | None = None
    ) -> float:
        raw = self._get(key, required=default is None, default=default)
        if isinstance(raw, bool) or not isinstance(raw, int | float):
            raise VehicleFileError(f"key '{key}' must be a number, got {raw!r}")
        value = float(raw)
        if not math.isfinite(value):
            raise VehicleFileError(f"key '{key}' must be finite, got {value}")
        if positive and value <= 0.0:
            raise VehicleFileError(f"key '{key}' must be > 0, got {value}")
        if non_negative and value < 0.0:
            raise VehicleFileError(f"key '{key}' must be >= 0, got {value}")
        return value

    def vec3(self, key: str, *, non_negative: bool = False, default: Vec3 | None = None) -> Vec3:
        raw = self._get(key, required=default is None, default=default)
        if not isinstance(raw, list | tuple) or len(raw) != 3:
            raise VehicleFileError(f"key '{key}' must be a list of 3 numbers, got {raw!r}")
        out: list[float] = []
        for i, item in enumerate(raw):
            if isinstance(item, bool) or not isinstance(item, int | float) or not math.isfinite(item):
                raise VehicleFileError(f"key '{key}[{i}]' must be a finite number, got {item!r}")
            if non_negative and item < 0:
                raise VehicleFileError(f"key '{key}[{i}]' must be >= 0, got {item}")
            out.append(float(item))
        return (out[0], out[1], out[2])

    def flag(self, key: str, default: bool) -> bool:
        raw = self._get(key, required=False, default=default)
        if not isinstance(raw, bool):
            raise VehicleFileError(f"key '{key}' must be true or false, got {raw!r}")
        return raw

    def text(self, key: str, default: str | None = None) -> str:
        raw = self._get(key, required=default is None, default=default)
        if not isinstance(raw, str):
            raise VehicleFileError(f"key '{key}' must be a string, got {raw!r}")
        return raw


def vehicle_from_mapping(data: Mapping[str, Any]) -> Vehicle:
    """Build a :class:`Vehicle` from parsed TOML, validating every value (see :func:`load_vehicle`)."""
    r = _Reader(data)
    frame_text = r.text("airframe.frame")
    try:
        frame = Frame.parse(frame_text)
    except ValueError as exc:
        raise VehicleFileError(f"key 'airframe.frame': {exc}") from exc
    inertia = (
        r.number("mass.ixx_kg_m2", positive=True),
        r.number("mass.iyy_kg_m2", positive=True),
        r.number("mass.izz_kg_m2", positive=True),
    )
    ixx, iyy, izz = inertia
    # A rigid body's principal moments obey the triangle inequality; violating it is non-physical.
    if ixx + iyy < izz or iyy + izz < ixx or izz + ixx < iyy:
        raise VehicleFileError(f"key 'mass.izz_kg_m2': inertia {inertia} violates the triangle inequality")
    battery = Battery(
        voltage_full_v=r.number("battery.voltage_full_v", positive=True, default=16.8),
        voltage_empty_v=r.number("battery.voltage_empty_v", positive=True, default=13.2),
        capacity_wh=r.number("battery.capacity_wh", positive=True, default=75.0),
        efficiency=r.number("battery.efficiency", positive=True, default=0.7),
    )
    if battery.voltage_empty_v >= battery.voltage_full_v:
        raise VehicleFileError("key 'battery.voltage_empty_v' must be below 'battery.voltage_full_v'")
    if battery.efficiency > 1.0:
        raise VehicleFileError("key 'battery.efficiency' must be <= 1")
    defaults = PlantOptions()
    options = PlantOptions(
        motor_lag=r.flag("model.motor_lag", defaults.motor_lag),
        rotor_gyro=r.flag("model.rotor_gyro", defaults.rotor_gyro),
        drag=r.flag("model.drag", defaults.drag),
        wind=r.flag("model.wind", defaults.wind),
        ground_contact=r.flag("model.ground_contact", defaults.ground_contact),
        battery_sag=r.flag("model.battery_sag", defaults.battery_sag),
    )
    vehicle = Vehicle(
        name=r.text("name", default="quad"),
        frame=frame,
        centre_to_rotor_m=r.number("airframe.centre_to_rotor_m", positive=True),
        mass_kg=r.number("mass.mass_kg", positive=True),
        inertia_kg_m2=inertia,
        kf_n_s2=r.number("rotor.kf_n_s2", positive=True),
        km_nm_s2=r.number("rotor.km_nm_s2", positive=True),
        rotor_speed_max_rad_s=r.number("rotor.speed_max_rad_s", positive=True),
        motor_time_constant_s=r.number("rotor.time_constant_s", positive=True),
        rotor_inertia_kg_m2=r.number("rotor.inertia_kg_m2", non_negative=True),
        drag_linear_n_per_m_s=r.vec3("drag.linear_n_per_m_s", non_negative=True, default=(0.0, 0.0, 0.0)),
        drag_quadratic_n_per_m2_s2=r.vec3(
            "drag.quadratic_n_per_m2_s2", non_negative=True, default=(0.0, 0.0, 0.0)
        ),
        wind_enu_m_s=r.vec3("wind.velocity_enu_m_s", default=(0.0, 0.0, 0.0)),
        battery=battery,
        options=options,
    )
    if 4.0 * vehicle.thrust_max_per_rotor_n <= vehicle.weight_n:
        raise VehicleFileError(
            f"key 'rotor.speed_max_rad_s': four rotors at full speed give "
            f"{4.0 * vehicle.thrust_max_per_rotor_n:.2f} N, not enough to lift {vehicle.weight_n:.2f} N"
        )
    return vehicle
