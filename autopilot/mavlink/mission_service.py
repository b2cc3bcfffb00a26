"""MAVLink mission protocol (mission, geofence, rally) over a :class:`~autopilot.nav.mission.MissionStore`.

Sans-I/O (:class:`autopilot.mavlink.service.Service`): decoded messages in, messages to send out, time
passed in as ``now_us``; retransmissions and timeouts run in :meth:`MissionService.poll`.

Sources: the MAVLink mission protocol guide (``mavlink/mavlink-devguide`` ``en/services/mission.md``,
"the guide" below), what MAVSDK 4.1.0 does (``mavsdk-vehicle-interface.md`` §7, §12, and MAVSDK
``mavlink_mission_transfer_client.cpp``) and PX4 ``src/modules/mavlink/mavlink_mission.cpp``.

Upload (GCS → vehicle):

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
* Items are stored verbatim, frame as sent (``current``, ``autocontinue`` and NaN params included), so
  a download returns the same field values.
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

Download (vehicle → GCS):

* ``MISSION_REQUEST_LIST(type)`` → ``MISSION_COUNT(n)``, sent again every ``timeout_us`` (at most
  ``retries`` times) until the first item request. The plan is snapshotted at the request list, so an
  upload finishing meanwhile does not tear a download in progress.
* ``MISSION_REQUEST_INT(seq)`` → ``MISSION_ITEM_INT(seq)``; any seq < n may be asked any number of times
  (QGC keeps several requests outstanding, repeats are retries). ``seq ≥ n`` →
  ``MISSION_ACK INVALID_SEQUENCE``, download over.
* ``MISSION_REQUEST`` (40, non-INT) is answered with ``MISSION_ITEM_INT`` too — the guide: "If
  MISSION_REQUEST is received the system should instead respond with MISSION_ITEM_INT items". (PX4 would
  fall back to float ``MISSION_ITEM``; MAVSDK never sends ``MISSION_REQUEST``.)
* The GCS's ``MISSION_ACK`` ends it; so does silence for ``(retries + 1) × timeout_us``.

Concurrency: one upload per plan type at a time. ``MISSION_COUNT`` (or ``MISSION_CLEAR_ALL``) for a
type another peer is uploading → ``MISSION_ACK DENIED``; from the same peer it restarts the upload (a
repeated count while item 0 is awaited is just a retransmission crossing our request). Downloads are
per (type, peer), so QGC and MAVSDK can both read the plans on connect, also during an upload. A peer
is (system id, component id), as in PX4.

Other messages:

* ``MISSION_CLEAR_ALL(type)`` (``ALL`` = 255 clears all three) → cleared, ``ACCEPTED``.
* ``MISSION_SET_CURRENT(seq)``: in range → stored and ``MISSION_CURRENT`` broadcast at once (common.xml:
  "emit MISSION_CURRENT (whether or not the mission number changed)"). Out of range → only a
  STATUSTEXT (guide: "On failure, the Drone must broadcast a STATUSTEXT"). Deliberately **no** immediate
  ``MISSION_CURRENT`` with the old seq: MAVSDK answers every ``MISSION_CURRENT`` whose seq differs from
  the one it asked for by sending ``MISSION_SET_CURRENT`` again. Measured with MAVSDK 4.1.0 on loopback
  (a seq its own count allows, after the plan shrank on the vehicle): an immediate reply gave 34 677
  ``MISSION_SET_CURRENT`` in 4 s, STATUSTEXT only gave 6 (paced by the 1 Hz stream). Either way that
  MAVSDK call never returns (a MAVSDK bug); out-of-range seqs of its own count it refuses locally.
* ``MISSION_CURRENT {seq, total, mission_state, mission_mode}`` is streamed every
  ``current_interval_us`` from :meth:`MissionService.poll` (MAVLink: "streamed all the time (nominally
  at 1Hz)") and sent at once after an upload, a clear or a MISSION_SET_CURRENT. The executor reports
  its own progress through :meth:`MissionService.mission_current` (call it when the current item or the
  state changes) and :meth:`MissionService.item_reached`.
* ``MISSION_REQUEST_PARTIAL_LIST`` / ``MISSION_WRITE_PARTIAL_LIST`` → ``MISSION_ACK UNSUPPORTED``.

Targeting: only messages with ``target_system`` = ours and ``target_component`` ours or 0 are handled
(PX4 also accepts ``MAV_COMP_ID_MISSIONPLANNER`` 190, a legacy no current client uses). Replies go to
the address the request came from; MISSION_CURRENT, MISSION_ITEM_REACHED and STATUSTEXT go to every
peer. STATUSTEXTs from this service are limited to 10 per second.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink2

from autopilot.mavlink.codec import MavlinkCodec, MAVLinkMessage
from autopilot.mavlink.service import Address, Outgoing
from autopilot.nav.mission import (
    GLOBAL_FRAMES,
    PLAN_TYPES,
    TERRAIN_FRAMES,
    MissionItem,
    MissionResult,
    MissionState,
    MissionStore,
    MissionType,
    PlanRejectedError,
    Rejection,
    validate_item,
)

Peer = tuple[int, int]
"""A MAVLink peer: (system id, component id)."""

_Handler = Callable[[MAVLinkMessage, Peer, Address, int], list[Outgoing]]

NO_MISSION_TOTAL = 0xFFFF
"""``MISSION_CURRENT.total`` when no mission is stored (common.xml: "UINT16_MAX if no mission")."""

_STATUSTEXT_LEN = 50  # STATUSTEXT.text is char[50]
_STATUSTEXT_MIN_GAP_US = 100_000  # at most 10 STATUSTEXT/s from this service (safety A7)
_MAX_DOWNLOADS = 16  # concurrent downloads kept (one per peer and type); the least recent dropped beyond
_INT32_MIN, _INT32_MAX = -(2**31), 2**31 - 1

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


def _to_int32(value: float) -> int | None:
    """``value`` rounded to an int32, or None when it is not finite or out of range."""
    if not math.isfinite(value):
        return None
    rounded = round(value)
    return rounded if _INT32_MIN <= rounded <= _INT32_MAX else None


def item_from_msg(msg: MAVLinkMessage) -> MissionItem | Rejection:
    """The :class:`MissionItem` a MISSION_ITEM_INT or MISSION_ITEM carries.

    MISSION_ITEM_INT is taken verbatim. MISSION_ITEM's float x/y become the INT representation (degrees
    × 1e7 in global and terrain frames, rounded as-is otherwise); a NaN or out-of-int32 x/y gives the
    ``INVALID_PARAM5_X`` / ``INVALID_PARAM6_Y`` rejection instead.
    """
    frame = int(msg.frame)
    if msg.get_msgId() == mavlink2.MAVLINK_MSG_ID_MISSION_ITEM_INT:
        x, y = int(msg.x), int(msg.y)
    else:
        scale = 1e7 if frame in GLOBAL_FRAMES or frame in TERRAIN_FRAMES else 1.0
        x_int = _to_int32(float(msg.x) * scale)
        y_int = _to_int32(float(msg.y) * scale)
        if x_int is None:
            return Rejection(MissionResult.INVALID_PARAM5_X, f"x {msg.x} not representable")
        if y_int is None:
            return Rejection(MissionResult.INVALID_PARAM6_Y, f"y {msg.y} not representable")
        x, y = x_int, y_int
    return MissionItem(
        seq=int(msg.seq),
        frame=frame,
        command=int(msg.command),
        current=int(msg.current),
        autocontinue=int(msg.autocontinue),
        param1=float(msg.param1),
        param2=float(msg.param2),
        param3=float(msg.param3),
        param4=float(msg.param4),
        x=x,
        y=y,
        z=float(msg.z),
        mission_type=int(msg.mission_type),
    )


class MissionService:
    """MAVLink mission protocol for the mission, geofence and rally plans of a :class:`MissionStore`.

    Implements :class:`autopilot.mavlink.service.Service`; no I/O, no clock (the module docstring has
    the protocol decisions). Exceptions raised by the callbacks propagate to the caller.

    The executor reads ``store`` (plans, ``current_seq``; a GCS's MISSION_SET_CURRENT changes
    ``current_seq`` directly), may call ``store.set_current`` itself as it advances, and reports
    progress with :meth:`mission_current` (the state it passes is remembered for the 1 Hz stream;
    every change of the mission resets it to NOT_STARTED) and :meth:`item_reached`.
    """

    __slots__ = (
        "_codec",
        "_completed",
        "_component_id",
        "_current_interval_us",
        "_downloads",
        "_handlers",
        "_max_items",
        "_mission_mode",
        "_mission_state",
        "_next_current_us",
        "_next_statustext_us",
        "_on_mission_changed",
        "_on_plan_changed",
        "_retries",
        "_store",
        "_system_id",
        "_timeout_us",
        "_uploads",
    )

    def __init__(
        self,
        store: MissionStore,
        codec: MavlinkCodec,
        *,
        system_id: int,
        component_id: int = 1,
        max_items: int = 500,
        timeout_us: int = 500_000,
        retries: int = 5,
        on_mission_changed: Callable[[], None] | None = None,
        on_plan_changed: Callable[[int], None] | None = None,
        current_interval_us: int = 1_000_000,
    ) -> None:
        """Args:
        store: the plans served (replaced whole on a successful upload, cleared on request).
        codec: used only to build messages (``codec.mav.<name>_encode``).
        system_id: our MAVLink system id (1-255): messages targeted elsewhere are ignored.
        component_id: our MAVLink component id (1 = autopilot).
        max_items: largest plan accepted per type (more → MISSION_ACK NO_SPACE), 1-65535.
        timeout_us: wait for an item (upload) or the first request (download) before sending again.
        retries: resends before an upload is abandoned or a download forgotten.
        on_mission_changed: called after the *mission* plan was replaced or cleared.
        on_plan_changed: called with the MAV_MISSION_TYPE after any plan was replaced or cleared
            (mission, fence or rally).
        current_interval_us: period of the MISSION_CURRENT stream sent by :meth:`poll`; 0 turns the
            stream off (then someone else must stream it: MAVSDK needs it for progress).
        """
        if not 1 <= system_id <= 255 or not 0 <= component_id <= 255:
            raise ValueError(f"system/component id out of range: {system_id}/{component_id}")
        if not 1 <= max_items <= 0xFFFF:
            raise ValueError(f"max_items must be 1-65535, got {max_items}")
        if timeout_us <= 0 or retries < 0 or current_interval_us < 0:
            raise ValueError(
                f"need timeout_us > 0, retries >= 0, current_interval_us >= 0: "
                f"{timeout_us}, {retries}, {current_interval_us}"
            )
        self._store = store
        self._codec = codec
        self._system_id = system_id
        self._component_id = component_id
        self._max_items = max_items
        self._timeout_us = timeout_us
        self._retries = retries
        self._on_mission_changed = on_mission_changed
        self._on_plan_changed = on_plan_changed
        self._current_interval_us = current_interval_us
        self._uploads: dict[int, _Upload] = {}
        self._downloads: dict[tuple[int, Peer], _Download] = {}
        # plan type → (peer, count, store generation) of the last finished upload, to re-ACK its last item
        self._completed: dict[int, tuple[Peer, int, int]] = {}
        self._mission_state = MissionState.NOT_STARTED
        self._mission_mode = 0
        self._next_current_us: int | None = None  # None: the first poll sends MISSION_CURRENT
        self._next_statustext_us: int | None = None
        self._handlers: dict[int, _Handler] = {
            mavlink2.MAVLINK_MSG_ID_MISSION_COUNT: self._on_count,
            mavlink2.MAVLINK_MSG_ID_MISSION_ITEM_INT: self._on_item,
            mavlink2.MAVLINK_MSG_ID_MISSION_ITEM: self._on_item,
            mavlink2.MAVLINK_MSG_ID_MISSION_REQUEST_LIST: self._on_request_list,
            mavlink2.MAVLINK_MSG_ID_MISSION_REQUEST_INT: self._on_request,
            mavlink2.MAVLINK_MSG_ID_MISSION_REQUEST: self._on_request,
            mavlink2.MAVLINK_MSG_ID_MISSION_ACK: self._on_ack,
            mavlink2.MAVLINK_MSG_ID_MISSION_CLEAR_ALL: self._on_clear_all,
            mavlink2.MAVLINK_MSG_ID_MISSION_SET_CURRENT: self._on_set_current,
            mavlink2.MAVLINK_MSG_ID_MISSION_REQUEST_PARTIAL_LIST: self._on_partial,
            mavlink2.MAVLINK_MSG_ID_MISSION_WRITE_PARTIAL_LIST: self._on_partial,
        }

    # --- Service protocol ---

    def handle(self, msg: MAVLinkMessage, sender: Address, now_us: int) -> list[Outgoing]:
        """React to one mission-protocol message addressed to us; ignore everything else."""
        handler = self._handlers.get(msg.get_msgId())
        if handler is None or not self._is_for_us(msg):
            return []
        peer: Peer = (int(msg.get_srcSystem()), int(msg.get_srcComponent()))
        return handler(msg, peer, sender, now_us)

    def poll(self, now_us: int) -> list[Outgoing]:
        """Resend requests and counts that went unanswered, abandon dead transfers, stream MISSION_CURRENT."""
        out: list[Outgoing] = []
        for mission_type, upload in list(self._uploads.items()):
            if now_us < upload.deadline_us:
                continue
            if upload.retries_left > 0:
                upload.retries_left -= 1
                upload.deadline_us = now_us + self._timeout_us
                out.append(self._request(upload))
            else:
                del self._uploads[mission_type]
                out.append(
                    self._ack(upload.peer, upload.address, MissionResult.OPERATION_CANCELLED, mission_type)
                )
                out += self._statustext(now_us, f"{_PLAN_NAMES[mission_type]} upload timed out")
        for key, download in list(self._downloads.items()):
            if now_us < download.deadline_us:
                continue
            if not download.requested and download.retries_left > 0:
                download.retries_left -= 1
                download.deadline_us = now_us + self._timeout_us
                out.append(self._count(download))
            else:
                del self._downloads[key]
        if self._current_interval_us > 0 and (
            self._next_current_us is None or now_us >= self._next_current_us
        ):
            out.append(self.mission_current(now_us))
        return out

    # --- for the executor and the command service ---

    @property
    def store(self) -> MissionStore:
        """The plans served."""
        return self._store

    def upload_in_progress(self, mission_type: int) -> bool:
        """True while a GCS is uploading a ``mission_type`` plan."""
        return mission_type in self._uploads

    def mission_current(
        self, now_us: int, *, mission_state: int | None = None, mission_mode: int | None = None
    ) -> Outgoing:
        """MISSION_CURRENT {seq, total, mission_state, mission_mode} for every peer.

        Args:
            now_us: now (µs, injected clock); the next streamed MISSION_CURRENT follows one period later.
            mission_state: MISSION_STATE to report from now on (remembered; reset to NOT_STARTED
                whenever the mission changes). With no mission stored NO_MISSION is sent regardless.
            mission_mode: ``mission_mode`` to report from now on (0 unknown, 1 in mission mode,
                2 suspended); remembered, initially 0.
        """
        if mission_state is not None:
            self._mission_state = MissionState(mission_state)
        if mission_mode is not None:
            self._mission_mode = mission_mode
        count = self._store.count(MissionType.MISSION)
        if count == 0:
            total, state = NO_MISSION_TOTAL, MissionState.NO_MISSION
        else:
            total, state = count, self._mission_state
        self._next_current_us = now_us + self._current_interval_us
        msg = self._codec.mav.mission_current_encode(
            self._store.current_seq, total, int(state), self._mission_mode
        )
        return Outgoing(msg, None)

    def item_reached(self, seq: int) -> Outgoing:
        """MISSION_ITEM_REACHED(seq) for every peer (the executor decides when)."""
        return Outgoing(self._codec.mav.mission_item_reached_encode(seq), None)

    def set_current(self, seq: int, now_us: int) -> tuple[bool, list[Outgoing]]:
        """Make mission item ``seq`` current (MISSION_SET_CURRENT, or MAV_CMD_DO_SET_MISSION_CURRENT from
        the command service): (True, [MISSION_CURRENT]) or, out of range, (False, [STATUSTEXT])."""
        if self._store.set_current(seq):
            return True, [self.mission_current(now_us)]
        count = self._store.count(MissionType.MISSION)
        return False, self._statustext(now_us, f"Mission item {seq} not in list ({count} items)")

    # --- message builders ---

    def _ack(self, peer: Peer, address: Address, result: MissionResult, mission_type: int) -> Outgoing:
        msg = self._codec.mav.mission_ack_encode(peer[0], peer[1], int(result), mission_type)
        return Outgoing(msg, address)

    def _request(self, upload: _Upload) -> Outgoing:
        sysid, compid = upload.peer
        seq = len(upload.items)
        mav = self._codec.mav
        if upload.use_int:
            msg = mav.mission_request_int_encode(sysid, compid, seq, upload.mission_type)
        else:
            msg = mav.mission_request_encode(sysid, compid, seq, upload.mission_type)
        return Outgoing(msg, upload.address)

    def _count(self, download: _Download) -> Outgoing:
        sysid, compid = download.peer
        msg = self._codec.mav.mission_count_encode(sysid, compid, len(download.items), download.mission_type)
        return Outgoing(msg, download.address)

    def _item(self, item: MissionItem, peer: Peer, address: Address) -> Outgoing:
        msg = self._codec.mav.mission_item_int_encode(
            peer[0],
            peer[1],
            item.seq,
            item.frame,
            item.command,
            item.current,
            item.autocontinue,
            item.param1,
            item.param2,
            item.param3,
            item.param4,
            item.x,
            item.y,
            item.z,
            item.mission_type,
        )
        return Outgoing(msg, address)

    def _statustext(
        self, now_us: int, text: str, severity: int = mavlink2.MAV_SEVERITY_WARNING
    ) -> list[Outgoing]:
        """One STATUSTEXT for every peer, or none when the last one left less than 100 ms ago."""
        if self._next_statustext_us is not None and now_us < self._next_statustext_us:
            return []
        self._next_statustext_us = now_us + _STATUSTEXT_MIN_GAP_US
        raw = text.encode("ascii", errors="replace")[:_STATUSTEXT_LEN]
        return [Outgoing(self._codec.mav.statustext_encode(severity, raw), None)]

    # --- helpers ---

    def _is_for_us(self, msg: MAVLinkMessage) -> bool:
        return int(msg.target_system) == self._system_id and int(msg.target_component) in (
            0,
            self._component_id,
        )

    def _plan_changed(self, mission_type: int, now_us: int) -> list[Outgoing]:
        """Bookkeeping and callbacks after the ``mission_type`` plan was replaced or cleared."""
        out: list[Outgoing] = []
        if mission_type == MissionType.MISSION:
            self._mission_state = MissionState.NOT_STARTED
            out.append(self.mission_current(now_us))
            if self._on_mission_changed is not None:
                self._on_mission_changed()
        if self._on_plan_changed is not None:
            self._on_plan_changed(mission_type)
        return out

    def _reject(self, upload: _Upload, seq: int | None, rejection: Rejection, now_us: int) -> list[Outgoing]:
        """End ``upload`` with ``rejection`` (the stored plan stays as it was)."""
        self._uploads.pop(upload.mission_type, None)
        where = _PLAN_NAMES[upload.mission_type] + (f" item {seq}" if seq is not None else "")
        out = [self._ack(upload.peer, upload.address, rejection.result, upload.mission_type)]
        return out + self._statustext(now_us, f"{where}: {rejection.detail}", mavlink2.MAV_SEVERITY_ERROR)

    # --- upload ---

    def _on_count(self, msg: MAVLinkMessage, peer: Peer, sender: Address, now_us: int) -> list[Outgoing]:
        mission_type = int(msg.mission_type)
        count = int(msg.count)
        if mission_type not in PLAN_TYPES:
            return [self._ack(peer, sender, MissionResult.INVALID, mission_type)]
        busy = self._uploads.get(mission_type)
        if busy is not None and busy.peer != peer:
            return [self._ack(peer, sender, MissionResult.DENIED, mission_type)]
        self._uploads.pop(mission_type, None)  # the same peer starts again
        self._downloads.pop((mission_type, peer), None)  # the peer has moved on from reading
        if count > self._max_items:
            text = f"{_PLAN_NAMES[mission_type]} of {count} items: at most {self._max_items}"
            return [
                self._ack(peer, sender, MissionResult.NO_SPACE, mission_type),
                *self._statustext(now_us, text),
            ]
        if count == 0:
            self._store.clear(mission_type)
            self._completed.pop(mission_type, None)
            changed = self._plan_changed(mission_type, now_us)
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
        self._uploads[mission_type] = upload
        return [self._request(upload)]

    def _on_item(self, msg: MAVLinkMessage, peer: Peer, sender: Address, now_us: int) -> list[Outgoing]:
        mission_type = int(msg.mission_type)
        seq = int(msg.seq)
        upload = self._uploads.get(mission_type)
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
        del self._uploads[mission_type]
        self._completed[mission_type] = (peer, upload.count, self._store.generation(mission_type))
        changed = self._plan_changed(mission_type, now_us)
        return [self._ack(peer, sender, MissionResult.ACCEPTED, mission_type), *changed]

    def _on_ack(self, msg: MAVLinkMessage, peer: Peer, sender: Address, now_us: int) -> list[Outgoing]:
        mission_type = int(msg.mission_type)
        if self._downloads.pop((mission_type, peer), None) is not None:
            return []  # the end of a download (accepted, or the GCS gave up)
        upload = self._uploads.get(mission_type)
        if upload is None or upload.peer != peer:
            return []
        if int(msg.type) == MissionResult.UNSUPPORTED and upload.retries_left > 0:
            # the GCS cannot answer this kind of request: switch between MISSION_REQUEST(_INT)
            upload.retries_left -= 1
            upload.use_int = not upload.use_int
            upload.address = sender
            upload.deadline_us = now_us + self._timeout_us
            return [self._request(upload)]
        del self._uploads[mission_type]  # cancelled or failed on the GCS side: old plan kept
        return []

    # --- download ---

    def _on_request_list(
        self, msg: MAVLinkMessage, peer: Peer, sender: Address, now_us: int
    ) -> list[Outgoing]:
        mission_type = int(msg.mission_type)
        if mission_type not in PLAN_TYPES:
            return [self._ack(peer, sender, MissionResult.INVALID, mission_type)]
        upload = self._uploads.get(mission_type)
        if upload is not None and upload.peer == peer:
            del self._uploads[mission_type]  # the peer gave up its own upload
        key = (mission_type, peer)
        self._downloads.pop(key, None)  # a repeated request restarts (and becomes the most recent)
        download = _Download(
            peer=peer,
            address=sender,
            mission_type=mission_type,
            items=self._store.items(mission_type),
            requested=False,
            deadline_us=now_us + self._timeout_us,
            retries_left=self._retries,
        )
        self._downloads[key] = download
        while len(self._downloads) > _MAX_DOWNLOADS:
            del self._downloads[next(iter(self._downloads))]
        return [self._count(download)]

    def _on_request(self, msg: MAVLinkMessage, peer: Peer, sender: Address, now_us: int) -> list[Outgoing]:
        mission_type = int(msg.mission_type)
        seq = int(msg.seq)
        key = (mission_type, peer)
        download = self._downloads.get(key)
        if download is None:
            return []  # no download: ignored, as PX4 (some OSDs send stray requests)
        download.address = sender
        download.requested = True
        download.deadline_us = now_us + (self._retries + 1) * self._timeout_us
        if seq >= len(download.items):
            del self._downloads[key]
            return [self._ack(peer, sender, MissionResult.INVALID_SEQUENCE, mission_type)]
        return [self._item(download.items[seq], peer, sender)]

    # --- clear, set current, partial lists ---

    def _on_clear_all(self, msg: MAVLinkMessage, peer: Peer, sender: Address, now_us: int) -> list[Outgoing]:
        mission_type = int(msg.mission_type)
        if mission_type == MissionType.ALL:
            types: tuple[int, ...] = PLAN_TYPES
        elif mission_type in PLAN_TYPES:
            types = (mission_type,)
        else:
            return [self._ack(peer, sender, MissionResult.INVALID, mission_type)]
        if any(t in self._uploads and self._uploads[t].peer != peer for t in types):
            return [self._ack(peer, sender, MissionResult.DENIED, mission_type)]
        changed: list[Outgoing] = []
        for plan_type in types:
            self._uploads.pop(plan_type, None)
            self._completed.pop(plan_type, None)
            self._store.clear(plan_type)
            changed += self._plan_changed(plan_type, now_us)
        return [self._ack(peer, sender, MissionResult.ACCEPTED, mission_type), *changed]

    def _on_set_current(
        self, msg: MAVLinkMessage, peer: Peer, sender: Address, now_us: int
    ) -> list[Outgoing]:
        del peer, sender
        _ok, out = self.set_current(int(msg.seq), now_us)
        return out

    def _on_partial(self, msg: MAVLinkMessage, peer: Peer, sender: Address, now_us: int) -> list[Outgoing]:
        del now_us
        return [self._ack(peer, sender, MissionResult.UNSUPPORTED, int(msg.mission_type))]
