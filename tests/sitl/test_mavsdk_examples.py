"""What MAVSDK-Python's official examples do, against the real vehicle (plant + autopilot, lockstep).

``tools/run_mavsdk_examples.py`` runs the examples themselves (MAVSDK 3.x, in their own venv); these
tests pin down the vehicle-side fixes they needed, with the project's MAVSDK 4.x and, where the 3.x
library behaves differently, with MAVSDK 3.x in a venv the project's own files create.
"""

from __future__ import annotations

import os
import socket
import subprocess
from collections.abc import Callable
from dataclasses import astuple
from pathlib import Path

import pytest
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.info import InfoAsync
from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
from mavsdk.plugins.mission_raw import MissionItem as RawItem

from autopilot.nav.mission import Command, Frame, MissionItem, MissionType
from tests.sitl.test_mavsdk import Sitl, first, start_vehicle

pytestmark = pytest.mark.sitl
FENCE = MissionType.FENCE
# AUTOPILOT_VERSION as the vehicle reports it (autopilot.mavlink.vehicle.FLIGHT_SW_VERSION: PX4 1.15.0)
VERSION = "1.15.0 RELEASE"
ROUNDS = 3  # connections per test: each asks for the version again right after connecting


def free_tcp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


@pytest.fixture
def vehicle(sitl_vehicle: Callable[..., Sitl]) -> Sitl:
    return start_vehicle(sitl_vehicle, "x")


def example_geofence_items(lat_deg: float, lon_deg: float) -> list[RawItem]:
    """The items MAVSDK 3.x sends for ``examples/geofence.py`` (``geofence_impl.cpp``
    ``assemble_items``, v3.10.2: frame GLOBAL_INT, current = 1 on item 0): a 4-vertex inclusion polygon
    ±0.0001° around home, then ``Circle(Point(0, 0), 0, INCLUSION)``, the placeholder circle."""
    vertex, circle = Command.NAV_FENCE_POLYGON_VERTEX_INCLUSION, Command.NAV_FENCE_CIRCLE_INCLUSION
    lat, lon = round(lat_deg * 1e7), round(lon_deg * 1e7)
    corners = [(-1000, -1000), (1000, -1000), (1000, 1000), (-1000, 1000)]
    items = [
        MissionItem(i, Frame.GLOBAL_INT, vertex, int(i == 0), 0, 4.0, 0, 0, 0, lat + a, lon + b, 0.0, FENCE)
        for i, (a, b) in enumerate(corners)
    ]
    items.append(MissionItem(4, Frame.GLOBAL_INT, circle, 0, 0, 0.0, 0, 0, 0, 0, 0, 0.0, FENCE))
    return [RawItem(*astuple(item)) for item in items]


async def test_geofence_example_placeholder_circle_is_accepted_and_flight_goes_on(vehicle: Sitl) -> None:
    """``examples/geofence.py`` uploads a polygon plus ``Circle(Point(0, 0), 0, INCLUSION)``, "necessary
    in the geofence data" as the example says. The vehicle refused the whole upload (INVALID_PARAM1);
    PX4 accepts it and drops the circle as a fence that does not contain home. Accepted here, it is
    returned as sent and is no fence: the vehicle still arms, takes off and lands.

    MAVSDK 4.1's Geofence plugin refuses a radius-0 circle itself (INVALID_ARGUMENT, nothing sent), so
    the items go up as 3.x sends them, through MissionRaw; ``tools/run_mavsdk_examples.py`` runs the
    example itself with 3.x."""
    config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(config) as mavsdk:
        await mavsdk.add_any_connection(vehicle.mavsdk_url)
        system = await mavsdk.first_autopilot(timeout_s=20.0)
        assert system is not None
        telemetry, action, raw = TelemetryAsync(system), ActionAsync(system), MissionRawAsync(system)
        await first(telemetry.subscribe_health_all_ok(), bool, 60.0)
        home = await first(telemetry.subscribe_home(), lambda h: True, 10.0)
        items = example_geofence_items(home.latitude_deg, home.longitude_deg)
        await raw.upload_geofence(items)  # raised MissionRawError (INVALID_PARAM1 from the vehicle)
        back = await raw.download_geofence()
        assert [astuple_raw(b) for b in back] == [astuple_raw(i) for i in items]
        # no active fence: a radius-0 inclusion circle at (0, 0) would keep the vehicle on the ground
        await action.set_takeoff_altitude(5.0)
        await action.arm()
        await action.takeoff()
        await first(telemetry.subscribe_position(), lambda p: abs(p.relative_altitude_m - 5.0) < 0.3, 60.0)
        await action.land()
        await first(telemetry.subscribe_armed(), lambda a: not a, 120.0)


def astuple_raw(item: RawItem) -> tuple[float, ...]:
    return tuple(getattr(item, name) for name in MissionItem.__dataclass_fields__)


async def test_mavsdk_4_reads_the_version_right_after_connecting(vehicle: Sitl) -> None:
    """``InfoAsync(system).get_version()`` straight after discovery, three fresh connections: each asks
    for AUTOPILOT_VERSION on connecting and again from the Info plugin, and waits 0.5 s for it."""
    config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    for _ in range(ROUNDS):
        async with Mavsdk(config) as mavsdk:
            await mavsdk.add_any_connection(vehicle.mavsdk_url)
            system = await mavsdk.first_autopilot(timeout_s=20.0)
            assert system is not None
            version = await InfoAsync(system).get_version()
            text = f"{version.flight_sw_major}.{version.flight_sw_minor}.{version.flight_sw_patch}"
            assert f"{text} {version.flight_sw_version_type.name}" == VERSION


def test_mavsdk_3_reads_the_version_like_the_firmware_version_example(
    vehicle: Sitl, mavsdk3_python: Path
) -> None:
    """MAVSDK 3.x (its own venv, its own mavsdk_server) reads the version as ``examples/firmware_version.py``
    does: it got INFORMATION_NOT_RECEIVED_YET in most runs."""
    script = Path(__file__).with_name("mavsdk3_version.py")
    for _ in range(ROUNDS):
        done = subprocess.run(
            [
                str(mavsdk3_python),
                str(script),
                vehicle.mavsdk_url,
                str(free_tcp_port()),
            ],
            capture_output=True,
            text=True,
            check=False,
            timeout=90,
            env=dict(os.environ, PYTHONWARNINGS="ignore::FutureWarning"),
        )
        lines = done.stdout.strip().splitlines()
        assert done.returncode == 0, done.stdout + done.stderr[-3000:]
        assert lines[-1].startswith("mavsdk 3."), lines
        assert lines[-1].endswith(f" version {VERSION}"), lines
