"""Everything waiting to be published, bounded, with counters: the bridge's only buffer.

Telemetry waits in one bounded queue per topic: when it is full the oldest message goes and is counted
against its stream, so after an outage a consumer gets the newest ``capacity`` messages of each topic
with consecutive ``seq`` and the counters say exactly how many came before them. Command acks are
never dropped (each answers an operator's request; their number is bounded by the commands received).
Retained state topics (statuses, the manifest) keep only their newest value: an older one is
superseded, not lost. A message leaves the outbox only once the client says it was published, so a
connection that breaks mid-publish loses nothing (at worst the broker sees it twice, which ``seq``
lets consumers drop).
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
        stream: the counter it is charged to when dropped (``ack``, ``state`` or a telemetry stream).
    """

    topic: str
    payload: bytes
    qos: int
    retain: bool = False
    stream: str = "state"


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
        self._inflight: Message | None = None  # handed out by peek(), being published

    def __len__(self) -> int:
        return len(self._acks) + len(self._state) + sum(len(q) for q in self._topics.values())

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
        """Queue a telemetry message; a full topic queue drops its oldest, counted on ``msg.stream``."""
        self.counters.enqueued += 1
        q = self._topics.get(msg.topic)
        if q is None:
            q = self._topics[msg.topic] = deque()
        if not q:
            self._ready.append(msg.topic)
        elif len(q) >= self.capacity:
            # never the one being published: whether it got through is not known yet, and the count
            # must say exactly which messages a consumer will never see
            if q[0] is self._inflight and len(q) > 1:
                dropped = q[1]
                del q[1]
            elif q[0] is self._inflight:
                dropped = None
            else:
                dropped = q.popleft()
            if dropped is None:
                q.append(msg)
                return
            self.counters.dropped[dropped.stream] = self.counters.dropped.get(dropped.stream, 0) + 1
        q.append(msg)

    def peek(self) -> Message | None:
        """The next message to publish (left in place until :meth:`done`)."""
        msg: Message | None = None
        if self._acks:
            msg = self._acks[0]
        elif self._state:
            msg = next(iter(self._state.values()))
        elif self._ready:
            msg = self._topics[self._ready[0]][0]
        self._inflight = msg
        return msg

    def done(self, msg: Message) -> None:
        """``msg`` (from :meth:`peek`) was published: remove it."""
        self.counters.published += 1
        self._inflight = None
        if self._acks and self._acks[0] is msg:
            self._acks.popleft()
            return
        if self._state.get(msg.topic) is msg:
            del self._state[msg.topic]
            return
        q = self._topics.get(msg.topic)
        if q and q[0] is msg:
            q.popleft()
            self._ready.popleft()
            if q:
                self._ready.append(msg.topic)  # round-robin: a busy topic cannot starve the others
            return
        # superseded or dropped while it was being published: nothing left to remove
