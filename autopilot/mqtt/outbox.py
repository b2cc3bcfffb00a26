"""Everything waiting to be published, bounded, with counters: the bridge's only buffer.

Telemetry waits in one bounded queue per topic: when it is full the oldest message goes and is counted
against its stream, so after an outage a consumer gets the newest ``capacity`` messages of each topic
with consecutive ``seq`` and the counters say exactly how many came before them. Command acks are
never dropped (each answers an operator's request; their number is bounded by the commands received).
Retained state topics (statuses, the manifest) keep only their newest value: an older one is
superseded, not lost.

Several messages may be in flight at once (QoS 1 waits a round trip for its PUBACK; waiting for each in
turn would cap a loaded bridge at a few hundred messages a second). :meth:`Outbox.take` hands one out,
:meth:`Outbox.done` retires it, and when a session breaks :meth:`Outbox.requeue` puts everything
unconfirmed back in front, in order. A message that may have reached the broker is never dropped
afterwards (it is "pinned"), so the drop counters stay exact: they count the messages no consumer will
ever see, and the duplicates a requeue may cause are visible as repeated ``seq``.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field


@dataclass(frozen=True, slots=True)
class Message:
    """One MQTT publish.

    Attributes:
        topic: full topic.
        payload: bytes to publish.
        qos: 0 or 1.
        retain: the broker keeps it for late subscribers.
        stream: the counter it is charged to when dropped (``ack``, ``retained`` or a telemetry stream).
    """

    topic: str
    payload: bytes
    qos: int
    retain: bool = False
    stream: str = "retained"


@dataclass(slots=True)
class OutboxCounters:
    """What the outbox did since start (published in ``P/bridge/status``)."""

    enqueued: int = 0
    published: int = 0
    superseded: int = 0
    dropped: dict[str, int] = field(default_factory=dict)


class Outbox:
    """Bounded per-topic queues, drained in the order: acks, state, then telemetry round-robin."""

    def __init__(self, capacity: int) -> None:
        """``capacity``: telemetry messages kept per topic while they cannot be published (≥ 1)."""
        if capacity < 1:
            raise ValueError(f"buffer capacity must be at least 1, got {capacity}")
        self.capacity = capacity
        self.counters = OutboxCounters()
        self._acks: deque[Message] = deque()
        self._state: dict[str, Message] = {}
        self._topics: dict[str, deque[Message]] = {}
        self._ready: deque[str] = deque()  # telemetry topics with messages, round-robin order
        self._inflight: dict[int, Message] = {}  # id → message, in the order handed out
        self._pinned: set[int] = set()  # ids of requeued telemetry (may have reached the broker)

    def __len__(self) -> int:
        queued = len(self._acks) + len(self._state) + sum(len(q) for q in self._topics.values())
        return queued + len(self._inflight)

    @property
    def in_flight(self) -> int:
        """Messages handed out and not yet confirmed."""
        return len(self._inflight)

    def put_ack(self, msg: Message) -> None:
        """Queue a command ack (never dropped)."""
        self.counters.enqueued += 1
        self._acks.append(msg)

    def put_state(self, msg: Message) -> None:
        """Queue a retained state message, replacing an unpublished older one of the same topic."""
        self.counters.enqueued += 1
        if msg.topic in self._state:
            self.counters.superseded += 1
            del self._state[msg.topic]  # re-insert at the end: states go out in the order they changed
        self._state[msg.topic] = msg

    def put(self, msg: Message) -> None:
        """Queue a telemetry message; a full topic queue drops its oldest unpinned one, counted on its
        stream (if all are pinned, the queue grows past capacity rather than lose count)."""
        self.counters.enqueued += 1
        q = self._topics.get(msg.topic)
        if q is None:
            q = self._topics[msg.topic] = deque()
        if not q:
            self._ready.append(msg.topic)
        elif len(q) >= self.capacity:
            k = 0
            while k < len(q) and id(q[k]) in self._pinned:
                k += 1
            if k < len(q):
                dropped = q[k]
                del q[k]
                self.counters.dropped[dropped.stream] = self.counters.dropped.get(dropped.stream, 0) + 1
        q.append(msg)

    def take(self) -> Message | None:
        """The next message to publish, now in flight until :meth:`done` or :meth:`requeue`."""
        msg: Message | None = None
        if self._acks:
            msg = self._acks.popleft()
        elif self._state:
            topic = next(iter(self._state))
            msg = self._state.pop(topic)
        elif self._ready:
            topic = self._ready.popleft()
            q = self._topics[topic]
            msg = q.popleft()
            if q:
                self._ready.append(topic)  # round-robin: a busy topic cannot starve the others
            self._pinned.discard(id(msg))
        if msg is not None:
            self._inflight[id(msg)] = msg
        return msg

    def done(self, msg: Message) -> None:
        """``msg`` (from :meth:`take`) was published."""
        if self._inflight.pop(id(msg), None) is not None:
            self.counters.published += 1

    def requeue(self) -> None:
        """The session broke: every unconfirmed message goes back in front of its queue, in order."""
        for msg in reversed(list(self._inflight.values())):
            if msg.stream == "ack":
                self._acks.appendleft(msg)
            elif msg.stream == "retained":
                if msg.topic in self._state:
                    self.counters.superseded += 1  # a newer state was queued meanwhile
                else:
                    self._state = {msg.topic: msg, **self._state}
            else:
                q = self._topics.setdefault(msg.topic, deque())
                if not q:
                    self._ready.appendleft(msg.topic)
                q.appendleft(msg)
                self._pinned.add(id(msg))
        self._inflight.clear()
