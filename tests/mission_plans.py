"""Mission plans and a mission-service bench shared by the unit tests of the mission protocol
(``tests/unit/test_mission_service.py``) and its end-to-end test with MAVSDK over UDP
(``tests/sitl/test_mission_service_mavsdk.py``)."""

from __future__ import annotations

from dataclasses import dataclass, field

from autopilot.mavlink.codec import MavlinkCodec
from autopilot.mavlink.mission_service import MissionService
from autopilot.nav.mission import Command, Frame, MissionItem, MissionStore, MissionType

NAN = float("nan")
TIMEOUT_US = 500_000
RETRIES = 5
LAT0, LON0 = 473_977_420, 85_455_940  # PX4 SITL home, degE7

MISSION = MissionType.MISSION
FENCE = MissionType.FENCE
RALLY = MissionType.RALLY


@dataclass
class Bench:
    """The service under test, with the callbacks it made."""

    store: MissionStore
    service: MissionService
    vehicle: MavlinkCodec
    mission_changes: list[None] = field(default_factory=list)
    plan_changes: list[int] = field(default_factory=list)


def make_bench(**kwargs: int) -> Bench:
    store = MissionStore()
    vehicle = MavlinkCodec(1, 1)
    mission_changes: list[None] = []
    plan_changes: list[int] = []
    options = {"timeout_us": TIMEOUT_US, "retries": RETRIES, "current_interval_us": 0, **kwargs}
    service = MissionService(
        store,
        vehicle,
        system_id=1,
        on_mission_changed=lambda: mission_changes.append(None),
        on_plan_changed=plan_changes.append,
        **options,
    )
    return Bench(store, service, vehicle, mission_changes, plan_changes)


def wp(
    seq: int, frame: int, *, current: int = 0, hold: float = 0.0, radius: float = 1.0, **kw: float
) -> MissionItem:
    fields = {"x": LAT0 + 1000 * seq, "y": LON0 + 1000 * seq, "z": 10.0 + seq, "param3": 0.0, "param4": NAN}
    fields.update(kw)
    return MissionItem(
        seq,
        frame,
        Command.NAV_WAYPOINT,
        current,
        1,
        hold,
        radius,
        fields["param3"],
        fields["param4"],
        int(fields["x"]),
        int(fields["y"]),
        fields["z"],
    )


def cmd(
    seq: int, command: int, p1: float, p2: float, p3: float, p4: float, x: int = 0, y: int = 0, z: float = 0.0
) -> MissionItem:
    return MissionItem(seq, Frame.MISSION, command, 0, 1, p1, p2, p3, p4, x, y, z)


def mavsdk_mission(frame: int) -> list[MissionItem]:
    """The 9 items MAVSDK 4.1.0 made of [WP(speed 5, gimbal, photo), WP(loiter 2 s), WP] (§7 table)."""
    return [
        wp(0, frame, current=1, hold=0.0, radius=3.0),
        cmd(1, Command.DO_CHANGE_SPEED, 1, 5, -1, 0, z=NAN),
        cmd(2, Command.DO_GIMBAL_MANAGER_CONFIGURE, -2, -2, -1, -1),
        cmd(3, Command.DO_GIMBAL_MANAGER_PITCHYAW, -45, 0, NAN, NAN, x=12),
        cmd(4, Command.IMAGE_START_CAPTURE, 0, 0, 1, 0, z=NAN),
        wp(5, frame, hold=0.5, radius=1.0),
        cmd(6, Command.NAV_DELAY, 2, -1, -1, -1),
        wp(7, frame, hold=0.5, radius=1.0),
        cmd(8, Command.DO_GIMBAL_MANAGER_CONFIGURE, -3, -3, -1, -1),
    ]


def fence_plan() -> list[MissionItem]:
    """MAVSDK's geofence upload: a 3-vertex inclusion polygon and a 50 m exclusion circle, frame 0."""
    vertex = Command.NAV_FENCE_POLYGON_VERTEX_INCLUSION
    items = [
        MissionItem(i, Frame.GLOBAL, vertex, int(i == 0), 0, 3.0, 0, 0, 0, LAT0 + d, LON0 + e, 0.0, FENCE)
        for i, (d, e) in enumerate([(0, 0), (10_000, 0), (0, 10_000)])
    ]
    items.append(
        MissionItem(
            3, Frame.GLOBAL, Command.NAV_FENCE_CIRCLE_EXCLUSION, 0, 0, 50.0, 0, 0, 0, LAT0, LON0, 0.0, FENCE
        )
    )
    return items


def rally_plan() -> list[MissionItem]:
    return [
        MissionItem(
            i,
            Frame.GLOBAL_RELATIVE_ALT_INT,
            Command.NAV_RALLY_POINT,
            0,
            0,
            0,
            0,
            0,
            0,
            LAT0 + i,
            LON0,
            15.0,
            RALLY,
        )
        for i in range(2)
    ]
