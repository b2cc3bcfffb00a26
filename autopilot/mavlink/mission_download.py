"""Plan downloads (vehicle → GCS) of the mission protocol, one per plan type and peer.

``MISSION_REQUEST_LIST(type)`` → ``MISSION_COUNT(n)``, sent again every ``timeout_us`` (at most
``retries`` times) until the first item request; the plan is snapshotted at the request list, so an
upload finishing meanwhile does not tear a download in progress. ``MISSION_REQUEST(_INT)(seq)`` →
``MISSION_ITEM_INT(seq)``, any ``seq < n`` any number of times (QGC keeps several requests out);
``seq ≥ n`` → ``MISSION_ACK INVALID_SEQUENCE``, download over. The GCS's MISSION_ACK ends it, and so
does silence for ``(retries + 1) × timeout_us``. At most ``_MAX_DOWNLOADS`` are kept, the least
recent dropped beyond.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from autopilot.mavlink.mission_items import Peer, item_message
from autopilot.mavlink.service import Address, Outgoing
from autopilot.nav.mission import MissionItem, MissionResult

_MAX_DOWNLOADS = 16


@dataclass(slots=True)
class _Download:
    """A download in progress (one per plan type and peer) with its snapshot of the plan."""

    peer: Peer
    address: Address
    mission_type: int
    items: tuple[MissionItem, ...]
    requested: bool  # the first item request arrived: MISSION_COUNT is no longer sent again
    deadline_us: int
    retries_left: int


class Downloads:
    """The downloads in progress.

    Args:
        mav: the encoder (``codec.mav``).
        timeout_us: wait for the first item request before MISSION_COUNT goes again [µs].
        retries: resends of MISSION_COUNT.
    """

    __slots__ = ("_downloads", "_mav", "_retries", "_timeout_us")

    def __init__(self, mav: Any, timeout_us: int, retries: int) -> None:
        self._mav = mav
        self._timeout_us = timeout_us
        self._retries = retries
        self._downloads: dict[tuple[int, Peer], _Download] = {}

    def _count(self, download: _Download) -> Outgoing:
        sysid, compid = download.peer
        msg = self._mav.mission_count_encode(sysid, compid, len(download.items), download.mission_type)
        return Outgoing(msg, download.address)

    def start(
        self, mission_type: int, peer: Peer, sender: Address, items: tuple[MissionItem, ...], now_us: int
    ) -> Outgoing:
        """MISSION_REQUEST_LIST: a download of ``items`` begins (again); its MISSION_COUNT."""
        key = (mission_type, peer)
        self._downloads.pop(key, None)  # a repeated request restarts (and becomes the most recent)
        download = _Download(
            peer=peer,
            address=sender,
            mission_type=mission_type,
            items=items,
            requested=False,
            deadline_us=now_us + self._timeout_us,
            retries_left=self._retries,
        )
        self._downloads[key] = download
        while len(self._downloads) > _MAX_DOWNLOADS:
            del self._downloads[next(iter(self._downloads))]
        return self._count(download)

    def end(self, mission_type: int, peer: Peer) -> bool:
        """The peer's download of ``mission_type`` is over (its MISSION_ACK, or it moved on); True if
        there was one."""
        return self._downloads.pop((mission_type, peer), None) is not None

    def request(
        self, mission_type: int, peer: Peer, sender: Address, seq: int, now_us: int
    ) -> list[Outgoing]:
        """MISSION_REQUEST(_INT)(seq): the item, or INVALID_SEQUENCE; nothing without a download (as
        PX4: some OSDs send stray requests)."""
        key = (mission_type, peer)
        download = self._downloads.get(key)
        if download is None:
            return []
        download.address = sender
        download.requested = True
        download.deadline_us = now_us + (self._retries + 1) * self._timeout_us
        if seq >= len(download.items):
            del self._downloads[key]
            ack = self._mav.mission_ack_encode(
                peer[0], peer[1], int(MissionResult.INVALID_SEQUENCE), mission_type
            )
            return [Outgoing(ack, sender)]
        return [Outgoing(item_message(self._mav, download.items[seq], peer), sender)]

    def poll(self, now_us: int) -> list[Outgoing]:
        """MISSION_COUNT again where no request came; silent downloads forgotten."""
        out: list[Outgoing] = []
        for key, download in list(self._downloads.items()):
            if now_us < download.deadline_us:
                continue
            if not download.requested and download.retries_left > 0:
                download.retries_left -= 1
                download.deadline_us = now_us + self._timeout_us
                out.append(self._count(download))
            else:
                del self._downloads[key]
        return out
