"""The mission executor: flies the stored mission item by item (pure, clock-injected).

Items (``autopilot.nav.mission``): NAV_WAYPOINT (param1 hold time [s], param2 acceptance radius [m],
NaN/0 → ``NAV_ACC_RAD``, param4 yaw [deg], NaN → keep), NAV_TAKEOFF (climb to the item's altitude over
the current position), NAV_LOITER_TIME (param1 time [s]), NAV_DELAY (param1 delay [s]),
DO_CHANGE_SPEED (param2 speed [m/s], ≤ 0 → cruise), NAV_LAND and NAV_RETURN_TO_LAUNCH (hand over to the
navigator's LAND / RTL). Camera, gimbal and ROI items are acknowledged and passed over.

The executor reports progress the way MAVSDK reads it (``mavsdk-vehicle-interface.md`` §7):
``MISSION_ITEM_REACHED`` for every item completed (:meth:`MissionExecutor.pop_reached`) and the
``MISSION_CURRENT`` fields (:meth:`MissionExecutor.current`), with state COMPLETE after the last item.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from autopilot.messages import VehicleState
from autopilot.nav.mission import Command, MissionItem, MissionState, MissionStore, MissionType
from autopilot.nav.types import (
    ACCEPTED,
    Home,
    MissionGoto,
    MissionLand,
    MissionRtl,
    MissionRunner,
    MissionStep,
    Outcome,
    Result,
)
from autopilot.params import ParamStore
from autopilot.rotation import Vec3, quat_to_euler

# (lat [deg], lon [deg], alt AMSL [m]) → local ENU, or None while the origin is unknown
ToLocal = Callable[[float, float, float], Vec3 | None]


@dataclass(slots=True)
class _Active:
    seq: int
    target: Vec3 | None = None
    yaw_rad: float | None = None
    arrived_us: int | None = None


class MissionExecutor(MissionRunner):
    """Runs ``store``'s mission for the navigator."""

    def __init__(
        self,
        store: MissionStore,
        params: ParamStore,
        to_local: ToLocal,
        home_amsl_m: Callable[[], float | None],
    ) -> None:
        self._store = store
        self._params = params
        self._to_local = to_local
        self._home_amsl = home_amsl_m
        self._state = MissionState.NO_MISSION
        self._active: _Active | None = None
        self._reached: list[int] = []
        self._speed: float | None = None
        self._generation = -1

    # --- what the navigator asks -------------------------------------------------------------------

    def has_mission(self) -> bool:
        """A mission is stored."""
        return self._store.count(MissionType.MISSION) > 0

    def start(self, now_us: int, state: VehicleState) -> Outcome:  # noqa: ARG002 - interface
        """Begin at the current item (again from the first item after a completed run)."""
        if not self.has_mission():
            return Outcome(Result.DENIED, "Mission denied: no mission stored")
        self._sync()
        if self._state is MissionState.COMPLETE:
            self._store.set_current(0)
        self._state = MissionState.ACTIVE
        self._active = None
        return ACCEPTED

    def pause(self) -> None:
        """The navigator left AUTO.MISSION: remember where we were."""
        if self._state is MissionState.ACTIVE:
            self._state = MissionState.PAUSED
        self._active = None

    def target(self, now_us: int, state: VehicleState, home: Home) -> MissionStep | None:
        """What to fly now; None when the mission is finished (COMPLETE)."""
        self._sync()
        items = self._store.items(MissionType.MISSION)
        while True:
            seq = self._store.current_seq
            if seq >= len(items) or self._state is MissionState.COMPLETE:
                self._state = MissionState.COMPLETE
                return None
            self._state = MissionState.ACTIVE
            item = items[seq]
            if self._active is None or self._active.seq != seq:
                self._active = _Active(seq)
            step = self._step(item, now_us, state, home)
            if step is not None:
                return step
            self._complete(seq, len(items))

    # --- progress ----------------------------------------------------------------------------------

    def pop_reached(self) -> list[int]:
        """Items completed since the last call (for MISSION_ITEM_REACHED)."""
        out, self._reached = self._reached, []
        return out

    def current(self) -> tuple[int, int, int]:
        """(seq, total, MISSION_STATE) for MISSION_CURRENT."""
        self._sync()
        total = self._store.count(MissionType.MISSION)
        return (min(self._store.current_seq, max(0, total - 1)), total, int(self._state))

    # --- internals ---------------------------------------------------------------------------------

    def _sync(self) -> None:
        generation = self._store.generation(MissionType.MISSION)
        if generation != self._generation:
            self._generation = generation
            self._active = None
            self._speed = None
            self._state = MissionState.NOT_STARTED if self.has_mission() else MissionState.NO_MISSION

    def _complete(self, seq: int, total: int) -> None:
        self._reached.append(seq)
        self._active = None
        if seq + 1 >= total:
            self._state = MissionState.COMPLETE
        else:
            self._store.set_current(seq + 1)

    def _z_local(self, item: MissionItem, home: Home) -> float | None:
        """Local ENU height of an item's altitude (above home for frames 3/6, AMSL for 0/5)."""
        if item.altitude_is_relative:
            return home.pos_enu_m[2] + item.z
        home_amsl = self._home_amsl()
        return None if home_amsl is None else home.pos_enu_m[2] + (item.z - home_amsl)

    def _position(self, item: MissionItem, state: VehicleState, home: Home) -> Vec3 | None:
        """Local ENU target of a positional item (lat/lon 0, 0 means "over the current position")."""
        z = self._z_local(item, home)
        if z is None:
            return None
        if item.x == 0 and item.y == 0:
            return (state.pos_enu_m[0], state.pos_enu_m[1], z)
        home_amsl = self._home_amsl()
        if home_amsl is None:
            return None
        xy = self._to_local(item.latitude_deg, item.longitude_deg, home_amsl)
        return None if xy is None else (xy[0], xy[1], z)

    def _step(self, item: MissionItem, now_us: int, state: VehicleState, home: Home) -> MissionStep | None:
        active = self._active
        assert active is not None
        cmd = item.command
        yaw_now = quat_to_euler(state.q_enu_flu)[2]
        if cmd in (Command.NAV_WAYPOINT, Command.NAV_TAKEOFF, Command.NAV_LOITER_TIME):
            if active.target is None:
                if cmd == Command.NAV_TAKEOFF:
                    z = self._z_local(item, home)
                    active.target = None if z is None else (state.pos_enu_m[0], state.pos_enu_m[1], z)
                else:
                    active.target = self._position(item, state, home)
                if active.target is None:
                    return MissionGoto(state.pos_enu_m, yaw_now, self._speed)  # wait for the origin
                yaw = item.param4
                active.yaw_rad = math.radians(90.0 - yaw) if math.isfinite(yaw) else yaw_now
            target = active.target
            radius = self._params.get("NAV_ACC_RAD")
            if cmd == Command.NAV_WAYPOINT and math.isfinite(item.param2) and item.param2 > 0:
                radius = item.param2
            dxy = math.hypot(state.pos_enu_m[0] - target[0], state.pos_enu_m[1] - target[1])
            dz = abs(state.pos_enu_m[2] - target[2])
            if active.arrived_us is None and dxy <= radius and dz <= self._params.get("NAV_MC_ALT_RAD"):
                active.arrived_us = now_us
            if active.arrived_us is not None:
                hold = item.param1 if cmd in (Command.NAV_WAYPOINT, Command.NAV_LOITER_TIME) else 0.0
                hold = hold if math.isfinite(hold) and hold > 0 else 0.0
                if now_us - active.arrived_us >= hold * 1e6:
                    return None
            assert active.yaw_rad is not None
            return MissionGoto(target, active.yaw_rad, self._speed)
        if cmd == Command.NAV_DELAY:
            if active.arrived_us is None:
                active.arrived_us = now_us
                active.target = state.pos_enu_m
            delay = item.param1 if math.isfinite(item.param1) and item.param1 > 0 else 0.0
            if now_us - active.arrived_us >= delay * 1e6:
                return None
            assert active.target is not None
            return MissionGoto(active.target, yaw_now, self._speed)
        if cmd == Command.DO_CHANGE_SPEED:
            speed = item.param2
            # PX4 takes a speed <= 0 (−1: "no change", 0) as the cruise speed; 0 is no limit to fly by
            self._speed = None if not math.isfinite(speed) or speed <= 0 else speed
            return None
        if cmd == Command.NAV_LAND:
            self._reached.append(item.seq)
            self._state = MissionState.COMPLETE
            return MissionLand()
        if cmd == Command.NAV_RETURN_TO_LAUNCH:
            self._reached.append(item.seq)
            self._state = MissionState.COMPLETE
            return MissionRtl()
        return None  # camera / gimbal / ROI: acknowledged at upload, passed over here
