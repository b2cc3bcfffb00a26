"""The vehicle flown by the real MAVSDK-Python 4.x (``mavsdk.asyncio``) over real UDP, like a PX4 SITL."""

from __future__ import annotations

import asyncio
import math
from collections.abc import AsyncIterator, Callable
from typing import Any

import pymap3d
import pytest
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.mission import MissionAsync, MissionItem, MissionPlan
from mavsdk.asyncio.plugins.offboard import Attitude, OffboardAsync, PositionNedYaw, VelocityNedYaw
from mavsdk.asyncio.plugins.param import ParamAsync
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

from sitl.testing import SitlVehicle
from tests.sitl.procs import PAIR_CPU, read_csv

pytestmark = pytest.mark.sitl


Sitl = SitlVehicle  # what this file's fixtures hand the tests (and test_failure_injection's, …)


def start_vehicle(
    sitl_vehicle: Callable[..., SitlVehicle],
    frame: str,
    seed: int = 2,
    params: dict[str, float] | None = None,
) -> SitlVehicle:
    """A vehicle from the plugin's factory for a wall-clock client in lockstep (the factory adds the
    parameters a wall-clock client needs), plant and autopilot sharing one CPU."""
    return sitl_vehicle(frame=frame, seed=seed, params=params or {}, cpu=PAIR_CPU)


@pytest.fixture(params=["x", "+"])
def sitl(request: pytest.FixtureRequest, sitl_vehicle: Callable[..., SitlVehicle]) -> SitlVehicle:
    return start_vehicle(sitl_vehicle, request.param)


async def first(stream: AsyncIterator[object], predicate: object, timeout_s: float) -> object:
    """First item of an async stream for which ``predicate`` holds, within ``timeout_s``."""
    async with asyncio.timeout(timeout_s):
        async for item in stream:
            if predicate(item):
                return item
    raise AssertionError("stream ended")


async def local_origin(telemetry: TelemetryAsync) -> tuple[float, float, float]:
    """The geodetic origin of LOCAL_POSITION_NED, from one position and one local position sample."""
    pos = await first(telemetry.subscribe_position(), lambda p: True, 10.0)
    pv = await first(telemetry.subscribe_position_velocity_ned(), lambda p: True, 10.0)
    n, e, d = pv.position.north_m, pv.position.east_m, pv.position.down_m
    lat, lon, alt = pymap3d.ned2geodetic(
        -n, -e, -d, pos.latitude_deg, pos.longitude_deg, pos.absolute_altitude_m
    )
    return float(lat), float(lon), float(alt)


async def test_connect_takeoff_goto_rtl_land(sitl: Sitl) -> None:
    config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(config) as mavsdk:
        await mavsdk.add_any_connection(sitl.mavsdk_url)
        system = await mavsdk.first_autopilot(timeout_s=20.0)
        assert system is not None
        telemetry, action, param = TelemetryAsync(system), ActionAsync(system), ParamAsync(system)
        # health all OK (gyro, accel, mag, local, global position, home)
        await first(telemetry.subscribe_health_all_ok(), bool, 60.0)
        # parameters: the takeoff altitude through MIS_TAKEOFF_ALT, read back
        await action.set_takeoff_altitude(10.0)
        assert await action.get_takeoff_altitude() == pytest.approx(10.0)
        assert await param.get_param_float("MIS_TAKEOFF_ALT") == pytest.approx(10.0)
        await action.arm()
        await first(telemetry.subscribe_armed(), bool, 10.0)
        await action.takeoff()
        await first(telemetry.subscribe_position(), lambda p: abs(p.relative_altitude_m - 10.0) < 0.3, 60.0)
        mode = await first(telemetry.subscribe_flight_mode(), lambda m: m.name == "HOLD", 30.0)
        assert mode is not None
        # goto 30 m north, 20 m east of the local origin
        lat0, lon0, alt0 = await local_origin(telemetry)
        home = await first(telemetry.subscribe_home(), lambda h: True, 10.0)
        lat, lon, _ = pymap3d.ned2geodetic(30.0, 20.0, 0.0, lat0, lon0, alt0)
        target_amsl = home.absolute_altitude_m + 10.0
        await action.goto_location(float(lat), float(lon), target_amsl, float("nan"))

        def arrived(pv: object) -> bool:
            p = pv.position
            return (
                math.hypot(p.north_m - 30.0, p.east_m - 20.0) < 0.5
                and math.hypot(pv.velocity.north_m_s, pv.velocity.east_m_s) < 0.2
            )

        await first(telemetry.subscribe_position_velocity_ned(), arrived, 90.0)
        # return and land at home, then disarm
        await action.return_to_launch()
        await first(telemetry.subscribe_armed(), lambda a: not a, 180.0)
        final = await first(telemetry.subscribe_position(), lambda p: True, 10.0)
        east, north, _ = pymap3d.geodetic2enu(
            final.latitude_deg, final.longitude_deg, final.absolute_altitude_m,
            home.latitude_deg, home.longitude_deg, home.absolute_altitude_m,
        )  # fmt: skip
        assert math.hypot(float(east), float(north)) < 1.0
    # plant ground truth agrees: it went 30 m north / 20 m east (within the origin's GPS offset) and came back
    sitl.stop()
    truth = read_csv(sitl.log_dir / "truth.csv")
    far = max(range(len(truth["x_enu_m"])), key=lambda i: truth["y_enu_m"][i])
    assert truth["y_enu_m"][far] == pytest.approx(30.0, abs=0.6)
    assert truth["x_enu_m"][far] == pytest.approx(20.0, abs=0.6)
    assert math.hypot(truth["x_enu_m"][-1], truth["y_enu_m"][-1]) < 1.0
    assert truth["z_enu_m"][-1] == pytest.approx(0.0, abs=0.05)


