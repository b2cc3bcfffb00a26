"""The ``mavlink-mqtt`` process against a real Mosquitto: credentials, TLS, the retained status.

No vehicles here (tests/mqtt/test_bridge_fleet.py flies them): the bridge's own status is enough to see
whether it got in, and its exit status and message whether it was refused.
"""

from __future__ import annotations

import socket

import pytest

from sitl.supervisor import Child
from tests.mqtt.broker import Mosquitto
from tests.mqtt.operator import operator
from tests.sitl.procs import spawn


def free_udp_port() -> int:
    """A UDP port on 127.0.0.1 nobody holds right now."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


def start_bridge(broker_url: str, password: str | None, *args: str, udp_port: int | None = None) -> Child:
    """``mavlink-mqtt`` listening on 127.0.0.1 (an ephemeral UDP port unless given), password from the env."""
    port = udp_port or free_udp_port()
    env = {"MAVLINK_MQTT_PASSWORD": password} if password is not None else {}
    return spawn(
        ["-m", "autopilot.mqtt.cli", "--mavlink", f"udpin://127.0.0.1:{port}", "--broker", broker_url, *args],
        "mavlink-mqtt",
        env=env,
    )


async def test_right_password_goes_online_and_a_wrong_one_is_refused_with_a_reason(
    mosquitto: Mosquitto,
) -> None:
    good = start_bridge(f"mqtt://bridge@127.0.0.1:{mosquitto.port}", mosquitto.password("bridge"))
    try:
        async with operator(mosquitto, ["mavlink/bridge/status"]) as op:
            status = await op.wait_for(lambda: op.latest("bridge/status"), 20.0, "the bridge's status")
            assert status["status"] == "online" and status["connected"] is True
            assert op.retained["mavlink/bridge/status"] or len(op.history["mavlink/bridge/status"]) > 0
    finally:
        good.kill()
    bad = start_bridge(f"mqtt://bridge@127.0.0.1:{mosquitto.port}", "not-the-password")
    try:
        assert bad.exit_code(20.0) == 3
        assert "refused the credentials" in bad.text(), bad.text()[-2000:]
    finally:
        bad.kill()


async def test_tls_works_with_the_test_ca_and_fails_with_another(mosquitto: Mosquitto) -> None:
    url = f"mqtts://bridge@127.0.0.1:{mosquitto.tls_port}"
    good = start_bridge(
        url, mosquitto.password("bridge"), "--ca-file", str(mosquitto.ca_file), "--prefix", "other/tls"
    )
    try:
        async with operator(mosquitto, ["other/tls/bridge/status"], user="bridge") as op:
            op.prefix = "other/tls"
            status = await op.wait_for(
                lambda: op.latest("bridge/status"), 20.0, "the bridge's status over TLS"
            )
            assert status["status"] == "online"
    finally:
        good.kill()
    bad = start_bridge(url, mosquitto.password("bridge"), "--ca-file", str(mosquitto.other_ca_file))
    try:
        assert bad.exit_code(20.0) == 3
        assert "certificate is not trusted" in bad.text(), bad.text()[-2000:]
    finally:
        bad.kill()


@pytest.mark.parametrize(
    ("args", "password", "message"),
    [
        (["--broker", "mqtt://bridge@127.0.0.1:1"], None, "no password: put it in $MAVLINK_MQTT_PASSWORD"),
        (["--broker", "ftp://h:1"], None, "expected mqtt://"),
        (["--rate", "position=fast"], None, "is not a number"),
        (["--rate", "wind=5"], None, "STREAM one of"),
        (["--prefix", "a/#"], None, "without wildcards"),
        (["--broker", "mqtt://h:1", "--ca-file", "/nonexistent"], None, "no such file"),
    ],
)
def test_bad_options_exit_2_with_a_reason(args: list[str], password: str | None, message: str) -> None:
    child = spawn(["-m", "autopilot.mqtt.cli", "--mavlink", "udpin://127.0.0.1:14550", *args], "mavlink-mqtt")
    try:
        assert child.exit_code(20.0) == 2
        assert message in child.text(), child.text()
    finally:
        child.kill()
