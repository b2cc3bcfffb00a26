"""The Mosquitto fixture really enforces what the bridge tests rely on.

The bridge tests will assert things like "a guest never sees telemetry" or "queued commands survive a broker
restart"; those assertions only mean something if the broker under them authenticates, applies the ACLs,
verifies TLS and persists sessions. These tests pin that down with a plain MQTT client (aiomqtt), so a
failure here points at the fixture or the broker, not at the bridge.

Every wait is a condition under asyncio.timeout. "Nothing arrives" is shown by ordering, not by waiting:
Mosquitto delivers one publisher's messages to a subscriber in order, and acknowledges a QoS 1 publish only
after routing it, so once a later marker arrives every earlier message that was going to arrive has.
"""

from __future__ import annotations

import asyncio
import ssl
import subprocess
from collections.abc import Callable
from pathlib import Path

import aiomqtt
import pytest
from paho.mqtt.reasoncodes import ReasonCode

from tests.mqtt import broker as broker_module
from tests.mqtt.broker import (
    ACL,
    BRIDGE_USER,
    GUEST_USER,
    OPERATOR_USER,
    USERS,
    Mosquitto,
    MosquittoNotInstalledError,
    find_executable,
    mqtt_connect_code,
)

TIMEOUT = 10.0  # seconds for any one condition; each test takes well under a second when it passes


def client(
    broker: Mosquitto,
    user: str | None,
    *,
    password: str | None = None,
    identifier: str | None = None,
    clean_session: bool = True,
    tls: bool = False,
    hostname: str | None = None,
    ca_file: Path | None = None,
    client_cert: bool = False,
) -> aiomqtt.Client:
    """An aiomqtt client for `user` (None: anonymous), with the user's own password unless one is given."""
    tls_params = None
    if tls:
        tls_params = aiomqtt.TLSParameters(
            ca_certs=str(ca_file or broker.ca_file),
            certfile=str(broker.client_cert) if client_cert else None,
            keyfile=str(broker.client_key) if client_cert else None,
        )
    return aiomqtt.Client(
        hostname or broker.host,
        broker.tls_port if tls else broker.port,
        username=user,
        password=password if password is not None or user is None else broker.password(user),
        identifier=identifier,
        clean_session=clean_session,
        tls_params=tls_params,
        timeout=TIMEOUT,
    )


async def receive_until(
    subscriber: aiomqtt.Client, done: Callable[[aiomqtt.Message], bool]
) -> list[aiomqtt.Message]:
    """Collect messages until one satisfies `done` (included), failing after TIMEOUT."""
    received: list[aiomqtt.Message] = []
    async with asyncio.timeout(TIMEOUT):
        async for message in subscriber.messages:
            received.append(message)
            if done(message):
                break
    return received


def payloads(messages: list[aiomqtt.Message]) -> list[tuple[str, bytes]]:
    out = []
    for message in messages:
        assert isinstance(message.payload, bytes)
        out.append((message.topic.value, message.payload))
    return out


def code_value(code: int | ReasonCode | None) -> int | None:
    """The number of an MQTT return or reason code, however paho reports it (paho 2: ReasonCode)."""
    return code.value if isinstance(code, ReasonCode) else code


def is_marker(message: aiomqtt.Message) -> bool:
    return message.payload == b"marker"


def test_users_and_passwords_are_exposed(mosquitto: Mosquitto) -> None:
    assert set(USERS) == {BRIDGE_USER, OPERATOR_USER, GUEST_USER} == set(ACL)
    assert mosquitto.passwords == {user: mosquitto.password(user) for user in USERS}
    assert len(set(mosquitto.passwords.values())) == len(USERS)
    assert mosquitto.port != mosquitto.tls_port
    assert mosquitto.url == f"mqtt://127.0.0.1:{mosquitto.port}"
    assert mosquitto.tls_url == f"mqtts://127.0.0.1:{mosquitto.tls_port}"
    for path in (mosquitto.ca_file, mosquitto.other_ca_file, mosquitto.client_cert, mosquitto.client_key):
        assert path.is_file()
    assert "mosquitto version 2." in mosquitto.log_text()


