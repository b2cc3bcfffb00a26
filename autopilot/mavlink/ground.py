"""The ground interface: the vehicle's MAVLink links and the services behind them.

Links (PX4 SITL defaults, ``frames-and-wiring.md`` §3): the ground-station link binds 18570+N and
sends to 127.0.0.1:14550 (QGroundControl, MAVProxy); the API link binds 14580+N and sends to
127.0.0.1:14540+N (MAVSDK); ``--out`` adds links to more endpoints. Each link has its own codec,
streams and tlog. Messages go to the services in turn (vehicle, parameters, mission); replies go out on
the link the request came in on. Link timing (retransmissions, stream rates, command de-duplication)
runs on the wall clock, because ground software times out in wall time even when the simulation runs
faster or slower than real time.
"""

from __future__ import annotations

import asyncio
import logging
import time
from collections.abc import Callable, Sequence

from autopilot.mavlink.codec import MavlinkCodec, MAVLinkMessage
from autopilot.mavlink.link import LinkConfig, MavlinkUdpLink
from autopilot.mavlink.service import Address, Outgoing, Service
from autopilot.mavlink.signing import Signing
from autopilot.mavlink.vehicle import VehicleService

log = logging.getLogger("autopilot.ground")

POLL_PERIOD_S = 0.005


def wall_us() -> int:
    """Monotonic wall-clock time [µs] for link timing."""
    return time.monotonic_ns() // 1000


class GroundInterface:
    """All MAVLink links of one vehicle and the services they share."""

    def __init__(
        self,
        links: Sequence[LinkConfig],
        *,
        system_id: int,
        vehicle_service: Callable[[MavlinkCodec], VehicleService],
        shared_services: Sequence[Service] = (),
        signing: Signing | None = None,
    ) -> None:
        self.system_id = system_id
        self._links: list[MavlinkUdpLink] = []
        self._vehicle: dict[str, VehicleService] = {}
        self._shared = list(shared_services)
        self._route: dict[Address, MavlinkUdpLink] = {}
        self._last_poll_us = 0
        self.signing = signing if signing is not None else Signing()
        for cfg in links:
            codec = MavlinkCodec(system_id, 1)
            self.signing.attach(codec.mav)  # every ground link under the one key
            link = MavlinkUdpLink(cfg, codec, self._on_message)
            self._links.append(link)
            service = vehicle_service(codec)
            service.signing, service.link_secure = self.signing, cfg.secure
            self._vehicle[cfg.name] = service

    @property
    def links(self) -> tuple[MavlinkUdpLink, ...]:
        """The open links."""
        return tuple(self._links)

    def vehicle_service(self, name: str) -> VehicleService:
        """The vehicle service of link ``name``."""
        return self._vehicle[name]

    @property
    def vehicle_services(self) -> tuple[VehicleService, ...]:
        """The vehicle service of every link."""
        return tuple(self._vehicle.values())

    def mute(self, muted: bool) -> None:
        """Stop (or resume) everything going out on every link (an injected MAVLink-signal failure)."""
        for link in self._links:
            link.muted = muted

    async def open(self) -> None:
        """Bind every link."""
        for link in self._links:
            await link.open()

    def close(self) -> None:
        """Close every link (and its tlog)."""
        for link in self._links:
            link.close()

    def _on_message(self, msg: MAVLinkMessage, addr: Address, link: MavlinkUdpLink) -> None:
        if msg.get_srcSystem() == self.system_id and msg.get_srcComponent() == 1:
            return  # our own echo (two links pointed at each other)
        self._route[addr] = link
        now = wall_us()
        out: list[Outgoing] = []
        for service in (self._vehicle[link.config.name], *self._shared):
            try:
                out.extend(service.handle(msg, addr, now))
            except Exception:  # hostile input must not kill the link; the bug is logged with its traceback
                log.exception("%s failed on %s from %s", type(service).__name__, msg.get_type(), addr)
        self._send(out, link)

    def _send(self, out: Sequence[Outgoing], link: MavlinkUdpLink | None) -> None:
        for item in out:
            if item.to is not None:
                target_link = self._route.get(item.to, link)
                if target_link is not None:
                    target_link.send(item.msg, item.to)
            elif link is not None:
                link.send(item.msg)
            else:
                for each in self._links:
                    each.send(item.msg)

    def broadcast(self, msg: MAVLinkMessage) -> None:
        """Send ``msg`` on every link."""
        for link in self._links:
            link.send(msg)

    def statustext(self, text: str, severity: int) -> None:
        """A STATUSTEXT to every link."""
        any_service = next(iter(self._vehicle.values()), None)
        if any_service is not None:
            self.broadcast(any_service.statustext(text, severity).msg)

    def poll(self) -> None:
        """Run every service's timers once (and keep the signing timestamp with the wall clock)."""
        now = wall_us()
        if self.signing.active:
            self.signing.refresh()
        for link in self._links:
            self._send(self._vehicle[link.config.name].poll(now), link)
        for service in self._shared:
            self._send(service.poll(now), None)

    def poll_if_due(self) -> None:
        """Poll when :data:`POLL_PERIOD_S` has passed since the last poll.

        The control loop calls this right after each tick, so telemetry work fills the gap between
        ticks instead of landing on a tick's start; :meth:`run` covers the time the loop is not running.
        """
        now = wall_us()
        if now - self._last_poll_us < POLL_PERIOD_S * 1e6:
            return
        self._last_poll_us = now
        try:
            self.poll()
        except Exception:  # a bug in one service must not take the vehicle down; it is logged
            log.exception("ground interface poll failed")

    async def run(self, stop: asyncio.Event) -> None:
        """Poll until ``stop`` is set whenever the control loop has not done so recently."""
        while not stop.is_set():
            if wall_us() - self._last_poll_us > 4 * POLL_PERIOD_S * 1e6:
                self.poll_if_due()  # the control loop is not running (no simulator yet, or lost)
            # a plain sleep: wait_for(stop.wait()) would create and cancel a task 100 times a second,
            # and a stop is noticed within the period anyway
            await asyncio.sleep(2 * POLL_PERIOD_S)
