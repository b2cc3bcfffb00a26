"""Three vehicles fly missions at the same time: ``sitl run --count 3`` driven by the real MAVSDK 4.1 library.

What it shows: PX4's instance layout holds for the main job of a MAVSDK user. Each instance's API link
(127.0.0.1:14580+i) is one vehicle, with system id i+1 and its own home on the 5 m grid; one MAVSDK
``System`` per vehicle uploads a mission about that vehicle's own home (straight up, an 8 m square, return to
launch); the three missions are started together and fly at once, and none disturbs another: each
vehicle visits its own waypoints (ground truth of its ``flight.csv`` and the estimate MAVSDK sees),
lands back on its own home and disarms, and Ctrl-C then stops the six processes with status 0.

Why: ``test_fleet.py`` flies the fleet on setpoint scripts only, and the MAVSDK tests fly one vehicle;
a fleet fails in ways neither sees (a command, mission item or stream reaching the wrong vehicle, one
instance's home or link taken for another's, three pairs starving each other of CPU mid-flight).

The processes run paced to real time (``--speed-factor 1``), as PX4 SITL does with Gazebo: "at the same
time" is then wall time for all of them, and MAVSDK's wall-clock streams and timeouts mean what they
say. MAVSDK 4.x runs its C++ core in this process through ctypes (no ``mavsdk_server``, so no gRPC
port to choose): one ``Mavsdk`` instance per vehicle. Each connects with ``udpout`` to the API link's
fixed port, as the other MAVSDK tests do, rather than with ``udpin`` on 14540+i: every single-vehicle
SITL on this machine sends to 127.0.0.1:14540 as system 1 by default, and MAVSDK would take it for
vehicle 1.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import signal
import time
from collections.abc import AsyncIterator, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.mission import MissionAsync, MissionItem, MissionPlan
from mavsdk.asyncio.plugins.param import ParamAsync
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

from autopilot.geodesy import LocalFrame
from sitl.fleet import grid_homes
from sitl.sensors import DEFAULT_HOME
from sitl.supervisor import Child
from tests.sitl.procs import read_csv, spawn
from tests.sitl.test_mavsdk import first

pytestmark = pytest.mark.sitl

COUNT = 3
INSTANCE = 0  # the fleet's first instance: PX4's layout puts instance i on fixed ports
API_PORT = 14580 + INSTANCE  # instance i's API link binds 14580 + i, its ground link 18570 + i
ALTITUDES_M = (5.0, 6.5, 8.0)  # one per vehicle: their squares overlap on the 5 m grid, their heights do not
CORNERS_EN_M = ((4.0, 4.0), (-4.0, 4.0), (-4.0, -4.0), (4.0, -4.0))  # an 8 m square about home (east, north)
SPEED_M_S = 4.0
ACCEPTANCE_M = 0.5
VISIT_M = 1.5  # closest approach to each waypoint
LANDED_M = 2.0  # final position from home
AIRBORNE_M = 1.0  # height above home that counts as "in the air"
TIMEOUT_S = 90.0  # each phase of the flight, for all three at once


@dataclass
class Vehicle:
    """One vehicle as its MAVSDK ``System`` sees it, and what the test recorded of its flight.

    One plugin object of each kind per vehicle: a MAVSDK ``Mission`` plugin maps the vehicle's mission
    items to the plan's from its own upload, so progress read through another instance never comes."""

    index: int
    system: Any
    home: tuple[float, float, float]  # HOME_POSITION: lat, lon [deg], alt [m AMSL]
    altitude_m: float
    telemetry: TelemetryAsync
    mission: MissionAsync
    samples: list[tuple[float, float, float, float]] = field(default_factory=list)  # wall s, E, N, U
    progress: list[tuple[int, int]] = field(default_factory=list)

    @property
    def frame(self) -> LocalFrame:
        return LocalFrame(*self.home)

    @property
    def waypoints(self) -> list[tuple[float, float, float]]:
        """Where the mission goes, ENU about home [m]: up over home, then the square's corners."""
        return [(0.0, 0.0, self.altitude_m)] + [(e, n, self.altitude_m) for e, n in CORNERS_EN_M]

    @property
    def track(self) -> list[tuple[float, float, float]]:
        """The positions MAVSDK reported, ENU about home [m]."""
        return [(e, n, u) for _, e, n, u in self.samples]

    def enu(self, lat_deg: float, lon_deg: float, alt_amsl_m: float) -> tuple[float, float, float]:
        e, n, u = self.frame.geodetic_to_enu(lat_deg, lon_deg, alt_amsl_m)
        return float(e), float(n), float(u)