async def test_right_password_connects_and_qos1_message_arrives(mosquitto: Mosquitto) -> None:
    async with client(mosquitto, OPERATOR_USER) as operator, client(mosquitto, BRIDGE_USER) as bridge:
        await operator.subscribe("mavlink/#", qos=1)
        await bridge.publish("mavlink/1/status", b"armed", qos=1)
        [message] = await receive_until(operator, lambda _: True)
    assert (message.topic.value, message.payload, message.qos) == ("mavlink/1/status", b"armed", 1)


@pytest.mark.parametrize(
    ("user", "password"),
    [(BRIDGE_USER, "wrong password"), ("nobody", "whatever"), (None, None)],
    ids=["wrong-password", "unknown-user", "anonymous"],
)
async def test_bad_credentials_are_refused(
    mosquitto: Mosquitto, user: str | None, password: str | None
) -> None:
    with pytest.raises(aiomqtt.MqttCodeError) as refused:
        async with client(mosquitto, user, password=password):
            pass
    # Mosquitto 2.0 answers CONNACK 5 (not authorised) to all three; paho 2 reports the 3.1.1 code as the
    # MQTT 5 reason code it maps to (0x87 "Not authorized"). 4 / 0x86 is "bad user name or password".
    assert code_value(refused.value.rc) in (4, 5, 0x86, 0x87), refused.value


async def test_acl_denied_subscription_receives_nothing(mosquitto: Mosquitto) -> None:
    async with client(mosquitto, GUEST_USER) as guest, client(mosquitto, BRIDGE_USER) as bridge:
        # Mosquitto 2.0 grants a subscription the ACL denies (SUBACK QoS 1, not 0x80) and then filters each
        # message by the read ACL: a client cannot tell from the SUBACK that it will receive nothing.
        assert [code_value(code) for code in await guest.subscribe("mavlink/1/telemetry/#", qos=1)] == [1]
        await guest.subscribe("mavlink/1/status", qos=1)
        await bridge.publish("mavlink/1/telemetry/attitude", b"t1", qos=1)
        await bridge.publish("mavlink/1/status", b"s1", qos=1)
        await bridge.publish("mavlink/1/telemetry/position", b"t2", qos=1)
        await bridge.publish("mavlink/1/status", b"marker", qos=1)
        received = await receive_until(guest, is_marker)
    assert payloads(received) == [("mavlink/1/status", b"s1"), ("mavlink/1/status", b"marker")]


async def test_acl_denied_publish_is_dropped(mosquitto: Mosquitto) -> None:
    async with (
        client(mosquitto, BRIDGE_USER) as bridge,
        client(mosquitto, OPERATOR_USER) as operator,
        client(mosquitto, GUEST_USER) as guest,
    ):
        await bridge.subscribe("mavlink/#", qos=1)
        # MQTT 3.1.1 has no way to refuse a publish: Mosquitto acknowledges it and drops it.
        await guest.publish("mavlink/1/command/arm", b"from guest", qos=1)
        await operator.publish("mavlink/1/telemetry/attitude", b"operator forging telemetry", qos=1)
        await operator.publish("mavlink/1/command/arm", b"from operator", qos=1)
        await operator.publish("mavlink/1/mavlink/to_vehicle", b"marker", qos=1)
        received = await receive_until(bridge, is_marker)
    assert payloads(received) == [
        ("mavlink/1/command/arm", b"from operator"),
        ("mavlink/1/mavlink/to_vehicle", b"marker"),
    ]


@pytest.mark.parametrize("hostname", ["127.0.0.1", "localhost"])
async def test_tls_works_with_the_test_ca(mosquitto: Mosquitto, hostname: str) -> None:
    async with (
        client(mosquitto, OPERATOR_USER, tls=True, hostname=hostname) as operator,
        client(mosquitto, BRIDGE_USER, tls=True, hostname=hostname, client_cert=True) as bridge,
    ):
        await operator.subscribe("mavlink/#", qos=1)
        await bridge.publish("mavlink/1/status", b"over tls", qos=1)
        [message] = await receive_until(operator, lambda _: True)
    assert message.payload == b"over tls"


