"""Plan uploads (GCS → vehicle) of the mission protocol, one per plan type at a time.

Sources as in :mod:`autopilot.mavlink.mission_service` ("the guide": the MAVLink mission protocol
guide). The rules:

* ``MISSION_COUNT(n, type)`` → ``MISSION_REQUEST_INT(0)``. ``n > max_items`` → ``MISSION_ACK NO_SPACE``;
  ``n == 0`` clears the plan (guide: "same effect as clearing") → ``ACCEPTED``; an unknown
  ``mission_type`` → ``INVALID``.
* Each ``MISSION_ITEM_INT(seq)`` is checked at once (:func:`~autopilot.nav.mission.validate_item`); a
  bad one ends the upload with its ``MISSION_ACK`` code (``INVALID_PARAM5_X``, ``UNSUPPORTED_FRAME`` …)
  and a STATUSTEXT naming item and reason. The next item is requested; after the last the whole plan
  is checked again (:func:`~autopilot.nav.mission.validate_plan`: fence polygon structure) and stored
  **atomically** by ``MissionStore.replace``, then answered ``ACCEPTED``. Any failure, timeout or cancel
  leaves the stored plan untouched (guide: "A new mission should be fully uploaded and accepted before
  the old mission is replaced").
* Out of order: an item *ahead* of the expected one means the expected one was lost, so it is
  re-requested at once (guide: "the expected item should be re-requested … the out-of-sequence item is
  dropped"); a *repeat* of an item already stored is dropped silently (the request for the expected
  one is already out and its timer runs — re-requesting on every duplicate would make each duplicate
  breed another). A ``seq ≥ count`` can never become valid → ``MISSION_ACK INVALID_SEQUENCE`` (the
  malformed-input dictionary, ``safety-and-security.md`` A6).
* No item within ``timeout_us`` → the request is sent again, at most ``retries`` times; then the
  upload is abandoned with ``MISSION_ACK OPERATION_CANCELLED`` (guide, "Canceling Operations") and a
  STATUSTEXT. With the defaults (0.5 s, 5 retries — MAVSDK's own values) that is 3 s after the last
  item, inside the 5 s of A6.
* ``MISSION_ITEM`` (39, float x/y) is accepted like PX4 does and the guide requires ("Protocol
  implementations must also support MISSION_ITEM and MISSION_REQUEST in the same way"): global-frame
  x/y in degrees become degE7 (rounded; float32 degrees resolve ~1 m), other x/y are rounded to int;
  the item is then stored as the INT item it equals. A GCS that answers our ``MISSION_REQUEST_INT`` with
  ``MISSION_ACK UNSUPPORTED`` is asked with ``MISSION_REQUEST`` instead (and back), as PX4 does; each
  switch uses up one retry.
* A ``MISSION_ACK`` from the uploading GCS (cancel, error) ends the upload, plan untouched. PX4 ignores
  a cancel during upload; the guide says both sides return to idle, and so do we.
* If our final ``ACCEPTED`` is lost the GCS sends the last item again; the same peer then gets
  ``ACCEPTED`` again (as PX4), any other stray item gets ``MISSION_ACK ERROR`` ("no transfer").
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from pymavlink.dialects.v20 import common as mavlink2

from autopilot.mavlink.codec import MAVLinkMessage
from autopilot.mavlink.mission_download import Downloads
from autopilot.mavlink.mission_items import Peer, item_from_msg
from autopilot.mavlink.service import Address, Outgoing
from autopilot.nav.mission import (
    PLAN_TYPES,
    MissionItem,
    MissionResult,
    MissionStore,
    MissionType,
    PlanRejectedError,
    Rejection,
    validate_item,
)

_PLAN_NAMES: dict[int, str] = {
    MissionType.MISSION: "Mission",
    MissionType.FENCE: "Fence",
    MissionType.RALLY: "Rally",
}


@dataclass(slots=True)
class _Upload:
    """An upload in progress (one per plan type)."""

    peer: Peer
    address: Address
    mission_type: int
    count: int
    items: list[MissionItem]
    use_int: bool  # request with MISSION_REQUEST_INT (else MISSION_REQUEST)
    deadline_us: int  # when the outstanding request is sent again
    retries_left: int


PlanChanged = Callable[[int, int], list[Outgoing]]
"""Called with (plan type, now [µs]) after a plan was replaced or cleared; returns what to send."""
StatusText = Callable[..., list[Outgoing]]
"""(now [µs], text, severity) → the rate-limited STATUSTEXT to send (maybe none)."""


class Uploads:
    """The uploads in progress and the last finished one of each plan type.

    Args:
        store: where a complete plan goes.
        mav: the encoder (``codec.mav``).
        downloads: the downloads (a peer that starts uploading has stopped reading).
        max_items: largest plan accepted.
        timeout_us: wait for an item before the request goes again [µs].
        retries: resends before an upload is abandoned.
        plan_changed: bookkeeping after a plan was replaced or cleared.
        statustext: the service's STATUSTEXT.
    """

    __slots__ = ("_active", "_changed", "_completed", "_downloads", "_mav", "_max_items", "_retries",
                 "_store", "_text", "_timeout_us")  # fmt: skip

    def __init__(
        self,
        store: MissionStore,
        mav: Any,
        downloads: Downloads,
        *,
        max_items: int,
        timeout_us: int,
        retries: int,
        plan_changed: PlanChanged,
        statustext: StatusText,
    ) -> None:
        self._store = store
        self._mav = mav
        self._downloads = downloads
        self._max_items = max_items
        self._timeout_us = timeout_us
        self._retries = retries
        self._changed = plan_changed
        self._text = statustext
        self._active: dict[int, _Upload] = {}
        # plan type → (peer, count, store generation) of the last finished upload, to re-ACK its last item
        self._completed: dict[int, tuple[Peer, int, int]] = {}

    def in_progress(self, mission_type: int) -> bool:
        """A GCS is uploading a ``mission_type`` plan."""
        return mission_type in self._active

    def held_by_other(self, mission_types: tuple[int, ...], peer: Peer) -> bool:
        """Another peer is uploading one of ``mission_types``."""
        return any(t in self._active and self._active[t].peer != peer for t in mission_types)

    def drop(self, mission_type: int, peer: Peer | None = None) -> None:
        """Forget the upload of ``mission_type`` (only ``peer``'s, if given); with no peer given the
        last finished upload is forgotten too (the plan was cleared)."""
        upload = self._active.get(mission_type)
        if upload is not None and (peer is None or upload.peer == peer):
            del self._active[mission_type]
        if peer is None:
            self._completed.pop(mission_type, None)

    def _ack(self, peer: Peer, address: Address, result: MissionResult, mission_type: int) -> Outgoing:
        return Outgoing(self._mav.mission_ack_encode(peer[0], peer[1], int(result), mission_type), address)

    def _request(self, upload: _Upload) -> Outgoing:
        sysid, compid = upload.peer
        seq = len(upload.items)
        mav = self._mav
        if upload.use_int:
            msg = mav.mission_request_int_encode(sysid, compid, seq, upload.mission_type)
        else:
            msg = mav.mission_request_encode(sysid, compid, seq, upload.mission_type)
        return Outgoing(msg, upload.address)

    def _reject(self, upload: _Upload, seq: int | None, rejection: Rejection, now_us: int) -> list[Outgoing]:
        """End ``upload`` with ``rejection`` (the stored plan stays as it was)."""
        self._active.pop(upload.mission_type, None)
        where = _PLAN_NAMES[upload.mission_type] + (f" item {seq}" if seq is not None else "")
        out = [self._ack(upload.peer, upload.address, rejection.result, upload.mission_type)]
        return out + self._text(now_us, f"{where}: {rejection.detail}", mavlink2.MAV_SEVERITY_ERROR)

    def count(self, msg: MAVLinkMessage, peer: Peer, sender: Address, now_us: int) -> list[Outgoing]:
        mission_type = int(msg.mission_type)
        count = int(msg.count)
        if mission_type not in PLAN_TYPES:
            return [self._ack(peer, sender, MissionResult.INVALID, mission_type)]
        busy = self._active.get(mission_type)
        if busy is not None and busy.peer != peer:
            return [self._ack(peer, sender, MissionResult.DENIED, mission_type)]
        self._active.pop(mission_type, None)  # the same peer starts again
        self._downloads.end(mission_type, peer)  # the peer has moved on from reading
        if count > self._max_items:
            text = f"{_PLAN_NAMES[mission_type]} of {count} items: at most {self._max_items}"
            return [
                self._ack(peer, sender, MissionResult.NO_SPACE, mission_type),
                *self._text(now_us, text),
            ]
        if count == 0:
            self._store.clear(mission_type)
            self._completed.pop(mission_type, None)
            changed = self._changed(mission_type, now_us)
            return [self._ack(peer, sender, MissionResult.ACCEPTED, mission_type), *changed]
        upload = _Upload(
            peer=peer,
            address=sender,
            mission_type=mission_type,
            count=count,
            items=[],
            use_int=True,
            deadline_us=now_us + self._timeout_us,
            retries_left=self._retries,
        )
        self._active[mission_type] = upload
        return [self._request(upload)]

    def item(self, msg: MAVLinkMessage, peer: Peer, sender: Address, now_us: int) -> list[Outgoing]:
        mission_type = int(msg.mission_type)
        seq = int(msg.seq)
        upload = self._active.get(mission_type)
        if upload is None or upload.peer != peer:
            done = self._completed.get(mission_type)
            if mission_type in PLAN_TYPES and done == (peer, seq + 1, self._store.generation(mission_type)):
                # the last item again: our ACCEPTED was lost on the way
                return [self._ack(peer, sender, MissionResult.ACCEPTED, mission_type)]
            return [self._ack(peer, sender, MissionResult.ERROR, mission_type)]
        upload.address = sender
        if seq >= upload.count:
            beyond = Rejection(MissionResult.INVALID_SEQUENCE, f"seq beyond count {upload.count}")
            return self._reject(upload, seq, beyond, now_us)
        expected = len(upload.items)
        if seq < expected:
            return []  # a repeat of a stored item; the request for `expected` is already out
        if seq > expected:
            upload.deadline_us = now_us + self._timeout_us
            return [self._request(upload)]  # `expected` was lost: ask for it again now
        item = item_from_msg(msg)
        if isinstance(item, Rejection):
            return self._reject(upload, seq, item, now_us)
        rejection = validate_item(item)
        if rejection is not None:
            return self._reject(upload, seq, rejection, now_us)
        upload.items.append(item)
        upload.retries_left = self._retries
        upload.deadline_us = now_us + self._timeout_us
        if len(upload.items) < upload.count:
            return [self._request(upload)]
        # complete: the store checks the plan as a whole (fence structure …) and swaps it in atomically
        try:
            self._store.replace(mission_type, upload.items)
        except PlanRejectedError as refused:
            return self._reject(upload, None, refused.rejection, now_us)
        del self._active[mission_type]
        self._completed[mission_type] = (peer, upload.count, self._store.generation(mission_type))
        changed = self._changed(mission_type, now_us)
        return [self._ack(peer, sender, MissionResult.ACCEPTED, mission_type), *changed]

    def ack(self, msg: MAVLinkMessage, peer: Peer, sender: Address, now_us: int) -> list[Outgoing]:
        """The uploading GCS's MISSION_ACK: UNSUPPORTED switches the request kind, anything else ends
        the upload (plan untouched)."""
        mission_type = int(msg.mission_type)
        upload = self._active.get(mission_type)
        if upload is None or upload.peer != peer:
            return []
        if int(msg.type) == MissionResult.UNSUPPORTED and upload.retries_left > 0:
            # the GCS cannot answer this kind of request: switch between MISSION_REQUEST(_INT)
            upload.retries_left -= 1
            upload.use_int = not upload.use_int
            upload.address = sender
            upload.deadline_us = now_us + self._timeout_us
            return [self._request(upload)]
        del self._active[mission_type]  # cancelled or failed on the GCS side: old plan kept
        return []

    def poll(self, now_us: int) -> list[Outgoing]:
        """Requests sent again where no item came; dead uploads abandoned (OPERATION_CANCELLED)."""
        out: list[Outgoing] = []
        for mission_type, upload in list(self._active.items()):
            if now_us < upload.deadline_us:
                continue
            if upload.retries_left > 0:
                upload.retries_left -= 1
                upload.deadline_us = now_us + self._timeout_us
                out.append(self._request(upload))
            else:
                del self._active[mission_type]
                out.append(
                    self._ack(upload.peer, upload.address, MissionResult.OPERATION_CANCELLED, mission_type)
                )
                out += self._text(now_us, f"{_PLAN_NAMES[mission_type]} upload timed out")
        return out