async def connect(sitl: Sitl, mavsdk: Mavsdk) -> Any:
    await mavsdk.add_any_connection(sitl.mavsdk_url)
    system = await mavsdk.first_autopilot(timeout_s=20.0)
    assert system is not None
    await first(TelemetryAsync(system).subscribe_health_all_ok(), bool, 60.0)
    return system


async def test_mission_upload_download_fly_rtl(sitl: Sitl) -> None:
    config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(config) as mavsdk:
        system = await connect(sitl, mavsdk)
        telemetry, action, mission = TelemetryAsync(system), ActionAsync(system), MissionAsync(system)
        home = await first(telemetry.subscribe_home(), lambda h: True, 10.0)
        legs = ((15.0, 0.0, 1.0), (15.0, 15.0, 2.0), (0.0, 15.0, 1.5), (0.0, 0.0, 1.0))  # north, east, radius
        items = []
        targets = []
        for north, east, radius in legs:
            lat, lon, _ = pymap3d.ned2geodetic(north, east, 0.0, home.latitude_deg, home.longitude_deg, 0.0)
            targets.append((float(lat), float(lon), radius))
            items.append(
                MissionItem(
                    latitude_deg=float(lat),
                    longitude_deg=float(lon),
                    relative_altitude_m=8.0,
                    speed_m_s=4.0,
                    is_fly_through=False,
                    acceptance_radius_m=radius,
                    loiter_time_s=0.5,
                )
            )
        plan = MissionPlan(items)
        await mission.set_return_to_launch_after_mission(False)
        await mission.upload_mission(plan)
        downloaded = await mission.download_mission()
        assert len(downloaded.mission_items) == len(items)
        for sent, got in zip(items, downloaded.mission_items, strict=True):
            assert got.latitude_deg == pytest.approx(sent.latitude_deg, abs=1e-7)
            assert got.longitude_deg == pytest.approx(sent.longitude_deg, abs=1e-7)
            assert got.relative_altitude_m == pytest.approx(sent.relative_altitude_m, abs=1e-3)
            assert got.acceptance_radius_m == pytest.approx(sent.acceptance_radius_m)
            assert got.speed_m_s == pytest.approx(sent.speed_m_s)
        await action.set_takeoff_altitude(8.0)
        await action.arm()
        await action.takeoff()
        await first(telemetry.subscribe_position(), lambda p: abs(p.relative_altitude_m - 8.0) < 0.3, 60.0)
        closest = [math.inf] * len(targets)
        # streams are paced in wall time: at ~20x lockstep the default 10 Hz position is one sample per
        # ~2 s of flight, too sparse to see a 1 m acceptance radius; 200 Hz gives one per ~0.4 m at 4 m/s
        await telemetry.set_rate_position(200.0)

        async def track() -> None:
            async for p in telemetry.subscribe_position():
                for i, (lat, lon, _) in enumerate(targets):
                    e, n, _ = pymap3d.geodetic2enu(lat, lon, 0.0, p.latitude_deg, p.longitude_deg, 0.0)
                    closest[i] = min(closest[i], math.hypot(float(e), float(n)))

        tracker = asyncio.create_task(track())
        try:
            await mission.start_mission()
            await first(mission.subscribe_mission_progress(), lambda pr: pr.current == pr.total, 180.0)
            async with asyncio.timeout(10.0):
                while not await mission.is_mission_finished():
                    await first(telemetry.subscribe_position(), lambda p: True, 5.0)
        finally:
            tracker.cancel()
        for (_, _, radius), dist in zip(targets, closest, strict=True):
            assert dist <= radius, f"waypoint missed by {dist:.2f} m (radius {radius} m)"
        await action.return_to_launch()
        await first(telemetry.subscribe_armed(), lambda a: not a, 180.0)
        final = await first(telemetry.subscribe_position(), lambda p: True, 10.0)
        e, n, _ = pymap3d.geodetic2enu(
            final.latitude_deg, final.longitude_deg, 0.0, home.latitude_deg, home.longitude_deg, 0.0
        )
        assert math.hypot(float(e), float(n)) < 1.0


