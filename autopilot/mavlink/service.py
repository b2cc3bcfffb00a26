"""The shape shared by the MAVLink services (parameters, mission, commands, telemetry).

A service is sans-I/O: it is handed one decoded message at a time with the sender's address and the
current time of the injected clock, and returns the messages to send. It never touches a socket, a
clock or the event loop; the link layer (``autopilot/mavlink/link.py``) moves the bytes. Timers
(retransmissions, timeouts, periodic streams) are driven by :meth:`Service.poll` with the time.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

from autopilot.mavlink.codec import MAVLinkMessage

Address = tuple[str, int]
"""A UDP peer (host, port)."""


@dataclass(frozen=True, slots=True)
class Outgoing:
    """A message to send.

    Attributes:
        msg: the pymavlink message (built with ``codec.mav.<name>_encode``).
        to: the peer to send it to, or None for every peer of the link it answers on.
    """

    msg: MAVLinkMessage
    to: Address | None = None


class Service(Protocol):
    """What a MAVLink service offers the link layer."""

    def handle(self, msg: MAVLinkMessage, sender: Address, now_us: int) -> list[Outgoing]:
        """React to one received message (ignore what is not yours: return [])."""
        ...

    def poll(self, now_us: int) -> list[Outgoing]:
        """Timers: retransmissions, timeouts. Called at least every 20 ms."""
        ...
