"""The bridge process's I/O: a UDP MAVLink endpoint, an aiomqtt session that reconnects, and a ticker.

aiomqtt 2.x never reconnects by itself, so :func:`mqtt_session` is the documented loop: ``async with
Client`` inside ``while``, with jittered exponential backoff (0.5 s doubling to 10 s, each wait drawn
from [½, 1]× so a fleet of bridges does not reconnect in step) and a fresh subscription every session.
The MAVLink side never waits for the broker: datagrams go into :class:`BridgeCore`, which only appends
to the bounded outbox, and one drain task publishes from it while a session is up. A broker that is
down or slow therefore costs the vehicles nothing (this is a separate process; nothing flows back).

Refusals that retrying cannot fix (bad credentials, a broker certificate the CA does not vouch for)
end the process with a one-line reason instead of retrying for ever.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import random
import socket
import ssl
import time
import uuid
from dataclasses import dataclass
from pathlib import Path

import aiomqtt
import paho.mqtt.client as mqtt

from autopilot.mqtt.core import Address, BridgeCore, CoreConfig
from autopilot.mqtt.outbox import Message
from autopilot.mqtt.urls import BrokerUrl, MavlinkUrl

log = logging.getLogger("mavlink_mqtt")

TICK_S = 0.02
BACKOFF_FIRST_S = 0.5
BACKOFF_MAX_S = 10.0
PUBLISH_TIMEOUT_S = 5.0
IN_FLIGHT = 20  # QoS 1 publishes awaiting PUBACK (Mosquitto's max_inflight_messages default)
_AUTH_CODES = {4, 5, 134, 135}  # MQTT 3.1.1 CONNACK 4/5 and their MQTT 5 reason codes


class FatalBrokerError(RuntimeError):
    """The broker refused us for a reason that a retry cannot fix; the text says which."""


@dataclass(frozen=True, slots=True)
class BrokerTls:
    """TLS files for ``mqtts://`` (None: the system's trust store, no client certificate)."""

    ca_file: Path | None = None
    cert_file: Path | None = None
    key_file: Path | None = None


def backoff_s(attempt: int, rng: random.Random) -> float:
    """Wait before reconnect attempt ``attempt`` (0-based) [s]: full-jitter-lite exponential backoff."""
    ceiling = min(BACKOFF_MAX_S, BACKOFF_FIRST_S * (2.0**attempt))
    return ceiling * rng.uniform(0.5, 1.0)


def tls_context(tls: BrokerTls) -> ssl.SSLContext:
    """A verifying client context (hostname checked) with the given CA and optional client certificate."""
    ctx = ssl.create_default_context(cafile=str(tls.ca_file) if tls.ca_file else None)
    if tls.cert_file is not None:
        ctx.load_cert_chain(str(tls.cert_file), str(tls.key_file) if tls.key_file else None)
    return ctx


class _Udp(asyncio.DatagramProtocol):
    def __init__(self, core_ref: list[BridgeCore], wake: asyncio.Event) -> None:
        self._core_ref = core_ref
        self._wake = wake

    def datagram_received(self, data: bytes, addr: tuple[str, int]) -> None:
        self._core_ref[0].on_datagram(data, (addr[0], addr[1]), time.monotonic())
        self._wake.set()

    def error_received(self, exc: Exception) -> None:
        log.debug("UDP error: %s", exc)  # ICMP port unreachable while a vehicle restarts


