"""The vehicle flown by the real MAVSDK-Python 4.x (``mavsdk.asyncio``) over real UDP, like a PX4 SITL."""

from __future__ import annotations

import asyncio
import math
from collections.abc import AsyncIterator
from dataclasses import dataclass
from pathlib import Path

import pymap3d
import pytest
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.param import ParamAsync
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync

from tests.sitl.procs import Proc, read_csv, start_autopilot, start_plant

pytestmark = pytest.mark.sitl


@dataclass
class Sitl:
    plant: Proc
    autopilot: Proc
    api_port: int
    out_dir: Path


def start_vehicle(out_dir: Path, frame: str, seed: int = 2) -> Sitl:
    plant, port = start_plant(out_dir, "--seed", str(seed), frame=frame)
    ap = start_autopilot(port, out_dir, "--gcs-port", "0", "--api-port", "0", frame=frame)
    _, line = ap.wait_line(r"api link on 127\.0\.0\.1:\d+", 60.0)
    api_port = int(line.split("api link on 127.0.0.1:")[1].split(",")[0])
    return Sitl(plant, ap, api_port, out_dir)


@pytest.fixture(params=["x", "+"])
def sitl(request: pytest.FixtureRequest, tmp_path: Path) -> AsyncIterator[Sitl]:
    vehicle = start_vehicle(tmp_path, request.param)
    try:
        yield vehicle
    finally:
        vehicle.autopilot.terminate()
        vehicle.plant.terminate()
        for proc in (vehicle.autopilot, vehicle.plant):
            try:
                proc.wait(20.0)
            finally:
                proc.kill()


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
        await mavsdk.add_any_connection(f"udpout://127.0.0.1:{sitl.api_port}")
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
    sitl.autopilot.terminate()
    sitl.autopilot.wait(30.0)
    sitl.plant.terminate()
    sitl.plant.wait(30.0)
    truth = read_csv(sitl.out_dir / "truth.csv")
    far = max(range(len(truth["x_enu_m"])), key=lambda i: truth["y_enu_m"][i])
    assert truth["y_enu_m"][far] == pytest.approx(30.0, abs=0.6)
    assert truth["x_enu_m"][far] == pytest.approx(20.0, abs=0.6)
    assert math.hypot(truth["x_enu_m"][-1], truth["y_enu_m"][-1]) < 1.0
    assert truth["z_enu_m"][-1] == pytest.approx(0.0, abs=0.05)
