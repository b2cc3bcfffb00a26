"""Runs in the MAVSDK 3.x venv (``tools/bootstrap_mavsdk3.sh``), not in the project's: reads the version
the way MAVSDK-Python's ``examples/firmware_version.py`` does and prints one line.

Usage: ``python mavsdk3_version.py SYSTEM_ADDRESS GRPC_PORT`` (e.g. ``udpout://127.0.0.1:14580 50100``).
Prints ``mavsdk 3.x.y version MAJOR.MINOR.PATCH TYPE`` and exits 0, or ``mavsdk 3.x.y error …``, exit 1.
"""

from __future__ import annotations

import asyncio
import importlib.metadata
import sys

from mavsdk import System
from mavsdk.info import InfoError


async def main(address: str, grpc_port: int) -> int:
    library = f"mavsdk {importlib.metadata.version('mavsdk')}"
    drone = System(port=grpc_port)
    await drone.connect(system_address=address)
    async with asyncio.timeout(30.0):
        async for state in drone.core.connection_state():
            if state.is_connected:
                break
    try:
        version = await drone.info.get_version()  # right after connecting, as the example does
    except InfoError as exc:
        print(f"{library} error {exc}", flush=True)
        return 1
    v = version
    print(
        f"{library} version {v.flight_sw_major}.{v.flight_sw_minor}.{v.flight_sw_patch} "
        f"{v.flight_sw_version_type}",
        flush=True,
    )
    return 0


if __name__ == "__main__":
    sys.exit(asyncio.run(main(sys.argv[1], int(sys.argv[2]))))