class Bridge:
    """One bridge: its core, its MAVLink socket and its broker session."""

    def __init__(
        self,
        mavlink: MavlinkUrl,
        broker: BrokerUrl,
        config: CoreConfig,
        tls: BrokerTls,
        client_id: str | None = None,
        seed: int | None = None,
    ) -> None:
        self.mavlink = mavlink
        self.broker = broker
        self.tls = tls
        self.client_id = client_id or f"mavlink-mqtt-{uuid.uuid4().hex[:12]}"
        self.wake = asyncio.Event()
        self._rng = random.Random(seed)
        self._transport: asyncio.DatagramTransport | None = None
        target: Address | None = (mavlink.host, mavlink.port) if mavlink.mode == "udpout" else None
        self.core = BridgeCore(config, self._send, target)

    def _send(self, data: bytes, addr: Address) -> None:
        if self._transport is not None:
            self._transport.sendto(data, addr)

    async def open(self) -> None:
        """Bind the MAVLink socket (udpin: the URL's address; udpout: an ephemeral port)."""
        loop = asyncio.get_running_loop()
        local = (self.mavlink.host, self.mavlink.port) if self.mavlink.mode == "udpin" else ("0.0.0.0", 0)
        transport, _ = await loop.create_datagram_endpoint(
            lambda: _Udp([self.core], self.wake), local_addr=local
        )
        self._transport = transport
        log.info(
            "MAVLink %s://%s:%d, broker %s",
            self.mavlink.mode,
            self.mavlink.host,
            self.mavlink.port,
            self.broker.redacted(),
        )

    def close(self) -> None:
        """Close the MAVLink socket."""
        if self._transport is not None:
            self._transport.close()
            self._transport = None

    async def run(self, stop: asyncio.Event) -> None:
        """Until ``stop``: tick the core and keep a broker session up. Raises :class:`FatalBrokerError`."""
        await self.open()
        try:
            async with asyncio.TaskGroup() as tg:
                ticker = tg.create_task(self._ticker())
                session = tg.create_task(self._sessions(stop))
                await stop.wait()
                ticker.cancel()
                # let the session say goodbye (bounded: a broker that does not answer is not waited for)
                with contextlib.suppress(TimeoutError):
                    await asyncio.wait_for(asyncio.shield(session), 3.0)
                session.cancel()
        finally:
            self.close()

    async def _ticker(self) -> None:
        while True:
            self.core.tick(time.monotonic(), time.time_ns() // 1_000_000)
            self.wake.set()
            await asyncio.sleep(TICK_S)

    def _client(self) -> aiomqtt.Client:
        b = self.broker
        return aiomqtt.Client(
            b.host,
            b.port,
            username=b.username,
            password=b.password,
            identifier=self.client_id,
            clean_session=True,
            keepalive=10,
            timeout=PUBLISH_TIMEOUT_S,
            will=aiomqtt.Will(self.core.status_topic, self.core.will_payload(), qos=1, retain=True),
            tls_context=tls_context(self.tls) if b.tls else None,
            # one small message at a time: without this Nagle holds each until the broker's delayed ACK
            socket_options=[(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)],
        )

    async def _sessions(self, stop: asyncio.Event) -> None:
        attempt = 0
        first = True
        while not stop.is_set():
            fatal: str | None = None
            try:
                async with self._client() as client:
                    attempt = 0
                    log.info("broker session up (%s)", "first" if first else "reconnected")
                    self.core.on_connected(first, time.time_ns() // 1_000_000)
                    first = False
                    await client.subscribe(list(self.core.subscriptions))
                    try:
                        await self._serve(client, stop)
                    finally:
                        if stop.is_set():
                            await self._goodbye(client)
            except* aiomqtt.MqttError as group:
                self.core.on_disconnected()
                errors = leaves(group)
                fatal = next((f for f in map(_fatal, errors) if f is not None), None)
                if fatal is None:
                    log.warning("broker: %s", "; ".join(str(e) for e in errors))
            if fatal is not None:
                raise FatalBrokerError(fatal)
            if stop.is_set():
                return
            delay = backoff_s(attempt, self._rng)
            attempt += 1
            log.info("reconnecting in %.1f s", delay)
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(stop.wait(), delay)

    async def _serve(self, client: aiomqtt.Client, stop: asyncio.Event) -> None:
        try:
            async with asyncio.TaskGroup() as tg:
                drain = tg.create_task(self._drain(client, tg))
                receive = tg.create_task(self._receive(client))
                await stop.wait()
                receive.cancel()
                drain.cancel()
        finally:
            self.core.outbox.requeue()  # whatever the broker did not confirm goes out next session

    async def _receive(self, client: aiomqtt.Client) -> None:
        async for m in client.messages:
            payload = m.payload if isinstance(m.payload, bytes) else str(m.payload).encode()
            self.core.on_mqtt(
                m.topic.value, payload, bool(m.retain), time.monotonic(), time.time_ns() // 1_000_000
            )
            self.wake.set()

    async def _drain(self, client: aiomqtt.Client, tg: asyncio.TaskGroup) -> None:
        """Publish from the outbox: QoS 0 straight to paho (nothing to confirm), QoS 1 with up to
        ``IN_FLIGHT`` PUBACKs outstanding (tasks start in creation order, so each topic keeps its order)."""
        outbox = self.core.outbox
        paho = client._client
        window = asyncio.Semaphore(IN_FLIGHT)
        burst = 0
        while True:
            msg = outbox.take()
            if msg is None:
                burst = 0
                self.wake.clear()
                await self.wake.wait()
                continue
            if msg.qos == 0:
                info = paho.publish(msg.topic, msg.payload, 0, msg.retain)
                if info.rc != mqtt.MQTT_ERR_SUCCESS:
                    raise aiomqtt.MqttCodeError(info.rc, "Could not publish message")
                outbox.done(msg)
            else:
                await window.acquire()
                tg.create_task(self._confirmed(client, msg, window))
            burst += 1
            if burst % 64 == 0:
                await asyncio.sleep(0)  # a long backlog must not starve the MAVLink socket

    async def _confirmed(self, client: aiomqtt.Client, msg: Message, window: asyncio.Semaphore) -> None:
        try:
            await client.publish(
                msg.topic, msg.payload, qos=msg.qos, retain=msg.retain, timeout=PUBLISH_TIMEOUT_S
            )
            self.core.outbox.done(msg)
        finally:
            window.release()

    async def _goodbye(self, client: aiomqtt.Client) -> None:
        """Clean exit: say ``offline`` ourselves (the will is only sent for an unclean end)."""
        with contextlib.suppress(aiomqtt.MqttError, TimeoutError):
            await client.publish(
                self.core.status_topic, self.core.will_payload(), qos=1, retain=True, timeout=2.0
            )


def leaves(group: BaseExceptionGroup[BaseException]) -> list[BaseException]:
    out: list[BaseException] = []
    for e in group.exceptions:
        out.extend(leaves(e) if isinstance(e, BaseExceptionGroup) else [e])
    return out


def _fatal(e: BaseException) -> str | None:
    """Why ``e`` cannot be cured by reconnecting, or None."""
    if isinstance(e, aiomqtt.MqttCodeError) and _code(e.rc) in _AUTH_CODES:
        return f"the broker refused the credentials: {e}"
    text = str(e)
    if "CERTIFICATE_VERIFY_FAILED" in text or "certificate verify failed" in text:
        return f"TLS: the broker's certificate is not trusted: {text}"
    return None


def _code(rc: object) -> int | None:
    value = getattr(rc, "value", rc)
    return value if isinstance(value, int) else None