async def test_tls_fails_with_another_ca(mosquitto: Mosquitto) -> None:
    with pytest.raises(aiomqtt.MqttError, match="CERTIFICATE_VERIFY_FAILED"):
        async with client(mosquitto, BRIDGE_USER, tls=True, ca_file=mosquitto.other_ca_file):
            pass
    # the same with the standard library alone, to show it is the certificate chain that is rejected
    context = ssl.create_default_context(cafile=str(mosquitto.other_ca_file))
    with pytest.raises(ssl.SSLCertVerificationError):
        await asyncio.wait_for(
            asyncio.open_connection(mosquitto.host, mosquitto.tls_port, ssl=context), TIMEOUT
        )


def test_client_certificate_is_signed_by_the_test_ca(mosquitto: Mosquitto) -> None:
    openssl = find_executable("openssl")
    assert openssl is not None
    for ca_file, verdict in ((mosquitto.ca_file, 0), (mosquitto.other_ca_file, 2)):
        result = subprocess.run(
            [openssl, "verify", "-CAfile", str(ca_file), str(mosquitto.client_cert)],
            capture_output=True,
            check=False,
        )
        assert result.returncode == verdict, result
    ssl.create_default_context().load_cert_chain(mosquitto.client_cert, mosquitto.client_key)


async def test_persistent_session_and_queued_messages_survive_restart(mosquitto: Mosquitto) -> None:
    def subscriber() -> aiomqtt.Client:
        return client(mosquitto, OPERATOR_USER, identifier="persistent-operator", clean_session=False)

    async with subscriber() as operator:
        await operator.subscribe("mavlink/1/command/#", qos=1)
    # the subscriber is gone; its session (subscription and queue) stays on the broker
    async with client(mosquitto, BRIDGE_USER) as bridge:
        await bridge.publish("mavlink/1/command/takeoff", b"before stop", qos=1)
    pid = mosquitto.pid
    mosquitto.restart()  # SIGTERM: Mosquitto writes its database, then comes back on the same ports
    assert mosquitto.pid not in (None, pid)
    assert "Saving in-memory database" in mosquitto.log_text()
    async with client(mosquitto, BRIDGE_USER) as bridge:
        await bridge.publish("mavlink/1/command/land", b"after restart", qos=1)
    async with subscriber() as operator:
        received = await receive_until(operator, lambda message: message.payload == b"after restart")
    assert payloads(received) == [
        ("mavlink/1/command/takeoff", b"before stop"),
        ("mavlink/1/command/land", b"after restart"),
    ]
    assert all(message.qos == 1 for message in received)


async def test_kill_then_start_comes_back_on_the_same_ports(mosquitto: Mosquitto) -> None:
    port, tls_port = mosquitto.port, mosquitto.tls_port
    mosquitto.kill()
    assert not mosquitto.running
    with pytest.raises(aiomqtt.MqttError):
        async with client(mosquitto, BRIDGE_USER):
            pass
    mosquitto.start()
    assert (mosquitto.port, mosquitto.tls_port) == (port, tls_port)
    async with client(mosquitto, BRIDGE_USER), client(mosquitto, BRIDGE_USER, tls=True):
        pass


def test_password_file_written_without_mosquitto_passwd(tmp_path: Path) -> None:
    broker = Mosquitto(tmp_path / "broker", use_mosquitto_passwd=False)
    try:
        broker.start()  # start() itself waits for the bridge user to be accepted
        assert mqtt_connect_code(broker.host, broker.port, GUEST_USER, broker.password(GUEST_USER)) == 0
        assert mqtt_connect_code(broker.host, broker.port, GUEST_USER, "wrong") != 0
    finally:
        broker.stop()


def test_missing_broker_fails_with_the_install_command(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    real = broker_module.find_executable
    monkeypatch.setattr(
        broker_module, "find_executable", lambda name: None if name == "mosquitto" else real(name)
    )
    with pytest.raises(
        MosquittoNotInstalledError, match=r"mosquitto not found.*tools/bootstrap_mosquitto\.sh"
    ):
        Mosquitto(tmp_path / "broker")