@pytest.fixture
def fleet(tmp_path: Path) -> Iterator[Child]:
    """``sitl run --count 3`` paced to real time, once every autopilot has printed its links."""
    run = spawn(
        ["-m", "sitl.cli", "run", "--count", str(COUNT), "--instance", str(INSTANCE), "--speed-factor", "1",
         "--log-dir", str(tmp_path)],
        "sitl run --count 3",
    )  # fmt: skip
    try:
        for i in range(COUNT):
            links = rf"GCS link 127\.0\.0\.1:{18570 + INSTANCE + i}, API link 127\.0\.0\.1:{API_PORT + i}"
            run.wait_line(rf"^\[{INSTANCE + i}\] autopilot: {links}", 90.0, stream="out")
        yield run
    finally:
        run.stop(30.0, sig=signal.SIGINT)  # Ctrl-C first: it stops the six children, then itself


async def connect(mavsdk: Mavsdk, index: int) -> Vehicle:
    """The vehicle of instance ``index``, healthy, with its home and its mission uploaded."""
    await mavsdk.add_any_connection(f"udpout://127.0.0.1:{API_PORT + index}")
    system = await mavsdk.first_autopilot(timeout_s=30.0)
    assert system is not None, f"no autopilot on API link {API_PORT + index}"
    assert await system.get_system_id() == INSTANCE + index + 1
    telemetry = TelemetryAsync(system)
    await first(telemetry.subscribe_health_all_ok(), bool, 60.0)
    home: Any = await first(telemetry.subscribe_home(), lambda h: True, 10.0)
    lla = (home.latitude_deg, home.longitude_deg, home.absolute_altitude_m)
    vehicle = Vehicle(index, system, lla, ALTITUDES_M[index], telemetry, MissionAsync(system))
    # 50 Hz of wall time: a sample every 8 cm at 4 m/s (the default 10 Hz is one every 40 cm)
    await telemetry.set_rate_position(50.0)
    # return at the mission's height, not the default RTL_RETURN_ALT of 30 m
    await ParamAsync(system).set_param_float("RTL_RETURN_ALT", vehicle.altitude_m)
    items = []
    for e, n, u in vehicle.waypoints:
        lat, lon, _ = vehicle.frame.enu_to_geodetic(e, n, 0.0)
        items.append(
            MissionItem(
                latitude_deg=float(lat),
                longitude_deg=float(lon),
                relative_altitude_m=u,
                speed_m_s=SPEED_M_S,
                is_fly_through=False,
                acceptance_radius_m=ACCEPTANCE_M,
            )
        )
    await vehicle.mission.set_return_to_launch_after_mission(True)
    await vehicle.mission.upload_mission(MissionPlan(items))
    return vehicle


async def record(vehicle: Vehicle) -> None:
    """Every position (ENU about home, with its wall time) and mission progress, until cancelled."""

    async def positions() -> None:
        async for p in vehicle.telemetry.subscribe_position():
            vehicle.samples.append((time.monotonic(), *vehicle.enu(p.latitude_deg, p.longitude_deg,
                                                                  p.absolute_altitude_m)))  # fmt: skip

    async def progress() -> None:
        async for pr in vehicle.mission.subscribe_mission_progress():
            vehicle.progress.append((pr.current, pr.total))

    await asyncio.gather(positions(), progress())


async def start(vehicle: Vehicle) -> None:
    await ActionAsync(vehicle.system).arm()
    await vehicle.mission.start_mission()


async def finish(vehicle: Vehicle) -> tuple[float, float, float]:
    """Wait until the mission is finished and the vehicle has landed and disarmed; its final position.

    MAVSDK's finished flag is polled at each position sample (50 Hz): a progress subscription made now
    would see nothing if the last change had already come."""
    mission, telemetry = vehicle.mission, vehicle.telemetry
    async with asyncio.timeout(TIMEOUT_S):
        async for _ in telemetry.subscribe_position():
            if await mission.is_mission_finished():
                break
    await first(telemetry.subscribe_armed(), lambda armed: not armed, TIMEOUT_S)
    await first(telemetry.subscribe_in_air(), lambda in_air: not in_air, 10.0)
    final: Any = await first(telemetry.subscribe_position(), lambda p: True, 5.0)
    return vehicle.enu(final.latitude_deg, final.longitude_deg, final.absolute_altitude_m)


