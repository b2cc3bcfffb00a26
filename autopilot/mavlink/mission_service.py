"""MAVLink mission protocol (mission, geofence, rally) over a :class:`~autopilot.nav.mission.MissionStore`.

Sans-I/O (:class:`autopilot.mavlink.service.Service`): decoded messages in, messages to send out, time
passed in as ``now_us``; retransmissions and timeouts run in :meth:`MissionService.poll`.

Sources: the MAVLink mission protocol guide (``mavlink/mavlink-devguide`` ``en/services/mission.md``,
"the guide" below), what MAVSDK 4.1.0 does (``mavsdk-vehicle-interface.md`` §7, §12, and MAVSDK
``mavlink_mission_transfer_client.cpp``) and PX4 ``src/modules/mavlink/mavlink_mission.cpp``.

Upload (GCS → vehicle): :mod:`autopilot.mavlink.mission_upload` (atomic: a failed, cancelled or
timed-out upload leaves the stored plan untouched). Download (vehicle → GCS):
:mod:`autopilot.mavlink.mission_download`. Items on the wire:
:mod:`autopilot.mavlink.mission_items` (stored verbatim, so a download returns what the upload sent).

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
peer. STATUSTEXT is rate-limited where it leaves, on each link (10 a second after a burst of 100).
"""

from __future__ import annotations

from collections.abc import Callable

from pymavlink.dialects.v20 import common as mavlink2

from autopilot.mavlink.codec import MavlinkCodec, MAVLinkMessage
from autopilot.mavlink.mission_download import Downloads
from autopilot.mavlink.mission_items import Peer
from autopilot.mavlink.mission_upload import Uploads
from autopilot.mavlink.service import Address, Outgoing
from autopilot.nav.mission import (
    PLAN_TYPES,
    MissionResult,
    MissionState,
    MissionStore,
    MissionType,
)

_Handler = Callable[[MAVLinkMessage, Peer, Address, int], list[Outgoing]]

NO_MISSION_TOTAL = 0xFFFF
"""``MISSION_CURRENT.total`` when no mission is stored (common.xml: "UINT16_MAX if no mission")."""

_STATUSTEXT_LEN = 50  # STATUSTEXT.text is char[50]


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
        "_component_id",
        "_current_interval_us",
        "_downloads",
        "_handlers",
        "_mission_mode",
        "_mission_state",
        "_next_current_us",
        "_on_mission_changed",
        "_on_plan_changed",
        "_store",
        "_system_id",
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
        self._downloads = Downloads(codec.mav, timeout_us, retries)
        self._codec = codec
        self._system_id = system_id
        self._component_id = component_id
        self._on_mission_changed = on_mission_changed
        self._on_plan_changed = on_plan_changed
        self._current_interval_us = current_interval_us
        self._uploads = Uploads(
            store,
            codec.mav,
            self._downloads,
            max_items=max_items,
            timeout_us=timeout_us,
            retries=retries,
            plan_changed=self._plan_changed,
            statustext=self._statustext,
        )
        self._mission_state = MissionState.NOT_STARTED
        self._mission_mode = 0
        self._next_current_us: int | None = None  # None: the first poll sends MISSION_CURRENT
        self._handlers: dict[int, _Handler] = {
            mavlink2.MAVLINK_MSG_ID_MISSION_COUNT: self._uploads.count,
            mavlink2.MAVLINK_MSG_ID_MISSION_ITEM_INT: self._uploads.item,
            mavlink2.MAVLINK_MSG_ID_MISSION_ITEM: self._uploads.item,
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
        out += self._uploads.poll(now_us)
        out += self._downloads.poll(now_us)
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
        return self._uploads.in_progress(mission_type)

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

    def _statustext(
        self,
        now_us: int,  # noqa: ARG002 - the StatusText signature the upload calls with
        text: str,
        severity: int = mavlink2.MAV_SEVERITY_WARNING,
    ) -> list[Outgoing]:
        """One STATUSTEXT for every peer (each link limits the rate of STATUSTEXT it sends)."""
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

    def _on_ack(self, msg: MAVLinkMessage, peer: Peer, sender: Address, now_us: int) -> list[Outgoing]:
        if self._downloads.end(int(msg.mission_type), peer):
            return []  # the end of a download (accepted, or the GCS gave up)
        return self._uploads.ack(msg, peer, sender, now_us)

    # --- download ---

    def _on_request_list(
        self, msg: MAVLinkMessage, peer: Peer, sender: Address, now_us: int
    ) -> list[Outgoing]:
        mission_type = int(msg.mission_type)
        if mission_type not in PLAN_TYPES:
            return [self._ack(peer, sender, MissionResult.INVALID, mission_type)]
        self._uploads.drop(mission_type, peer)  # the peer gave up its own upload
        return [self._downloads.start(mission_type, peer, sender, self._store.items(mission_type), now_us)]

    def _on_request(self, msg: MAVLinkMessage, peer: Peer, sender: Address, now_us: int) -> list[Outgoing]:
        return self._downloads.request(int(msg.mission_type), peer, sender, int(msg.seq), now_us)

    # --- clear, set current, partial lists ---

    def _on_clear_all(self, msg: MAVLinkMessage, peer: Peer, sender: Address, now_us: int) -> list[Outgoing]:
        mission_type = int(msg.mission_type)
        if mission_type == MissionType.ALL:
            types: tuple[int, ...] = PLAN_TYPES
        elif mission_type in PLAN_TYPES:
            types = (mission_type,)
        else:
            return [self._ack(peer, sender, MissionResult.INVALID, mission_type)]
        if self._uploads.held_by_other(types, peer):
            return [self._ack(peer, sender, MissionResult.DENIED, mission_type)]
        changed: list[Outgoing] = []
        for plan_type in types:
            self._uploads.drop(plan_type)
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
