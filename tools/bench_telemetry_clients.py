"""The ground clients of ``tools/bench_telemetry.py``, each run as ``bench_telemetry.py --…-client PORT``.

Both are this checkout's code whichever tree is measured (``--against``): only the plant and the
autopilot come from the tree under test.
"""

from __future__ import annotations

import asyncio
import json
import sys
import threading
import time
from typing import Any


async def mavsdk_client(api_port: int) -> int:
    """Connect to the API link, consume position and attitude streams, answer count requests on stdin.

    Each request line (a tag: ``start``, ``end``) is answered with ``counts <tag> {json}``: the
    monotonic time and the messages received so far per stream; EOF ends the client.
    """
    # imported here: only the client process loads MAVSDK's native library, never the bench
    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk  # noqa: PLC0415
    from mavsdk.asyncio.plugins.telemetry import TelemetryAsync  # noqa: PLC0415

    counts = {"position": 0, "attitude_euler": 0, "attitude_quaternion": 0}
    config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(config) as m:
        await m.add_any_connection(f"udpout://127.0.0.1:{api_port}")
        system = await m.first_autopilot(timeout_s=20)
        if system is None:
            print("mavsdk-client: no autopilot within 20 s", file=sys.stderr, flush=True)
            return 1
        telemetry = TelemetryAsync(system)

        async def consume(name: str, stream: Any) -> None:
            async for _ in stream:
                counts[name] += 1

        tasks = [
            asyncio.create_task(consume("position", telemetry.subscribe_position())),
            asyncio.create_task(consume("attitude_euler", telemetry.subscribe_attitude_euler())),
            asyncio.create_task(consume("attitude_quaternion", telemetry.subscribe_attitude_quaternion())),
        ]
        print("mavsdk-client connected", flush=True)
        loop = asyncio.get_running_loop()
        reader = asyncio.StreamReader()
        await loop.connect_read_pipe(lambda: asyncio.StreamReaderProtocol(reader), sys.stdin)
        while request := await reader.readline():  # one reply per request line
            tag = request.decode(errors="replace").strip()
            print(f"counts {tag} " + json.dumps({"t": time.monotonic(), **counts}), flush=True)
        for task in tasks:
            task.cancel()
        await asyncio.gather(*tasks, return_exceptions=True)
    return 0


def gcs_client(gcs_port: int) -> int:
    """The MAVProxy stand-in: pymavlink udpout client, 1 Hz GCS heartbeat, reads everything."""
    from pymavlink import mavutil  # noqa: PLC0415 - only the stand-in client process needs it

    conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{gcs_port}", source_system=255)
    done = threading.Event()

    def wait_eof() -> None:
        sys.stdin.read()
        done.set()

    threading.Thread(target=wait_eof, daemon=True).start()
    detected, next_hb = False, 0.0
    while not done.is_set():
        now = time.monotonic()
        if now >= next_hb:
            conn.mav.heartbeat_send(
                mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0
            )
            next_hb = now + 1.0
        msg = conn.recv_match(blocking=True, timeout=0.2)
        if msg is not None and not detected and msg.get_type() == "HEARTBEAT":
            print(f"Detected vehicle {msg.get_srcSystem()}:{msg.get_srcComponent()}", flush=True)
            detected = True
    return 0
