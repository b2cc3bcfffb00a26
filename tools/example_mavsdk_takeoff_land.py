"""Example: fly the SITL vehicle with MAVSDK-Python 4.x (``mavsdk.asyncio``).

Start a vehicle (``sitl run`` prints the autopilot's API link; PX4's default is UDP 14580, and the
autopilot also sends to 127.0.0.1:14540), then:

    python tools/example_mavsdk_takeoff_land.py udpout://127.0.0.1:14580     # or udpin://0.0.0.0:14540

It takes off to 5 m, holds until the altitude is steady, lands and waits for the disarm.
"""

from __future__ import annotations

import asyncio
import sys

from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.telemetry import TelemetryAsync


async def main(url: str) -> None:
    """Connect, take off, land."""
    config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(config) as mavsdk:
        await mavsdk.add_any_connection(url)
        system = await mavsdk.first_autopilot(timeout_s=30.0)
        if system is None:
            raise SystemExit("no autopilot found")
        telemetry, action = TelemetryAsync(system), ActionAsync(system)
        async with asyncio.timeout(60.0):
            async for ok in telemetry.subscribe_health_all_ok():
                if ok:
                    break
        print("health all ok", flush=True)
        await action.set_takeoff_altitude(5.0)
        await action.arm()
        await action.takeoff()
        async with asyncio.timeout(60.0):
            async for position in telemetry.subscribe_position():
                if abs(position.relative_altitude_m - 5.0) < 0.3:
                    print(f"at {position.relative_altitude_m:.2f} m", flush=True)
                    break
        await action.land()
        async with asyncio.timeout(120.0):
            async for armed in telemetry.subscribe_armed():
                if not armed:
                    break
        print("landed and disarmed", flush=True)


if __name__ == "__main__":
    asyncio.run(main(sys.argv[1] if len(sys.argv) > 1 else "udpout://127.0.0.1:14580"))
