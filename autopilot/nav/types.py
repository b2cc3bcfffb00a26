"""What the commander, the navigator, its modes and the MAVLink edge exchange (pure values).

The flight modes keep PX4's names; their custom-mode numbers live at the MAVLink edge
(:mod:`autopilot.mavlink.px4_modes`). A command's :class:`Outcome` becomes a COMMAND_ACK result and,
when refused, a STATUSTEXT saying why.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

from autopilot.messages import TrajectorySetpoint, VehicleState
from autopilot.rotation import Quat, Vec3


class FlightMode(enum.Enum):
    """Flight modes (PX4 meanings)."""

    POSCTL = "POSCTL"
    ALTCTL = "ALTCTL"
    STABILIZED = "STABILIZED"
    AUTO_TAKEOFF = "AUTO.TAKEOFF"
    AUTO_LOITER = "AUTO.LOITER"
    AUTO_MISSION = "AUTO.MISSION"
    AUTO_RTL = "AUTO.RTL"
    AUTO_LAND = "AUTO.LAND"
    OFFBOARD = "OFFBOARD"


MANUAL_MODES = frozenset({FlightMode.POSCTL, FlightMode.ALTCTL, FlightMode.STABILIZED})
"""The modes the pilot's sticks fly (PX4's MAV_MODE_FLAG_MANUAL_INPUT_ENABLED modes)."""

CLIMB_RATE_MODES = frozenset({FlightMode.POSCTL, FlightMode.ALTCTL})
"""The manual modes whose throttle stick asks for a climb rate (centre: hold the altitude)."""


class LandedState(enum.IntEnum):
    """MAV_LANDED_STATE numbering."""

    UNDEFINED = 0
    ON_GROUND = 1
    IN_AIR = 2
    TAKEOFF = 3
    LANDING = 4


class Result(enum.Enum):
    """Outcome of a command (mapped to MAV_RESULT at the edge)."""

    ACCEPTED = "accepted"
    DENIED = "denied"
    TEMPORARILY_REJECTED = "temporarily rejected"
    UNSUPPORTED = "unsupported"
    FAILED = "failed"


@dataclass(frozen=True, slots=True)
class Outcome:
    """Result of a command and, when refused, why (sent as STATUSTEXT)."""

    result: Result
    reason: str = ""

    @property
    def ok(self) -> bool:
        """Accepted."""
        return self.result is Result.ACCEPTED


ACCEPTED = Outcome(Result.ACCEPTED)


@dataclass(frozen=True, slots=True)
class Home:
    """Home in the local frame.

    Attributes:
        pos_enu_m: position [m, ENU, local origin].
        yaw_rad: heading at arming [rad, ENU].
    """

    pos_enu_m: Vec3
    yaw_rad: float


@dataclass(frozen=True, slots=True)
class OffboardTarget:
    """An external setpoint (the MAVLink edge converts SET_POSITION_TARGET_* into this).

    ``None`` fields are not commanded. Attributes are ENU/SI like :class:`TrajectorySetpoint`; an
    attitude target (SET_ATTITUDE_TARGET) sets ``q_enu_flu`` (body → ENU) and ``thrust_norm``, the
    collective thrust as a fraction of the maximum in [0, 1], and bypasses the position loop.
    """

    timestamp_us: int
    pos_enu_m: Vec3 | None = None
    vel_enu_m_s: Vec3 | None = None
    acc_enu_m_s2: Vec3 | None = None
    yaw_rad: float | None = None
    yaw_rate_rad_s: float | None = None
    q_enu_flu: Quat | None = None
    thrust_norm: float | None = None


@dataclass(frozen=True, slots=True)
class NavOutput:
    """What the navigator wants this position-loop period.

    Attributes:
        timestamp_us: time of the period [µs].
        setpoint: trajectory for the cascade, or None (rotors stopped or at idle).
        armed: motors armed.
        idle: armed but on the ground waiting: rotors at idle speed, no control.
        mode: current flight mode.
        landed: landed state.
        events: human-readable events since the last period (for STATUSTEXT).
        attitude: offboard attitude target (q body → ENU, collective thrust fraction of maximum) that
            replaces the position loop, or None.
    """

    timestamp_us: int
    setpoint: TrajectorySetpoint | None
    armed: bool
    idle: bool
    mode: FlightMode
    landed: LandedState
    events: tuple[str, ...] = ()
    attitude: tuple[Quat, float] | None = None


class Events:
    """Human-readable events of the commander and the navigator, in the order they happened."""

    __slots__ = ("_items",)

    def __init__(self) -> None:
        self._items: list[str] = []

    def add(self, text: str) -> None:
        """One event."""
        self._items.append(text)

    def drain(self) -> tuple[str, ...]:
        """The events so far, once."""
        items, self._items = tuple(self._items), []
        return items


@dataclass(frozen=True, slots=True)
class MissionGoto:
    """Fly to ``pos_enu_m`` facing ``yaw_rad`` [rad, ENU], horizontal speed limit ``speed_m_s`` or cruise."""

    pos_enu_m: Vec3
    yaw_rad: float
    speed_m_s: float | None = None


@dataclass(frozen=True, slots=True)
class MissionLand:
    """Land here (the mission ends with the landing)."""


@dataclass(frozen=True, slots=True)
class MissionRtl:
    """Return to launch (the mission ends with the return)."""


MissionStep = MissionGoto | MissionLand | MissionRtl


class MissionRunner:
    """What AUTO.MISSION needs from a mission executor (kept abstract: the executor lives elsewhere)."""

    def has_mission(self) -> bool:  # pragma: no cover - interface
        """A valid mission is loaded."""
        raise NotImplementedError

    def start(self, now_us: int, state: VehicleState) -> Outcome:  # pragma: no cover - interface
        """Begin (or resume) at the current item."""
        raise NotImplementedError

    def target(self, now_us: int, state: VehicleState, home: Home) -> MissionStep | None:
        """What to fly now; None when the mission has finished."""
        raise NotImplementedError  # pragma: no cover - interface

    def pause(self) -> None:
        """The vehicle left AUTO.MISSION."""
        raise NotImplementedError  # pragma: no cover - interface