def airborne(vehicle: Vehicle) -> tuple[float, float]:
    """Wall times of the first and the last sample above :data:`AIRBORNE_M`."""
    up = [t for t, _, _, u in vehicle.samples if u > AIRBORNE_M]
    assert up, f"vehicle {vehicle.index} never rose above {AIRBORNE_M} m"
    return up[0], up[-1]


def closest(track: list[tuple[float, float, float]], point: tuple[float, float, float]) -> float:
    return min(math.dist(p, point) for p in track)


@contextlib.asynccontextmanager
async def mavsdks(count: int) -> AsyncIterator[list[Mavsdk]]:
    """``count`` MAVSDK instances (ground stations), closed on the way out."""
    config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with contextlib.AsyncExitStack() as stack:
        yield [await stack.enter_async_context(Mavsdk(config)) for _ in range(count)]


def assert_own_homes(vehicles: list[Vehicle]) -> None:
    """Each vehicle's HOME_POSITION is its own point of the grid about PX4's default home (vehicle 1
    5 m east of vehicle 0, vehicle 2 5 m north of it)."""
    center = (DEFAULT_HOME.lat_deg, DEFAULT_HOME.lon_deg, DEFAULT_HOME.alt_amsl_m)
    frame = LocalFrame(*center)
    for v, grid in zip(vehicles, grid_homes(center, len(vehicles)), strict=True):
        e, n, _ = frame.geodetic_to_enu(*v.home)
        ge, gn, _ = frame.geodetic_to_enu(*grid)
        assert math.hypot(e - ge, n - gn) < 1.0, (
            f"vehicle {v.index}: home at {e:.2f} E {n:.2f} N, grid {ge} E {gn} N"
        )


async def test_three_vehicles_fly_their_own_missions_at_once(fleet: Child, tmp_path: Path) -> None:
    async with mavsdks(COUNT) as instances:
        vehicles = list(await asyncio.gather(*(connect(m, i) for i, m in enumerate(instances))))
        assert_own_homes(vehicles)
        recorders = [asyncio.create_task(record(v)) for v in vehicles]
        try:
            async with asyncio.timeout(TIMEOUT_S):
                await asyncio.gather(*(start(v) for v in vehicles))
            t_start = time.monotonic()
            finals = await asyncio.gather(*(finish(v) for v in vehicles))
            flown_s = time.monotonic() - t_start
        finally:
            for task in recorders:
                task.cancel()
            await asyncio.gather(*recorders, return_exceptions=True)
    # Ctrl-C stops all six processes, and the autopilots write their logs
    fleet.signal(signal.SIGINT)
    assert fleet.exit_code(60.0) == 0, fleet.text()[-3000:]

    spans = [airborne(v) for v in vehicles]
    overlap_s = min(end for _, end in spans) - max(begin for begin, _ in spans)
    lines = [
        f"missions started to all disarmed {flown_s:.1f} s; all three in the air at once {overlap_s:.1f} s"
    ]
    figures = []
    for v, final in zip(vehicles, finals, strict=True):
        log = read_csv(tmp_path / f"vehicle-{v.index}" / "flight.csv")
        truth = list(zip(log["truth_x_enu_m"], log["truth_y_enu_m"], log["truth_z_enu_m"], strict=True))
        seen = [closest(v.track, wp) for wp in v.waypoints]  # the estimate, as MAVSDK saw it
        real = [closest(truth, wp) for wp in v.waypoints]  # the plant's ground truth
        landed = (math.hypot(final[0], final[1]), math.hypot(truth[-1][0], truth[-1][1]))
        figures.append((seen, real, landed))
        lines.append(
            f"vehicle {v.index}: closest approach {' '.join(f'{d:.2f}' for d in seen)} m (MAVSDK), "
            f"{' '.join(f'{d:.2f}' for d in real)} m (truth); landed {landed[0]:.2f} m (MAVSDK), "
            f"{landed[1]:.2f} m (truth) from home; progress {v.progress[-1] if v.progress else None}"
        )
    print("\n" + "\n".join(lines))

    assert overlap_s > 10.0, spans
    for v, (seen, real, landed) in zip(vehicles, figures, strict=True):
        total = len(v.waypoints)  # 5 items: straight up over home, then the four corners
        assert (total, total) in v.progress, (v.index, v.progress)
        assert max(seen) < VISIT_M, (v.index, seen)
        assert max(real) < VISIT_M, (v.index, real)
        assert max(landed) < LANDED_M, (v.index, landed)
