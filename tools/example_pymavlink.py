"""Example: command the SITL vehicle with plain pymavlink, as a script or another GCS would.

    python tools/example_pymavlink.py udpout:127.0.0.1:18570

Sets ``MIS_TAKEOFF_ALT``, arms, takes off (MAV_CMD_NAV_TAKEOFF with NaN = "use MIS_TAKEOFF_ALT"),
waits for the altitude, lands (MAV_CMD_NAV_LAND) and waits until the vehicle disarms itself.
(``mavutil`` is fine in a script like this; the flight code itself uses the sans-I/O codec.)
"""

from __future__ import annotations

import math
import sys
import time

from pymavlink import mavutil


def command(conn: mavutil.mavfile, cmd: int, *params: float) -> int:
    """COMMAND_LONG and its final COMMAND_ACK result (3 tries of 1 s; IN_PROGRESS waits up to 60 s)."""
    p = [*params, *([math.nan] * (7 - len(params)))]
    for _ in range(3):
        conn.mav.command_long_send(conn.target_system, conn.target_component, cmd, 0, *p)
        ack = conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=1.0)
        deadline = time.monotonic() + 60.0
        while (
            ack is not None
            and ack.result == mavutil.mavlink.MAV_RESULT_IN_PROGRESS
            and time.monotonic() < deadline
        ):
            ack = conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=12.0)  # a long action
        if ack is not None and ack.command == cmd:
            return int(ack.result)
    raise SystemExit(f"no COMMAND_ACK for command {cmd}")


def main(url: str) -> None:
    """Set a parameter, arm, take off, land."""
    conn = mavutil.mavlink_connection(url, source_system=255, source_component=190)
    deadline = time.monotonic() + 30.0
    while conn.target_system == 0 and time.monotonic() < deadline:
        conn.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        conn.wait_heartbeat(timeout=1.0)
    if conn.target_system == 0:
        raise SystemExit("no heartbeat from the vehicle")
    print(f"heartbeat from system {conn.target_system}", flush=True)
    conn.mav.param_set_send(
        conn.target_system, 1, b"MIS_TAKEOFF_ALT", 4.0, mavutil.mavlink.MAV_PARAM_TYPE_REAL32
    )
    echo = conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=3.0)
    print(f"{echo.param_id} = {echo.param_value:g}", flush=True)
    # wait until the estimate is good enough to arm (SYS_STATUS PREARM_CHECK health bit)
    deadline = time.monotonic() + 60.0
    while time.monotonic() < deadline:
        status = conn.recv_match(type="SYS_STATUS", blocking=True, timeout=2.0)
        if (
            status is not None
            and status.onboard_control_sensors_health & mavutil.mavlink.MAV_SYS_STATUS_PREARM_CHECK
        ):
            break
    result = command(conn, mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
    print(f"arm: result {result}", flush=True)
    result = command(conn, mavutil.mavlink.MAV_CMD_NAV_TAKEOFF)
    print(f"takeoff: result {result}", flush=True)
    deadline = time.monotonic() + 60.0
    while time.monotonic() < deadline:
        pos = conn.recv_match(type="GLOBAL_POSITION_INT", blocking=True, timeout=2.0)
        if pos is not None and pos.relative_alt > 3700:
            print(f"altitude {pos.relative_alt / 1000:.2f} m", flush=True)
            break
    result = command(conn, mavutil.mavlink.MAV_CMD_NAV_LAND)
    print(f"land: result {result}", flush=True)
    deadline = time.monotonic() + 120.0
    while time.monotonic() < deadline:
        hb = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=2.0)
        if (
            hb is not None
            and hb.get_srcComponent() == 1
            and not hb.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        ):
            print("disarmed", flush=True)
            return
    raise SystemExit("vehicle did not disarm")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "udpout:127.0.0.1:18570")
