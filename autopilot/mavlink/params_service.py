"""MAVLink parameter protocol over the :class:`~autopilot.params.ParamStore`, PX4 personality (sans-I/O).

What clients see (``mavsdk-vehicle-interface.md`` §6, ``gcs-and-simulator-interfaces.md`` §1.6):

* ``PARAM_REQUEST_LIST`` → one ``PARAM_VALUE`` per parameter in declaration order, ``param_count`` =
  number of parameters, ``param_index`` 0 … count−1. The list is paced: at most ``list_batch`` values
  are returned by the ``handle`` call that asked and by each later ``poll`` call, so a 50-parameter
  list leaves in a few poll periods instead of one burst.
* ``PARAM_REQUEST_READ`` by name (``param_index`` −1) or by index (any ``param_index`` ≥ 0, the name
  is then ignored, as the MAVLink spec says) → one ``PARAM_VALUE``; an unknown name or index gets no
  ``PARAM_VALUE`` (as PX4) but a ``STATUSTEXT`` warning, so a human sees why.
* ``PARAM_SET`` → validated by the store; accepted values are stored, reported to ``on_change``,
  persisted and echoed to every peer; refused values leave the old value, which is echoed to the sender
  together with a ``STATUSTEXT`` giving the reason (an unknown name gets only the ``STATUSTEXT``).
* ``FILE_TRANSFER_PROTOCOL`` (MAVLink FTP) → a NAK for every request: this vehicle has no file
  server, and a NAK makes MAVProxy give up its ``@PARAM/param.pck`` download at once and fall back to
  ``PARAM_REQUEST_LIST`` (instead of after ~11 s of retries).

Encoding, as PX4 (``MAV_AUTOPILOT_PX4``) does it and MAVSDK, MAVProxy and QGC decode it for PX4:

* FLOAT parameters go as ``MAV_PARAM_TYPE_REAL32`` (9) with the value rounded to float32.
* INT parameters go as ``MAV_PARAM_TYPE_INT32`` (6), **byte-wise**: the four bytes of the int32 are
  carried as the bytes of the float32 ``param_value`` (``struct.pack('<i')`` → ``unpack('<f')``), not
  as a converted number. ``SYS_AUTOSTART`` = 4001 travels as the denormal 5.607e-42.
* MAVSDK accepts a set only when the echo has the same name, the same type and a bit-identical value.
  Accepted REAL32 values are therefore already float32 numbers (pymavlink decodes the float32 field
  exactly) and are stored unchanged, so ``store.get`` returns what was set and the echo carries the
  same bits.
* ``param_id`` is ``char[16]``: a 16-character name fills it and has no NUL terminator.

Targeting: requests (list, read, FTP) are answered when ``target_system`` is ours or 0 (broadcast)
and ``target_component`` is ours or 0. ``PARAM_SET`` changes state, so it needs our exact system id
(component ours or 0): a broadcast write must not retune every vehicle on the network.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink2

from autopilot.mavlink.codec import MavlinkCodec, MAVLinkMessage
from autopilot.mavlink.service import Address, Outgoing
from autopilot.params import ParamDef, ParamError, ParamStore, ParamType

PARAM_TYPE_REAL32: int = mavlink2.MAV_PARAM_TYPE_REAL32
"""MAV_PARAM_TYPE_REAL32 (9): the wire type of FLOAT parameters."""
PARAM_TYPE_INT32: int = mavlink2.MAV_PARAM_TYPE_INT32
"""MAV_PARAM_TYPE_INT32 (6): the wire type of INT parameters (byte-wise in the float field)."""

_STATUSTEXT_LEN = 50  # STATUSTEXT.text is char[50]
_PARAM_ID_LEN = 16  # PARAM_*.param_id is char[16]
_MAX_LIST_STREAMS = 8  # concurrent PARAM_REQUEST_LIST answers (one per peer); oldest dropped beyond

_MSG_PARAM_REQUEST_READ: int = mavlink2.MAVLINK_MSG_ID_PARAM_REQUEST_READ
_MSG_PARAM_REQUEST_LIST: int = mavlink2.MAVLINK_MSG_ID_PARAM_REQUEST_LIST
_MSG_PARAM_SET: int = mavlink2.MAVLINK_MSG_ID_PARAM_SET
_MSG_FTP: int = mavlink2.MAVLINK_MSG_ID_FILE_TRANSFER_PROTOCOL


# --- byte-wise INT32 encoding ----------------------------------------------------------------------

_F32 = struct.Struct("<f")
_I32 = struct.Struct("<i")


def float32(value: float) -> float:
    """``value`` rounded to the nearest float32 (as a Python float). Raises OverflowError beyond ±3.4e38."""
    result: float = _F32.unpack(_F32.pack(value))[0]
    return result


def int_to_param_float(value: int) -> float:
    """PX4 byte-wise encoding: the float32 whose four bytes are those of the int32 ``value``."""
    result: float = _F32.unpack(_I32.pack(value))[0]
    return result


def param_float_to_int(value: float) -> int:
    """Inverse of :func:`int_to_param_float`: the int32 carried in the bytes of the float32 ``value``."""
    result: int = _I32.unpack(_F32.pack(value))[0]
    return result


# Int32 values whose bit pattern is a *signalling* float32 NaN do not survive a trip through a Python
# float: converting the float32 to a double quiets the NaN (sets bit 22), so the bytes change.
# (Quiet-NaN patterns, e.g. −1 = 0xFFFFFFFF, survive.) Parameter ranges must stay clear of them; the
# table is checked when a service is built.
_SNAN_INT_RANGES: tuple[tuple[int, int], ...] = (
    (0x7F800001, 0x7FBFFFFF),  # +sNaN: 2139095041 … 2143289343
    (-0x007FFFFF, -0x00400001),  # −sNaN 0xFF800001 … 0xFFBFFFFF: −8388607 … −4194305
)


def _check_int_range_encodable(definition: ParamDef) -> None:
    lo, hi = int(definition.min), int(definition.max)
    for bad_lo, bad_hi in _SNAN_INT_RANGES:
        if lo <= bad_hi and bad_lo <= hi:
            raise ValueError(
                f"{definition.name}: range [{lo}, {hi}] holds int32 values that are signalling-NaN "
                "float32 patterns and cannot be carried byte-wise through pymavlink"
            )


# --- MAVLink FTP ---------------------------------------------------------------------------------
#
# FILE_TRANSFER_PROTOCOL.payload (uint8[251]) layout, MAVLink FTP spec (mavlink.io/en/services/ftp.html;
# the same PayloadHeader as PX4 mavlink_ftp.h, QGC MavlinkFTP.h and MAVProxy mavproxy_ftp.py "<HBBBBBBI"):
#
#   bytes 0-1   uint16 seq_number      request: client's sequence number; response: request's + 1
#   byte  2     uint8  session         session id (echoed)
#   byte  3     uint8  opcode          request opcode, or 128 ACK / 129 NAK in a response
#   byte  4     uint8  size            number of valid bytes in data
#   byte  5     uint8  req_opcode      in a response: the opcode it answers
#   byte  6     uint8  burst_complete  1 on the last packet of a burst read
#   byte  7     uint8  padding         0
#   bytes 8-11  uint32 offset          file/list offset (0 in our NAKs)
#   bytes 12-250       data[239]       a NAK carries the MAV_FTP_ERR code in data[0] (size 1), plus the
#                                      errno in data[1] (size 2) only for FAILERRNO
#
# All fields little-endian. Clients check req_opcode and seq (QGC rejects a NAK whose size is not 1, or
# 2 for FAILERRNO; MAVProxy only reads NAKs addressed to its own system/component).

_FTP_HEADER = struct.Struct("<HBBBBBBI")
_FTP_PAYLOAD_LEN = 251
_FTP_OP_NAK: int = mavlink2.MAV_FTP_OPCODE_NAK
_FTP_OP_ACK: int = mavlink2.MAV_FTP_OPCODE_ACK
_FTP_ERR_UNKNOWNCOMMAND: int = mavlink2.MAV_FTP_ERR_UNKNOWNCOMMAND

# Which error a request gets. There is no file system here at all, so: opcodes that name an existing
# path get FILENOTFOUND (what MAVProxy was seen to fall back on at once); opcodes that need an open
# session get INVALIDSESSION (none can ever be open); opcodes that would create something get FAIL;
# anything not in the spec's opcode list gets UNKNOWNCOMMAND.
_FTP_ERROR_BY_OPCODE: dict[int, int] = {
    mavlink2.MAV_FTP_OPCODE_NONE: mavlink2.MAV_FTP_ERR_FAIL,
    mavlink2.MAV_FTP_OPCODE_TERMINATESESSION: mavlink2.MAV_FTP_ERR_INVALIDSESSION,
    mavlink2.MAV_FTP_OPCODE_RESETSESSION: mavlink2.MAV_FTP_ERR_FAIL,
    mavlink2.MAV_FTP_OPCODE_LISTDIRECTORY: mavlink2.MAV_FTP_ERR_FILENOTFOUND,
    mavlink2.MAV_FTP_OPCODE_OPENFILERO: mavlink2.MAV_FTP_ERR_FILENOTFOUND,
    mavlink2.MAV_FTP_OPCODE_READFILE: mavlink2.MAV_FTP_ERR_INVALIDSESSION,
    mavlink2.MAV_FTP_OPCODE_CREATEFILE: mavlink2.MAV_FTP_ERR_FAIL,
    mavlink2.MAV_FTP_OPCODE_WRITEFILE: mavlink2.MAV_FTP_ERR_INVALIDSESSION,
    mavlink2.MAV_FTP_OPCODE_REMOVEFILE: mavlink2.MAV_FTP_ERR_FILENOTFOUND,
    mavlink2.MAV_FTP_OPCODE_CREATEDIRECTORY: mavlink2.MAV_FTP_ERR_FAIL,
    mavlink2.MAV_FTP_OPCODE_REMOVEDIRECTORY: mavlink2.MAV_FTP_ERR_FILENOTFOUND,
    mavlink2.MAV_FTP_OPCODE_OPENFILEWO: mavlink2.MAV_FTP_ERR_FILENOTFOUND,
    mavlink2.MAV_FTP_OPCODE_TRUNCATEFILE: mavlink2.MAV_FTP_ERR_FILENOTFOUND,
    mavlink2.MAV_FTP_OPCODE_RENAME: mavlink2.MAV_FTP_ERR_FILENOTFOUND,
    mavlink2.MAV_FTP_OPCODE_CALCFILECRC: mavlink2.MAV_FTP_ERR_FILENOTFOUND,
    mavlink2.MAV_FTP_OPCODE_BURSTREADFILE: mavlink2.MAV_FTP_ERR_INVALIDSESSION,
}


@dataclass(frozen=True, slots=True)
class FtpHeader:
    """The 12-byte header of a MAVLink FTP payload (layout in the comment above).

    Attributes:
        seq_number: sequence number (wraps at 65536).
        session: session id.
        opcode: MAV_FTP_OPCODE of a request, or ACK (128) / NAK (129).
        size: number of valid data bytes.
        req_opcode: in a response, the opcode of the request it answers.
        burst_complete: 1 on the last packet of a burst.
        offset: byte offset in the file or directory listing.
    """

    seq_number: int
    session: int
    opcode: int
    size: int
    req_opcode: int
    burst_complete: int
    offset: int

    @classmethod
    def unpack(cls, payload: bytes) -> FtpHeader:
        """Header of ``payload`` (zero-padded when shorter than 12 bytes, as MAVLink 2 truncation allows)."""
        head = bytes(payload[: _FTP_HEADER.size]).ljust(_FTP_HEADER.size, b"\x00")
        seq, session, opcode, size, req_opcode, burst_complete, _pad, offset = _FTP_HEADER.unpack(head)
        return cls(seq, session, opcode, size, req_opcode, burst_complete, offset)


def ftp_nak_payload(request: FtpHeader, error: int) -> list[int]:
    """The 251 payload bytes of the NAK answering ``request`` with MAV_FTP_ERR ``error`` (no errno)."""
    head = _FTP_HEADER.pack(
        (request.seq_number + 1) & 0xFFFF, request.session, _FTP_OP_NAK, 1, request.opcode, 0, 0, 0
    )
    data = head + bytes((error,))
    return list(data.ljust(_FTP_PAYLOAD_LEN, b"\x00"))


def ftp_error_for(opcode: int) -> int:
    """MAV_FTP_ERR code this vehicle (no file system) answers to a request with ``opcode``."""
    return _FTP_ERROR_BY_OPCODE.get(opcode, _FTP_ERR_UNKNOWNCOMMAND)


def decode_param_set(definition: ParamDef, wire_value: float, wire_type: int) -> float:
    """The value a PARAM_SET (``param_value``, ``param_type``) asks for, in the parameter's unit.

    INT parameters need ``MAV_PARAM_TYPE_INT32`` and are decoded byte-wise; FLOAT parameters need
    ``MAV_PARAM_TYPE_REAL32`` and a finite value. Raises :class:`ParamError` otherwise. The range is
    left to :meth:`ParamStore.validate`, except that a float32 which is the nearest float32 to a bound
    just outside the range is taken as that bound.
    """
    name = definition.name
    if definition.type is ParamType.INT:
        if wire_type != PARAM_TYPE_INT32:
            raise ParamError(f"{name}: type {wire_type}, want INT32 ({PARAM_TYPE_INT32})")
        return float(param_float_to_int(wire_value))
    if wire_type != PARAM_TYPE_REAL32:
        raise ParamError(f"{name}: type {wire_type}, want REAL32 ({PARAM_TYPE_REAL32})")
    if not math.isfinite(wire_value):
        raise ParamError(f"{name}: value must be finite, got {wire_value!r}")
    # A client can only send float32 numbers. When a declared bound is not a float32 (e.g. 0.1),
    # the float32 nearest to it lies just outside the range; take it as the bound itself, which
    # is echoed with the same float32 bits.
    lo, hi = definition.min, definition.max
    if hi < wire_value <= float32(hi):
        return hi
    if float32(lo) <= wire_value < lo:
        return lo
    return wire_value


# --- the service ---------------------------------------------------------------------------------


class ParamService:
    """MAVLink parameter protocol (and an always-NAK MAVLink FTP) over a :class:`ParamStore`.

    Implements :class:`autopilot.mavlink.service.Service`; no I/O, no clock. Exceptions raised by
    ``on_change`` propagate to the caller; an ``OSError`` from ``persist`` is reported by STATUSTEXT
    (the value stays set in memory).
    """

    __slots__ = (
        "_by_name",
        "_codec",
        "_component_id",
        "_defs",
        "_list_batch",
        "_on_change",
        "_persist",
        "_store",
        "_streams",
        "_system_id",
    )

    def __init__(
        self,
        store: ParamStore,
        codec: MavlinkCodec,
        *,
        system_id: int,
        component_id: int = 1,
        on_change: Callable[[str, float], None] | None = None,
        persist: Callable[[], None] | None = None,
        list_batch: int = 10,
    ) -> None:
        """Args:
        store: the parameter values served (read and written in place).
        codec: used only to build messages (``codec.mav.<name>_encode``).
        system_id: our MAVLink system id (1-255): requests targeted elsewhere are ignored.
        component_id: our MAVLink component id (1 = autopilot).
        on_change: called with (name, new value in the parameter's unit) after an accepted
            PARAM_SET that changed the stored value.
        persist: called after on_change to save the store (e.g. ``lambda: save_params(store, path)``).
        list_batch: most PARAM_VALUE messages a PARAM_REQUEST_LIST answer emits per handle/poll call.
        """
        if not 1 <= system_id <= 255 or not 0 <= component_id <= 255:
            raise ValueError(f"system/component id out of range: {system_id}/{component_id}")
        if list_batch < 1:
            raise ValueError(f"list_batch must be at least 1, got {list_batch}")
        self._store = store
        self._codec = codec
        self._system_id = system_id
        self._component_id = component_id
        self._on_change = on_change
        self._persist = persist
        self._list_batch = list_batch
        self._defs: tuple[ParamDef, ...] = tuple(store)
        self._by_name: dict[str, int] = {d.name: i for i, d in enumerate(self._defs)}
        for definition in self._defs:
            if definition.type is ParamType.INT:
                _check_int_range_encodable(definition)
        # peer → index of the next PARAM_VALUE of its list answer (dict order = request order)
        self._streams: dict[Address, int] = {}

    # --- Service protocol ---

    def handle(self, msg: MAVLinkMessage, sender: Address, now_us: int) -> list[Outgoing]:
        """React to PARAM_REQUEST_LIST/READ, PARAM_SET and FILE_TRANSFER_PROTOCOL; ignore the rest.

        ``now_us`` (µs, injected clock) is unused: this service has no timers.
        """
        del now_us
        msg_id = msg.get_msgId()
        if msg_id == _MSG_PARAM_REQUEST_LIST:
            return self._on_request_list(msg, sender)
        if msg_id == _MSG_PARAM_REQUEST_READ:
            return self._on_request_read(msg, sender)
        if msg_id == _MSG_PARAM_SET:
            return self._on_set(msg, sender)
        if msg_id == _MSG_FTP:
            return self._on_ftp(msg, sender)
        return []

    def poll(self, now_us: int) -> list[Outgoing]:
        """The next batch (≤ ``list_batch``) of pending PARAM_REQUEST_LIST answers. ``now_us`` unused."""
        del now_us
        return self._drain_streams()

    @property
    def list_pending(self) -> bool:
        """True while a PARAM_REQUEST_LIST answer still has values to send."""
        return bool(self._streams)

    # --- encoding ---

    def param_value(self, index: int) -> MAVLinkMessage:
        """PARAM_VALUE for the parameter at ``index`` (declaration order) with its current value."""
        definition = self._defs[index]
        value = self._store.get(definition.name)
        if definition.type is ParamType.INT:
            wire_value, wire_type = int_to_param_float(int(value)), PARAM_TYPE_INT32
        else:
            wire_value, wire_type = float32(value), PARAM_TYPE_REAL32
        return self._codec.mav.param_value_encode(
            definition.name.encode("ascii"), wire_value, wire_type, len(self._defs), index
        )

    def _statustext(self, text: str, severity: int = mavlink2.MAV_SEVERITY_WARNING) -> MAVLinkMessage:
        raw = text.encode("ascii", errors="replace")[:_STATUSTEXT_LEN]
        return self._codec.mav.statustext_encode(severity, raw)

    # --- targeting ---

    def _is_for_us(self, msg: MAVLinkMessage, *, allow_broadcast_system: bool) -> bool:
        system = int(msg.target_system)
        component = int(msg.target_component)
        system_ok = system == self._system_id or (allow_broadcast_system and system == 0)
        return system_ok and component in (0, self._component_id)

    # --- PARAM_REQUEST_LIST ---

    def _on_request_list(self, msg: MAVLinkMessage, sender: Address) -> list[Outgoing]:
        if not self._is_for_us(msg, allow_broadcast_system=True):
            return []
        # a repeated request from the same peer restarts its answer from index 0
        self._streams.pop(sender, None)
        self._streams[sender] = 0
        while len(self._streams) > _MAX_LIST_STREAMS:
            del self._streams[next(iter(self._streams))]
        return self._drain_streams()

    def _drain_streams(self) -> list[Outgoing]:
        out: list[Outgoing] = []
        count = len(self._defs)
        for peer in list(self._streams):
            index = self._streams[peer]
            while index < count and len(out) < self._list_batch:
                out.append(Outgoing(self.param_value(index), peer))
                index += 1
            if index >= count:
                del self._streams[peer]
            else:
                self._streams[peer] = index
            if len(out) >= self._list_batch:
                break
        return out

    # --- PARAM_REQUEST_READ ---

    def _on_request_read(self, msg: MAVLinkMessage, sender: Address) -> list[Outgoing]:
        if not self._is_for_us(msg, allow_broadcast_system=True):
            return []
        index = int(msg.param_index)
        if index == -1:
            name = str(msg.param_id)
            found = self._by_name.get(name)
            if found is None:
                return [Outgoing(self._statustext(f"unknown parameter {name}"), sender)]
            return [Outgoing(self.param_value(found), sender)]
        if not 0 <= index < len(self._defs):
            return [Outgoing(self._statustext(f"unknown parameter index {index}"), sender)]
        return [Outgoing(self.param_value(index), sender)]

    # --- PARAM_SET ---

    def _on_set(self, msg: MAVLinkMessage, sender: Address) -> list[Outgoing]:
        if not self._is_for_us(msg, allow_broadcast_system=False):
            return []
        name = str(msg.param_id)
        index = self._by_name.get(name)
        if index is None:
            return [Outgoing(self._statustext(f"unknown parameter {name}"), sender)]
        definition = self._defs[index]
        try:
            value = decode_param_set(definition, float(msg.param_value), int(msg.param_type))
            old = self._store.get(name)
            stored = self._store.set(name, value)
        except (
            ParamError,
            OverflowError,
        ) as err:  # OverflowError: a value no float32 holds (never off the wire)
            # refused: the old value goes back to the sender, so its set visibly failed
            return [
                Outgoing(self.param_value(index), sender),
                Outgoing(self._statustext(str(err)), sender),
            ]
        out = [Outgoing(self.param_value(index), None)]
        if stored != old:
            if self._on_change is not None:
                self._on_change(name, stored)
            if self._persist is not None:
                try:
                    self._persist()
                except OSError as err:
                    text = f"{name} set, not saved: {err.strerror or err}"
                    out.append(Outgoing(self._statustext(text, mavlink2.MAV_SEVERITY_ERROR), None))
        return out

    # --- MAVLink FTP ---

    def _on_ftp(self, msg: MAVLinkMessage, sender: Address) -> list[Outgoing]:
        if not self._is_for_us(msg, allow_broadcast_system=True):
            return []
        request = FtpHeader.unpack(bytes(msg.payload))
        if request.opcode in (_FTP_OP_ACK, _FTP_OP_NAK):
            return []  # a response, not a request: never answer it (no NAK ping-pong with a server)
        payload = ftp_nak_payload(request, ftp_error_for(request.opcode))
        reply = self._codec.mav.file_transfer_protocol_encode(
            0, msg.get_srcSystem(), msg.get_srcComponent(), payload
        )
        return [Outgoing(reply, sender)]
