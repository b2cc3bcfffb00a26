"""MAVLink over UDP: one socket per link, the codec on each side, and a telemetry log.

A link binds a local port, sends **from that socket**, and sends every outgoing message to each address
it has heard from plus its configured outputs (PX4 SITL: the GCS link binds 18570+N and sends to
127.0.0.1:14550; the API link binds 14580+N and sends to 127.0.0.1:14540+N). MAVSDK and QGC in
``udpin`` mode are reached through the configured output; ``udpout`` clients through the address they
sent from.

Each link has its own codec (its own sequence numbers, as PX4 has one per channel) and can log
every frame in both directions to a ``.tlog``: an 8-byte big-endian timestamp (µs since the Unix
epoch) before each raw frame, the format pymavlink's ``mavlogdump.py`` and MAVExplorer read.
"""

from __future__ import annotations

import asyncio
import logging
import struct
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO

from autopilot.mavlink.codec import MavlinkCodec, MAVLinkMessage
from autopilot.mavlink.ratelimit import TokenBucket
from autopilot.mavlink.service import Address

log = logging.getLogger("autopilot.link")

_MAX_PEERS = 16
_TLOG_STAMP = struct.Struct(">Q")

MessageHandler = Callable[[MAVLinkMessage, Address, "MavlinkUdpLink"], None]


class TlogWriter:
    """Append-only ``.tlog`` file (timestamped raw frames)."""

    __slots__ = ("_file", "path")

    def __init__(self, path: Path) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        self.path = path
        self._file: BinaryIO | None = path.open("ab")

    def write(self, frame: bytes) -> None:
        """Log one frame with the current wall-clock time."""
        if self._file is not None:
            self._file.write(_TLOG_STAMP.pack(time.time_ns() // 1000) + frame)

    def close(self) -> None:
        """Flush and close."""
        if self._file is not None:
            self._file.close()
            self._file = None


class LinkBindError(OSError):
    """A link's UDP address could not be bound; the message is one line naming the link and address."""


@dataclass(frozen=True, slots=True)
class LinkConfig:
    """Where a link listens and sends.

    Attributes:
        name: label for logs ("gcs", "api", "out1", ...).
        bind: local address to bind (port 0: any free port).
        outputs: addresses that always get our messages.
        tlog: file for the link's traffic, or None.
        secure: the operator trusts this link with the first signing key (SETUP_SIGNING).
    """

    name: str
    bind: Address
    outputs: tuple[Address, ...] = ()
    tlog: Path | None = None
    secure: bool = False


_SETUP_SIGNING = 256  # SETUP_SIGNING's message id
_STATUSTEXT = 253
STATUSTEXT_PER_S = 10  # sustained STATUSTEXT rate per link
STATUSTEXT_BURST = 100  # and the burst above it (a ground station's quick series of refused requests)


class _Protocol(asyncio.DatagramProtocol):
    def __init__(self, link: MavlinkUdpLink) -> None:
        self._link = link

    def datagram_received(self, data: bytes, addr: tuple[str, int]) -> None:
        self._link.on_datagram(data, (addr[0], addr[1]))

    def error_received(self, exc: Exception) -> None:
        # ICMP port unreachable for an output nobody listens on: normal for SITL, not an error
        log.debug("%s", exc)


class MavlinkUdpLink:
    """One UDP MAVLink link (see the module docstring)."""

    def __init__(self, config: LinkConfig, codec: MavlinkCodec, on_message: MessageHandler) -> None:
        self.config = config
        self.codec = codec
        self._on_message = on_message
        self._transport: asyncio.DatagramTransport | None = None
        self._peers: dict[Address, float] = {}
        self._tlog = TlogWriter(config.tlog) if config.tlog is not None else None
        self.local_address: Address | None = None
        self.messages_sent = 0
        self.muted = False  # injected MAVLink-signal failure: nothing goes out
        self.statustexts_dropped = 0
        # so that a flood of refused commands cannot turn into a flood of texts
        self._texts = TokenBucket(STATUSTEXT_PER_S, STATUSTEXT_BURST)

    @property
    def peers(self) -> tuple[Address, ...]:
        """Addresses heard from, oldest first."""
        return tuple(self._peers)

    async def open(self) -> None:
        """Bind the socket.

        Raises:
            LinkBindError: the address is taken (another vehicle of the same instance) or not ours.
        """
        loop = asyncio.get_running_loop()
        try:
            transport, _ = await loop.create_datagram_endpoint(
                lambda: _Protocol(self), local_addr=self.config.bind
            )
        except OSError as exc:
            host, port = self.config.bind
            cause = exc.__cause__ if isinstance(exc.__cause__, OSError) else exc
            raise LinkBindError(
                f"{self.config.name} link cannot bind UDP {host}:{port}: {cause.strerror or cause} "
                "(another vehicle on it? see --instance, --gcs-port, --api-port)"
            ) from exc
        self._transport = transport
        host, port = transport.get_extra_info("sockname")[:2]
        self.local_address = (str(host), int(port))
        outs = ", ".join(f"{h}:{p}" for h, p in self.config.outputs) or "none"
        log.info("%s link on %s:%d, outputs %s", self.config.name, host, port, outs)

    def close(self) -> None:
        """Close the socket and the log."""
        if self._transport is not None:
            self._transport.close()
            self._transport = None
        if self._tlog is not None:
            self._tlog.close()

    def on_datagram(self, data: bytes, addr: Address) -> None:
        """Decode, remember the sender, log, and hand each message on (another system's HEARTBEAT,
        which nothing acts on, is remembered and logged, not decoded: ``codec.foreign_heartbeat``)."""
        foreign = self.codec.foreign_heartbeat(data)
        msgs = [] if foreign else self.codec.decode_datagram(data)
        if not msgs and not foreign:
            return
        if addr not in self._peers and len(self._peers) >= _MAX_PEERS:
            self._peers.pop(next(iter(self._peers)))
        self._peers[addr] = time.monotonic()
        if self._tlog is not None and not any(m.get_msgId() == _SETUP_SIGNING for m in msgs):
            self._tlog.write(data)  # a signing key never reaches a log
        for msg in msgs:
            self._on_message(msg, addr, self)

    def send(self, msg: MAVLinkMessage, to: Address | None = None) -> None:
        """Send to one peer, or (``to`` None) to every peer heard from and every output."""
        transport = self._transport
        if transport is None or self.muted:
            return
        if msg.get_msgId() == _STATUSTEXT and not self._texts.allow(time.monotonic()):
            self.statustexts_dropped += 1
            return
        frame = self.codec.encode(msg)
        if self._tlog is not None:
            self._tlog.write(frame)
        self.messages_sent += 1
        if to is not None:
            transport.sendto(frame, to)
            return
        targets = list(self._peers)
        targets.extend(out for out in self.config.outputs if out not in self._peers)
        for target in targets:
            transport.sendto(frame, target)
