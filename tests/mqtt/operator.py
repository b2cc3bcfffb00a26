"""An operator's MQTT client for the bridge tests: subscribes, remembers what arrived, sends commands.

Every wait is for a condition on what has arrived, with a timeout (an asyncio.Condition notified on each
message), never a fixed sleep.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import socket
import time
import uuid
from collections import defaultdict
from collections.abc import AsyncIterator, Callable
from typing import Any

import aiomqtt

from tests.mqtt.broker import Mosquitto

Json = dict[str, Any]


class Operator:
    """The messages seen on ``topics``: per-topic history (JSON payloads) and command acks by id."""

    def __init__(self, client: aiomqtt.Client, prefix: str = "mavlink") -> None:
        self.client = client
        self.prefix = prefix
        self.history: dict[str, list[Json]] = defaultdict(list)
        self.retained: dict[str, bool] = {}
        self.arrivals: dict[str, list[float]] = defaultdict(list)  # CLOCK_MONOTONIC at receipt [ms]
        self.acks: dict[str, Json] = {}
        self._changed = asyncio.Condition()

    def latest(self, topic: str) -> Json | None:
        """The newest payload on ``topic`` (relative to the prefix), or None."""
        h = self.history.get(f"{self.prefix}/{topic}")
        return h[-1] if h else None

    def seqs(self, topic: str) -> list[int]:
        """The ``seq`` of every payload received on ``topic`` (relative), in arrival order."""
        return [int(p["seq"]) for p in self.history.get(f"{self.prefix}/{topic}", [])]

    async def receive(self) -> None:
        """Run until cancelled: store every message and wake the waiters."""
        async for m in self.client.messages:
            await self.store(m)

    async def drain(self) -> None:
        """Store what the client has taken from the broker (and acknowledged) but not handed out yet."""
        while len(self.client.messages):
            await self.store(await anext(self.client.messages))

    async def store(self, m: aiomqtt.Message) -> None:
        """Keep one message and wake the waiters."""
        try:
            payload = json.loads(m.payload if isinstance(m.payload, bytes) else str(m.payload))
        except ValueError:
            payload = {"raw": m.payload}
        topic = m.topic.value
        self.arrivals[topic].append(time.clock_gettime(time.CLOCK_MONOTONIC) * 1000.0)
        self.retained[topic] = bool(m.retain)
        self.history[topic].append(payload)
        if topic.endswith("/command_ack") and isinstance(payload, dict) and payload.get("id"):
            self.acks[str(payload["id"])] = payload
        async with self._changed:
            self._changed.notify_all()

    async def wait_for(self, predicate: Callable[[], Any], timeout_s: float, what: str) -> Any:
        """Wait until ``predicate()`` is truthy; returns its value; fails naming ``what`` on timeout."""
        try:
            async with asyncio.timeout(timeout_s), self._changed:
                while not (value := predicate()):
                    await self._changed.wait()
                return value
        except TimeoutError:
            raise AssertionError(f"timed out after {timeout_s} s waiting for {what}") from None

    async def command(self, sysid: int, name: str, timeout_s: float = 30.0, **args: Any) -> Json:
        """Send a command (fresh id, ``ts_ms`` now) and wait for its ack."""
        rid = f"{name}-{sysid}-{uuid.uuid4().hex[:8]}"
        body = {"id": rid, "ts_ms": time.time_ns() // 1_000_000, **args}
        await self.client.publish(f"{self.prefix}/{sysid}/command/{name}", json.dumps(body), qos=1)
        ack: Json = await self.wait_for(
            lambda: self.acks.get(rid), timeout_s, f"the ack of {name} to {sysid}"
        )
        return ack

    async def until_accepted(self, sysid: int, name: str, timeout_s: float, **args: Any) -> Json:
        """Repeat ``name`` (each time a new request) until ACCEPTED, e.g. arming while sensors settle."""
        deadline = time.monotonic() + timeout_s
        while True:
            ack = await self.command(sysid, name, **args)
            if ack["result"] == "ACCEPTED" or time.monotonic() > deadline:
                return ack
            await self._next_state(sysid)

    async def _next_state(self, sysid: int) -> None:
        """Wait for the vehicle's next state or health message (paces retries on the vehicle's clock)."""
        n = len(self.history.get(f"{self.prefix}/{sysid}/telemetry/state", []))
        await self.wait_for(
            lambda: len(self.history.get(f"{self.prefix}/{sysid}/telemetry/state", [])) > n, 10.0, "a state"
        )


@contextlib.asynccontextmanager
async def operator(
    broker: Mosquitto,
    topics: list[str],
    user: str = "operator",
    port: int | None = None,
    identifier: str | None = None,
    clean_session: bool = True,
) -> AsyncIterator[Operator]:
    """A connected :class:`Operator` subscribed (QoS 1) to ``topics``, receiving in the background."""
    name, password = broker.credentials(user)
    client = aiomqtt.Client(
        broker.host,
        port or broker.port,
        username=name,
        password=password,
        identifier=identifier,
        clean_session=clean_session,
        socket_options=[(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)],
    )
    async with client:
        op = Operator(client)
        for t in topics:
            await client.subscribe(t, qos=1)
        task = asyncio.create_task(op.receive())
        try:
            yield op
        finally:
            task.cancel()
            with contextlib.suppress(asyncio.CancelledError, aiomqtt.MqttError):
                await task
            with contextlib.suppress(aiomqtt.MqttError):
                await op.drain()  # a QoS 1 message already acknowledged must not vanish with the session
