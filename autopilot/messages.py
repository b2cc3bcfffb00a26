"""Typed messages between cascade stages (frozen, slotted, each stamped with ``timestamp_us``).

These are the only types that cross between the stages of the cascade, the estimator and the
I/O shells (the role uORB topics play in PX4). Vectors are tuples of floats in the frame their name
says: ``_enu`` world (x East, y North, z Up), ``_flu`` body (x forward, y left, z up); quaternions
are Hamilton ``(w, x, y, z)`` body→world (see :mod:`autopilot.rotation`).

``timestamp_us`` is the time of the sample the message was derived from, in µs of the injected
clock (simulated time in lockstep), never wall-clock epoch.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from autopilot.rotation import QUAT_IDENTITY, Quat, Vec3

ZERO3: Vec3 = (0.0, 0.0, 0.0)


@dataclass(frozen=True, slots=True)
class VehicleState:
    """Estimated (or true) rigid-body state.

    Attributes:
        timestamp_us: sample time [µs].
        pos_enu_m: centre-of-mass position relative to the local origin [m, ENU].
        vel_enu_m_s: velocity [m/s, ENU].
        q_enu_flu: attitude, body FLU → world ENU.
        rate_flu_rad_s: body angular velocity ``(p, q, r)`` [rad/s, FLU].
    """

    timestamp_us: int
    pos_enu_m: Vec3 = ZERO3
    vel_enu_m_s: Vec3 = ZERO3
    q_enu_flu: Quat = QUAT_IDENTITY
    rate_flu_rad_s: Vec3 = ZERO3


@dataclass(frozen=True, slots=True)
class TrajectorySetpoint:
    """Input of the position loop (seed eq. 21).

    ``None`` means "not commanded" (principle: no NaN sentinels inside the project). With
    ``pos_enu_m`` None the position and integral terms are off and the law tracks velocity only.

    Attributes:
        timestamp_us: time the setpoint was issued [µs].
        pos_enu_m: desired position x_d [m, ENU] or None.
        vel_enu_m_s: desired velocity ẋ_d (feed-forward) [m/s, ENU] or None for zero.
        acc_enu_m_s2: desired acceleration ẍ_d (feed-forward) [m/s², ENU] or None for zero.
        yaw_rad: desired yaw ψ_d [rad], ENU convention (0 = nose east, +π/2 = nose north).
        yaw_rate_rad_s: desired yaw rate feed-forward [rad/s].
        xy_open_loop: the horizontal command is ``acc_enu_m_s2``'s east and north alone: no position,
            velocity or integral terms on x and y (ALTCTL, whose sticks set the tilt through the
            horizontal acceleration; the z axis stays closed-loop).
    """

    timestamp_us: int
    pos_enu_m: Vec3 | None = None
    vel_enu_m_s: Vec3 | None = None
    acc_enu_m_s2: Vec3 | None = None
    yaw_rad: float = 0.0
    yaw_rate_rad_s: float = 0.0
    xy_open_loop: bool = False


@dataclass(frozen=True, slots=True)
class AccelerationSetpoint:
    """Output of the position loop: commanded acceleration ẍ_c (seed eq. 22) and heading.

    Attributes:
        timestamp_us: sample time [µs].
        acc_enu_m_s2: commanded acceleration [m/s², ENU], already limited (tilt, vertical limits).
        yaw_rad: desired yaw [rad].
        yaw_rate_rad_s: desired yaw rate [rad/s].
        saturated_xy: horizontal acceleration was limited this step.
        saturated_z: vertical acceleration was limited this step.
    """

    timestamp_us: int
    acc_enu_m_s2: Vec3
    yaw_rad: float
    yaw_rate_rad_s: float = 0.0
    saturated_xy: bool = False
    saturated_z: bool = False


@dataclass(frozen=True, slots=True)
class AttitudeSetpoint:
    """Input of the attitude loop: desired attitude and specific thrust.

    Attributes:
        timestamp_us: sample time [µs].
        q_enu_flu_d: desired attitude, body → world.
        thrust_acc_enu_m_s2: desired specific thrust ``ẍ_c + g ẑ`` [m/s², ENU]; its z component is the
            seed's ``z̈_c + g``.
        rate_flu_rad_s_d: body-rate feed-forward ``(p_d, q_d, r_d)`` [rad/s, FLU].
    """

    timestamp_us: int
    q_enu_flu_d: Quat
    thrust_acc_enu_m_s2: Vec3
    rate_flu_rad_s_d: Vec3 = ZERO3


@dataclass(frozen=True, slots=True)
class WrenchSetpoint:
    """Output of the attitude loop: total thrust along +z_b and body torque.

    Attributes:
        timestamp_us: sample time [µs].
        thrust_n: ΣF_i [N].
        torque_flu_nm: ``(τx, τy, τz)`` [N·m, FLU].
    """

    timestamp_us: int
    thrust_n: float
    torque_flu_nm: Vec3


@dataclass(frozen=True, slots=True)
class RotorCommand:
    """Output of allocation, in the seed's rotor numbering (1..4 → index 0..3).

    Attributes:
        timestamp_us: sample time [µs].
        thrust_n: per-rotor thrust F_i after limits [N].
        speed_rad_s: per-rotor speed ω_i = √(F_i/kf) (seed eq. 37) [rad/s].
        saturated: some rotor hit 0 or F_max, or a channel was reduced. The wrench actually delivered
            is ``Allocator.wrench_of(thrust_n)`` (derived, so not stored).
    """

    timestamp_us: int
    thrust_n: tuple[float, float, float, float]
    speed_rad_s: tuple[float, float, float, float]
    saturated: bool


# --- sensor samples (what the SITL plant measures; the MAVLink edge converts HIL_SENSOR/HIL_GPS) ---------


@dataclass(frozen=True, slots=True)
class ImuSample:
    """Accelerometer and gyroscope reading.

    Attributes:
        timestamp_us: sample time [µs].
        accel_flu_m_s2: specific force (non-gravitational acceleration; +9.81 on z when level at rest)
            [m/s², FLU].
        gyro_flu_rad_s: body angular rate [rad/s, FLU].
    """

    timestamp_us: int
    accel_flu_m_s2: Vec3
    gyro_flu_rad_s: Vec3


@dataclass(frozen=True, slots=True)
class MagSample:
    """Magnetometer reading.

    Attributes:
        timestamp_us: sample time [µs].
        field_flu_gauss: magnetic field in the body frame [gauss, FLU].
    """

    timestamp_us: int
    field_flu_gauss: Vec3


@dataclass(frozen=True, slots=True)
class BaroSample:
    """Barometer reading.

    Attributes:
        timestamp_us: sample time [µs].
        pressure_hpa: absolute static pressure [hPa].
        temperature_c: air temperature [°C].
    """

    timestamp_us: int
    pressure_hpa: float
    temperature_c: float


@dataclass(frozen=True, slots=True)
class GpsSample:
    """GNSS fix.

    Attributes:
        timestamp_us: sample time [µs].
        lat_deg: WGS-84 latitude [deg].
        lon_deg: WGS-84 longitude [deg].
        alt_amsl_m: altitude above mean sea level [m].
        vel_enu_m_s: ground velocity [m/s, ENU].
        eph_m: horizontal position accuracy (1σ) [m].
        epv_m: vertical position accuracy (1σ) [m].
        fix_type: 0-1 no fix, 2 2D, 3 3D (MAVLink GPS_FIX_TYPE numbering).
        satellites: satellites used.
    """

    timestamp_us: int
    lat_deg: float
    lon_deg: float
    alt_amsl_m: float
    vel_enu_m_s: Vec3
    eph_m: float
    epv_m: float
    fix_type: int
    satellites: int


@dataclass(frozen=True, slots=True)
class GroundTruth:
    """The plant's true state as the simulator publishes it (HIL_STATE_QUATERNION content).

    Attributes:
        timestamp_us: simulated time [µs].
        lat_deg: latitude [deg].
        lon_deg: longitude [deg].
        alt_amsl_m: altitude above mean sea level [m].
        pos_enu_m: position relative to the simulator's home [m, ENU] (not on the wire; filled on the
            plant side, and on the autopilot side from lat/lon/alt when an origin is known).
        vel_enu_m_s: velocity [m/s, ENU].
        q_enu_flu: attitude, body FLU → world ENU.
        rate_flu_rad_s: body rates [rad/s, FLU].
        accel_flu_m_s2: specific force [m/s², FLU].
    """

    timestamp_us: int
    lat_deg: float
    lon_deg: float
    alt_amsl_m: float
    pos_enu_m: Vec3
    vel_enu_m_s: Vec3
    q_enu_flu: Quat
    rate_flu_rad_s: Vec3
    accel_flu_m_s2: Vec3


@dataclass(frozen=True, slots=True)
class ActuatorOutputs:
    """Normalised rotor commands as they travel to the plant (HIL_ACTUATOR_CONTROLS content).

    Attributes:
        timestamp_us: controller time of the command [µs].
        rotor_norm: per-rotor ``ω/ω_max`` in [0, 1], **seed numbering** (the wire order is applied
            only when packing).
        armed: the controller is armed; when False the plant must stop the rotors.
        lockstep: the controller waits for each sensor step (HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP).
    """

    timestamp_us: int
    rotor_norm: tuple[float, float, float, float]
    armed: bool
    lockstep: bool


# --- fast constructors of the messages made every control period -------------------------------------
#
# A frozen dataclass's generated __init__ stores each field through object.__setattr__ (its own
# __setattr__ refuses), a noticeable share of the sensor-to-actuator path, which makes several of these
# messages each period (the three sensor samples, the state, the wrench, the rotor command, the
# actuator outputs on both sides of the simulator link). The slot descriptors' __set__ does the same
# store without the lookup. The constructors below are written out (no code is generated at import);
# tests/unit/test_messages.py holds each to its class's fields: same parameters, defaults and result,
# and frozenness, equality, hashing and dataclasses.replace are the dataclass's own.


def _setters(cls: type[Any], *names: str) -> tuple[Any, ...]:
    return tuple(cls.__dict__[name].__set__ for name in names)


def _vehicle_state_init() -> Any:
    ts, pos, vel, q, rate = _setters(
        VehicleState, "timestamp_us", "pos_enu_m", "vel_enu_m_s", "q_enu_flu", "rate_flu_rad_s"
    )

    def __init__(  # noqa: N807 - installed as the class's __init__
        self: VehicleState,
        timestamp_us: int,
        pos_enu_m: Vec3 = ZERO3,
        vel_enu_m_s: Vec3 = ZERO3,
        q_enu_flu: Quat = QUAT_IDENTITY,
        rate_flu_rad_s: Vec3 = ZERO3,
    ) -> None:
        ts(self, timestamp_us)
        pos(self, pos_enu_m)
        vel(self, vel_enu_m_s)
        q(self, q_enu_flu)
        rate(self, rate_flu_rad_s)

    return __init__


def _wrench_setpoint_init() -> Any:
    ts, thrust, torque = _setters(WrenchSetpoint, "timestamp_us", "thrust_n", "torque_flu_nm")

    def __init__(self: WrenchSetpoint, timestamp_us: int, thrust_n: float, torque_flu_nm: Vec3) -> None:  # noqa: N807
        ts(self, timestamp_us)
        thrust(self, thrust_n)
        torque(self, torque_flu_nm)

    return __init__


def _rotor_command_init() -> Any:
    ts, thrust, speed, sat = _setters(RotorCommand, "timestamp_us", "thrust_n", "speed_rad_s", "saturated")

    def __init__(  # noqa: N807
        self: RotorCommand,
        timestamp_us: int,
        thrust_n: tuple[float, float, float, float],
        speed_rad_s: tuple[float, float, float, float],
        saturated: bool,
    ) -> None:
        ts(self, timestamp_us)
        thrust(self, thrust_n)
        speed(self, speed_rad_s)
        sat(self, saturated)

    return __init__


def _imu_sample_init() -> Any:
    ts, accel, gyro = _setters(ImuSample, "timestamp_us", "accel_flu_m_s2", "gyro_flu_rad_s")

    def __init__(self: ImuSample, timestamp_us: int, accel_flu_m_s2: Vec3, gyro_flu_rad_s: Vec3) -> None:  # noqa: N807
        ts(self, timestamp_us)
        accel(self, accel_flu_m_s2)
        gyro(self, gyro_flu_rad_s)

    return __init__


def _mag_sample_init() -> Any:
    ts, field = _setters(MagSample, "timestamp_us", "field_flu_gauss")

    def __init__(self: MagSample, timestamp_us: int, field_flu_gauss: Vec3) -> None:  # noqa: N807
        ts(self, timestamp_us)
        field(self, field_flu_gauss)

    return __init__


def _baro_sample_init() -> Any:
    ts, pressure, temperature = _setters(BaroSample, "timestamp_us", "pressure_hpa", "temperature_c")

    def __init__(self: BaroSample, timestamp_us: int, pressure_hpa: float, temperature_c: float) -> None:  # noqa: N807
        ts(self, timestamp_us)
        pressure(self, pressure_hpa)
        temperature(self, temperature_c)

    return __init__


def _actuator_outputs_init() -> Any:
    ts, rotor, armed_, lockstep_ = _setters(
        ActuatorOutputs, "timestamp_us", "rotor_norm", "armed", "lockstep"
    )

    def __init__(  # noqa: N807
        self: ActuatorOutputs,
        timestamp_us: int,
        rotor_norm: tuple[float, float, float, float],
        armed: bool,
        lockstep: bool,
    ) -> None:
        ts(self, timestamp_us)
        rotor(self, rotor_norm)
        armed_(self, armed)
        lockstep_(self, lockstep)

    return __init__


FAST_INITS: dict[type[Any], Any] = {
    VehicleState: _vehicle_state_init(),
    WrenchSetpoint: _wrench_setpoint_init(),
    RotorCommand: _rotor_command_init(),
    ImuSample: _imu_sample_init(),
    MagSample: _mag_sample_init(),
    BaroSample: _baro_sample_init(),
    ActuatorOutputs: _actuator_outputs_init(),
}
"""The hot message types and their written-out constructors, installed as their ``__init__``."""

for _cls, _init in FAST_INITS.items():
    _init.__qualname__ = f"{_cls.__qualname__}.__init__"
    _init.__doc__ = _cls.__init__.__doc__
    _cls.__init__ = _init


MESSAGE_TYPES: tuple[type[Any], ...] = (
    VehicleState,
    TrajectorySetpoint,
    AccelerationSetpoint,
    AttitudeSetpoint,
    WrenchSetpoint,
    RotorCommand,
    ImuSample,
    MagSample,
    BaroSample,
    GpsSample,
    GroundTruth,
    ActuatorOutputs,
)
"""Every message type of this module."""
