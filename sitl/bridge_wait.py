"""The plant's lockstep wait: what it knows of the controller's link, and the resend timer.

In lockstep the plant waits for the controller's answer to each step's sensors (``sitl.bridge``).
A datagram lost either way would stall both: :class:`Resender` sends the step's sensors again every
``resend_s`` of wall time and gives up after ``actuator_timeout_s`` (the controller is gone).
"""

from __future__ import annotations

import asyncio
import time
from dataclasses import dataclass
from typing import Protocol

from autopilot.messages import ActuatorOutputs
from sitl.plant_config import PlantConfig


class Resending(Protocol):
    """What the resend timer needs of the plant."""

    config: PlantConfig

    def resend_sensors(self) -> None:
        """The last sensor datagram again."""


@dataclass(slots=True)
class Link:
    """The controller's side of the link as the plant knows it, and the step it waits for."""

    transport: asyncio.DatagramTransport | None = None
    peer: tuple[str, int] | None = None
    last_actuator: ActuatorOutputs | None = None
    last_actuator_wall_s: float = 0.0
    answered: asyncio.Future[None] | None = None
    waiting_for_us: int = -1


def expire(fut: asyncio.Future[None]) -> None:
    """End a lockstep wait that timed out."""
    if not fut.done():
        fut.set_exception(TimeoutError())


class Resender:
    """The one timer of a lockstep wait: it sends the step's sensor datagram again every
    ``resend_s`` until the answer comes, and gives up (TimeoutError) after ``timeout_s``."""

    __slots__ = ("_deadline_s", "_handle", "_server")

    def __init__(self, server: Resending) -> None:
        self._server = server
        self._handle: asyncio.TimerHandle | None = None
        self._deadline_s = 0.0

    def arm(self, answered: asyncio.Future[None]) -> None:
        cfg = self._server.config
        self._deadline_s = time.monotonic() + cfg.actuator_timeout_s
        self._handle = asyncio.get_running_loop().call_later(cfg.resend_s, self._fire, answered)

    def _fire(self, answered: asyncio.Future[None]) -> None:
        if answered.done():
            return
        server, left_s = self._server, self._deadline_s - time.monotonic()
        if left_s <= 0.0:
            expire(answered)
            return
        server.resend_sensors()
        delay_s = min(server.config.resend_s, left_s)
        self._handle = asyncio.get_running_loop().call_later(delay_s, self._fire, answered)

    def cancel(self) -> None:
        if self._handle is not None:
            self._handle.cancel()
