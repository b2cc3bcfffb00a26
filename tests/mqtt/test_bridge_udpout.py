"""``mavlink-mqtt --mavlink udpout://…``: one vehicle's API port, the way MAVSDK connects to it.

The bridge sends first (its HEARTBEAT) from an ephemeral port; the autopilot's API link answers the
address it heard from. Telemetry at QoS 0 (``--qos 0``) still carries ``seq``, and a command comes back.
"""

from __future__ import annotations

import signal
from pathlib import Path

import pytest

from sitl.supervisor import Child
from tests.mqtt.broker import Mosquitto
from tests.mqtt.operator import operator
from tests.sitl.procs import PYTHON, REPO, spawn

pytestmark = pytest.mark.sitl

INSTANCE = 20  # system id 21, API link 14600


async def test_udpout_to_one_vehicle_at_qos_0(mosquitto: Mosquitto, tmp_path: Path) -> None:
    cmd = [
        PYTHON,
        "-m",
        "sitl.cli",
        "run",
        "--speed-factor",
        "1",
        "--instance",
        str(INSTANCE),
        "--log-dir",
        str(tmp_path / "run"),
    ]
    run = Child("sitl run", cmd, cwd=REPO, new_session=True)
    env = {"MAVLINK_MQTT_PASSWORD": mosquitto.password("bridge")}
    bridge = spawn(
        [
            "-m",
            "autopilot.mqtt.cli",
            "--mavlink",
            f"udpout://127.0.0.1:{14580 + INSTANCE}",
            "--broker",
            f"mqtt://bridge@127.0.0.1:{mosquitto.port}",
            "--qos",
            "0",
        ],
        "mavlink-mqtt",
        env=env,
    )
    sysid = INSTANCE + 1
    try:
        async with operator(mosquitto, ["mavlink/#"]) as op:
            await op.wait_for(
                lambda: len(op.seqs(f"{sysid}/telemetry/attitude")) >= 10, 90.0, "attitude at QoS 0"
            )
            seqs = op.seqs(f"{sysid}/telemetry/attitude")
            assert seqs == list(range(seqs[0], seqs[0] + len(seqs)))
            manifest = op.latest("manifest")
            assert manifest is not None and manifest["telemetry_qos"] == 0
            assert [v["sysid"] for v in manifest["vehicles"]] == [sysid]
            ack = await op.command(sysid, "set_mode", mode="AUTO.LOITER")
            assert ack["result"] == "ACCEPTED", ack
            ack = await op.command(sysid, "set_mode", mode="ACRO")
            assert ack["result"] in ("DENIED", "UNSUPPORTED"), ack  # a mode this vehicle does not fly
            ack = await op.command(sysid, "set_mode", mode="ALTCTL")
            assert ack["result"] == "TEMPORARILY_REJECTED", ack  # flown, but only with stick input
    finally:
        bridge.kill()
        run.signal_group(signal.SIGINT)
        run.exit_code(60.0)
        run.kill()