async def test_offboard_position_and_velocity(sitl: Sitl) -> None:
    config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(config) as mavsdk:
        system = await connect(sitl, mavsdk)
        telemetry, action, offboard = TelemetryAsync(system), ActionAsync(system), OffboardAsync(system)
        await action.set_takeoff_altitude(6.0)
        await action.arm()
        await action.takeoff()
        await first(telemetry.subscribe_position(), lambda p: abs(p.relative_altitude_m - 6.0) < 0.3, 60.0)
        pv = await first(telemetry.subscribe_position_velocity_ned(), lambda p: True, 5.0)
        n0, e0, d0 = pv.position.north_m, pv.position.east_m, pv.position.down_m
        # position control: 8 m north, 4 m east, 2 m higher, facing east
        await offboard.set_position_ned(PositionNedYaw(n0 + 8.0, e0 + 4.0, d0 - 2.0, 90.0))
        await offboard.start()
        await first(telemetry.subscribe_flight_mode(), lambda m: m.name == "OFFBOARD", 10.0)

        def at(n: float, e: float, d: float) -> Any:
            return lambda q: (
                math.dist((q.position.north_m, q.position.east_m, q.position.down_m), (n, e, d)) < 0.3
            )

        await first(telemetry.subscribe_position_velocity_ned(), at(n0 + 8.0, e0 + 4.0, d0 - 2.0), 60.0)
        heading = await first(telemetry.subscribe_heading(), lambda h: True, 5.0)
        assert abs(math.remainder(heading.heading_deg - 90.0, 360.0)) < 3.0
        # velocity control: 2 m/s south
        await offboard.set_velocity_ned(VelocityNedYaw(-2.0, 0.0, 0.0, 90.0))
        moving = await first(
            telemetry.subscribe_position_velocity_ned(), lambda q: q.velocity.north_m_s < -1.9, 30.0
        )
        assert abs(moving.velocity.east_m_s) < 0.3
        assert abs(moving.velocity.down_m_s) < 0.3
        await offboard.stop()
        await first(telemetry.subscribe_flight_mode(), lambda m: m.name == "HOLD", 10.0)
        await first(
            telemetry.subscribe_velocity_ned(), lambda v: math.hypot(v.north_m_s, v.east_m_s) < 0.2, 30.0
        )
        # attitude control (SET_ATTITUDE_TARGET): a 6° roll at about hover thrust, facing east
        await offboard.set_attitude(Attitude(6.0, 0.0, 90.0, 0.53))
        await offboard.start()
        rolled = await first(
            telemetry.subscribe_attitude_euler(), lambda a: abs(a.roll_deg - 6.0) < 0.5, 10.0
        )
        assert abs(rolled.pitch_deg) < 1.0
        assert abs(math.remainder(rolled.yaw_deg - 90.0, 360.0)) < 2.0
        await offboard.stop()
        await first(
            telemetry.subscribe_velocity_ned(), lambda v: math.hypot(v.north_m_s, v.east_m_s) < 0.2, 60.0
        )
        await action.land()
        await first(telemetry.subscribe_armed(), lambda a: not a, 120.0)
