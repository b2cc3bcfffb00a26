"""A navigator flown by an ideal vehicle, for the unit tests of the commander, the modes and the missions.

No plant, no processes: every position-loop period the vehicle is put where the navigator's setpoint
says (position and velocity; a velocity-only setpoint is integrated), so what a test sees is the
navigator's own logic. The ground is at the starting height: the vehicle never goes below it, and a
setpoint below the ground makes the thrust drop (the land detector's evidence of a touchdown).
"""

from __future__ import annotations

import math
from collections.abc import Callable

from autopilot.geodesy import LocalFrame
from autopilot.messages import VehicleState
from autopilot.nav.mission import Command, Frame, MissionItem, MissionStore, MissionType
from autopilot.nav.mission_executor import MissionExecutor
from autopilot.nav.navigator import Navigator
from autopilot.nav.types import NavOutput
from autopilot.params import ParamStore
from autopilot.rotation import Vec3, euler_to_quat, quat_yaw

TICK_US = 20_000  # 50 Hz position loop
DT_S = TICK_US / 1e6
T0_US = 1_000_000
ORIGIN_LLA = (47.397742, 8.545594, 488.0)  # PX4 SITL home: the local origin
NAN = math.nan
ZERO3: Vec3 = (0.0, 0.0, 0.0)


def state_at(
    t_us: int, pos: Vec3 = ZERO3, vel: Vec3 = ZERO3, yaw: float = 0.0, roll: float = 0.0
) -> VehicleState:
    """A vehicle state (ENU, yaw 0 = nose east)."""
    return VehicleState(t_us, pos, vel, euler_to_quat(roll, 0.0, yaw))


class Flight:
    """A navigator and the ideal vehicle it flies (see the module docstring).

    Args:
        params: parameter values (the defaults for the rest).
        pos: where the vehicle starts, on the ground [m, ENU].
        yaw: its heading [rad, ENU].
    """

    def __init__(self, params: dict[str, float] | None = None, pos: Vec3 = ZERO3, yaw: float = 0.0) -> None:
        self.params = ParamStore(params or {})
        self.nav = Navigator(self.params)
        self.t_us = T0_US
        self.ground_z = pos[2]
        self.state = state_at(self.t_us, pos, yaw=yaw)
        self.outputs: list[NavOutput] = []
        self.events: list[str] = []
        self.frame = LocalFrame(*ORIGIN_LLA)
        self.store = MissionStore()
        self.executor = MissionExecutor(self.store, self.params, self.frame.geodetic_to_enu, self.home_amsl)
        self.nav.attach_mission(self.executor)

    def home_amsl(self) -> float | None:
        home = self.nav.home
        return None if home is None else self.frame.enu_to_geodetic(*home.pos_enu_m)[2]

    @property
    def pos(self) -> Vec3:
        return self.state.pos_enu_m

    def put(self, pos: Vec3, vel: Vec3 = ZERO3, yaw: float | None = None) -> None:
        """Move the vehicle (its clock stays)."""
        yaw = quat_yaw(self.state.q_enu_flu) if yaw is None else yaw
        self.state = state_at(self.t_us, pos, vel, yaw)

    def step(self, thrust: float | None = None) -> NavOutput:
        """One position-loop period: the navigator on the current state, then the vehicle follows."""
        self.t_us += TICK_US
        self.state = VehicleState(
            self.t_us, self.state.pos_enu_m, self.state.vel_enu_m_s, self.state.q_enu_flu
        )
        on_ground = self.state.pos_enu_m[2] <= self.ground_z + 1e-9
        if thrust is None:
            thrust = 0.5 if on_ground and self.state.vel_enu_m_s[2] == 0.0 else 1.0
        out = self.nav.update(self.t_us, self.state, DT_S, thrust)
        self.outputs.append(out)
        self.events += out.events
        sp = out.setpoint
        if sp is not None:
            vel = sp.vel_enu_m_s or ZERO3
            if sp.pos_enu_m is not None:
                pos = sp.pos_enu_m
            else:
                p = self.state.pos_enu_m
                pos = (p[0] + vel[0] * DT_S, p[1] + vel[1] * DT_S, p[2] + vel[2] * DT_S)
            if pos[2] < self.ground_z:  # the ground carries it
                pos, vel = (pos[0], pos[1], self.ground_z), (0.0, 0.0, 0.0)
            self.state = state_at(self.t_us, pos, vel, sp.yaw_rad)
        return out

    def run(self, seconds: float) -> list[NavOutput]:
        """``seconds`` of periods."""
        return [self.step() for _ in range(round(seconds / DT_S))]

    def run_until(self, done: Callable[[NavOutput], bool], max_s: float) -> list[NavOutput]:
        """Periods until ``done`` holds for one (AssertionError after ``max_s``)."""
        outs: list[NavOutput] = []
        for _ in range(round(max_s / DT_S)):
            outs.append(self.step())
            if done(outs[-1]):
                return outs
        raise AssertionError(f"not done within {max_s} s: last output {outs[-1]}")

    def ready(self) -> None:
        """A first period with an estimate (home becomes where the vehicle is), then armed."""
        self.step()
        outcome = self.nav.commander.arm(self.t_us, self.state)
        assert outcome.ok, outcome

    def airborne(self, height_m: float = 10.0) -> None:
        """Armed, taken off and holding ``height_m`` above the start in AUTO.LOITER."""
        self.ready()
        outcome = self.nav.takeoff(self.t_us, self.state, height_m)
        assert outcome.ok, outcome
        self.run_until(lambda out: out.mode.value == "AUTO.LOITER", 60.0)
        self.run(2.0)  # the trajectory arrives and comes to rest
        assert abs(self.pos[2] - (self.ground_z + height_m)) < 1e-6

    def geo(self, east_m: float, north_m: float) -> tuple[int, int]:
        """(lat, lon) in degE7 of a point of the local frame."""
        lat, lon, _ = self.frame.enu_to_geodetic(east_m, north_m, 0.0)
        return round(lat * 1e7), round(lon * 1e7)

    def upload(self, items: list[MissionItem]) -> None:
        self.store.replace(MissionType.MISSION, items)


def waypoint(
    seq: int,
    lat_lon_e7: tuple[int, int],
    rel_alt_m: float,
    *,
    hold_s: float = 0.0,
    radius_m: float = NAN,
    yaw_deg: float = NAN,
) -> MissionItem:
    """NAV_WAYPOINT, altitude above home (frame 3, as MAVSDK uploads it)."""
    lat, lon = lat_lon_e7
    return MissionItem(
        seq, Frame.GLOBAL_RELATIVE_ALT, Command.NAV_WAYPOINT, int(seq == 0), 1,
        hold_s, radius_m, 0.0, yaw_deg, lat, lon, rel_alt_m,
    )  # fmt: skip


def command(seq: int, cmd: int, p1: float = 0.0, p2: float = 0.0, z: float = NAN) -> MissionItem:
    """A non-positional item (frame MISSION)."""
    return MissionItem(seq, Frame.MISSION, cmd, int(seq == 0), 1, p1, p2, 0.0, 0.0, 0, 0, z)


def positional(
    seq: int, cmd: int, lat_lon_e7: tuple[int, int], rel_alt_m: float, p1: float = 0.0
) -> MissionItem:
    """A positional item other than a waypoint (takeoff, loiter time, land), altitude above home."""
    lat, lon = lat_lon_e7
    return MissionItem(
        seq, Frame.GLOBAL_RELATIVE_ALT, cmd, int(seq == 0), 1, p1, 0.0, 0.0, NAN, lat, lon, rel_alt_m
    )
