"""Sans-I/O MAVLink 2 codec over pymavlink's generated ``MAVLink`` class.

No sockets and no ``mavutil`` here: bytes in, messages out, and messages in, bytes out. The link
modules move the bytes. Each datagram is parsed on its own (the parser is reset first), so a truncated
or malformed datagram can never swallow the start of the next one; what cannot be decoded is counted
and dropped.
"""

from __future__ import annotations

import dataclasses
import struct
from dataclasses import dataclass
from typing import Any, TypeAlias

from pymavlink.dialects.v20 import common as mavlink2

MAVLinkMessage: TypeAlias = Any  # pymavlink's generated MAVLink_message (the package ships no type stubs)
HEADER_LEN_V1 = mavlink2.HEADER_LEN_V1


@dataclass(slots=True)
class CodecStats:
    """Running counters of one codec (mutable, owned by the codec; copy before publishing).

    Attributes:
        datagrams_in: datagrams given to :meth:`MavlinkCodec.decode_datagram`.
        messages_in: messages decoded.
        bad_datagrams: datagrams that held at least one undecodable frame or trailing garbage.
        bad_frames: frames refused (undecodable, or decodable but never to be dispatched).
        messages_out: messages encoded.
        by_kind: ``bad_frames`` by reason (:data:`REJECT_KINDS`), each frame counted once.
    """

    datagrams_in: int = 0
    messages_in: int = 0
    bad_datagrams: int = 0
    bad_frames: int = 0
    messages_out: int = 0
    by_kind: dict[str, int] = dataclasses.field(default_factory=dict)


REJECT_KINDS = (
    "prefix",  # not a MAVLink frame start (garbage)
    "length",  # the length field disagrees with the bytes (too big, too small, truncated)
    "crc",  # the checksum does not match
    "incompat_flags",  # an incompatibility flag other than "signed"
    "signature",  # badly signed, replayed, or unsigned while signing is on (not on the allow-list)
    "unknown_id",  # a message id this dialect does not know (pymavlink returns these unchecked)
    "zero_source",  # system or component id 0: not a valid sender
    "mavlink1",  # a MAVLink 1 frame while signing is on (it cannot be signed: a downgrade)
    "other",  # anything else pymavlink refused
)
"""Why a frame was refused, the keys of :attr:`CodecStats.by_kind`."""


def reject_kind(error: str) -> str:
    """The :data:`REJECT_KINDS` entry of one of pymavlink's error texts."""
    e = error.lower()
    for needle, kind in (
        ("prefix", "prefix"),
        ("crc", "crc"),
        ("incompat", "incompat_flags"),
        ("signature", "signature"),
        ("length", "length"),
        ("unpack", "length"),
    ):
        if needle in e:
            return kind
    return "other"


_V2_MARKER = 0xFD
_V2_HEADER_LEN = 10
_V2_CRC_LEN = 2
_V2_SIGNATURE_LEN = 13
_V2_SIGNED = 0x01


def _single_v2_frame(data: bytes) -> bool:
    """True when ``data`` is exactly one MAVLink 2 frame by its own length field."""
    if len(data) < _V2_HEADER_LEN + _V2_CRC_LEN or data[0] != _V2_MARKER:
        return False
    expected = _V2_HEADER_LEN + data[1] + _V2_CRC_LEN + (_V2_SIGNATURE_LEN if data[2] & _V2_SIGNED else 0)
    return len(data) == expected


_V2_HEADER = struct.Struct("<BBBBBBBHB")
_CRC = struct.Struct("<H")
_HEARTBEAT_LEN = 9  # HEARTBEAT's payload: custom_mode u32, type, autopilot, base_mode, status, version
_HB_EXTRA = bytes((mavlink2.MAVLink_heartbeat_message.crc_extra,))


# pymavlink's CRC class calls fastcrc's native function when fastcrc is installed; calling that
# function directly skips the class's per-call Python work, most of a checksum's cost, twice per
# lockstep step
_MCRF4XX: Any = getattr(mavlink2, "mcrf4xx", None)


def _x25(data: bytes) -> int:
    """X.25 / MCRF4XX checksum, as pymavlink computes it (native via fastcrc when present)."""
    if _MCRF4XX is not None:
        return int(_MCRF4XX(data, 0xFFFF))
    return int(mavlink2.x25crc(data).crc)


@dataclass(frozen=True, slots=True)
class FastSpec:
    """Wire layout of one message type, read from pymavlink's generated class (nothing hand-typed).

    The simulator link moves four message types at 250 Hz; building and parsing pymavlink message
    objects would take a large share of a fast lockstep step. :meth:`MavlinkCodec.pack` and
    :meth:`MavlinkCodec.unpack` frame a payload with this layout directly: the same bytes as
    ``msg.pack`` (tests compare them byte for byte) at a fraction of the cost.

    Attributes:
        msgid: message id.
        name: message name (``HIL_SENSOR``).
        crc_extra: the CRC seed byte of the message definition.
        payload: struct of the full payload in wire order (arrays flattened, extensions included).
        names: flat field names in wire order (``controls[0]`` … for arrays).
        message_class: the generated class (for building a message object from wire values).
    """

    msgid: int
    name: str
    crc_extra: int
    payload: struct.Struct
    names: tuple[str, ...]
    message_class: Any

    @classmethod
    def of(cls, message_class: Any) -> FastSpec:
        """The layout of a generated ``MAVLink_*_message`` class."""
        mc = message_class
        names: list[str] = []
        for field, length, arr in zip(mc.ordered_fieldnames, mc.lengths, mc.array_lengths, strict=True):
            names.extend([f"{field}[{i}]" for i in range(length)] if arr else [field])
        return cls(
            msgid=int(message_class.id),
            name=str(message_class.msgname),
            crc_extra=int(message_class.crc_extra),
            payload=struct.Struct(message_class.unpacker.format),
            names=tuple(names),
            message_class=message_class,
        )

    def index(self, name: str) -> int:
        """Position of a flat field in :attr:`names` (``"controls[0]"`` for array elements)."""
        return self.names.index(name)

    def _grouped(self, values: tuple[Any, ...]) -> list[Any]:
        """Wire-order flat values → one value (or list, for arrays) per wire-order field."""
        mc = self.message_class
        out: list[Any] = []
        k = 0
        for length, arr in zip(mc.lengths, mc.array_lengths, strict=True):
            out.append(list(values[k : k + length]) if arr else values[k])
            k += length
        return out

    def message(self, values: tuple[Any, ...]) -> MAVLinkMessage:
        """A pymavlink message object holding ``values`` (flat, wire order)."""
        mc = self.message_class
        grouped = self._grouped(values)
        # the constructor takes fields in definition order; ``orders[i]`` is field i's wire position
        return mc(*(grouped[mc.orders[i]] for i in range(len(mc.fieldnames))))

    def values_of(self, msg: MAVLinkMessage) -> tuple[Any, ...]:
        """Flat wire-order values of a pymavlink message object of this type."""
        mc = self.message_class
        out: list[Any] = []
        for field, arr in zip(mc.ordered_fieldnames, mc.array_lengths, strict=True):
            v = getattr(msg, field)
            if arr:
                out.extend(v)
            else:
                out.append(v)
        return tuple(out)


def split_frames(data: bytes) -> list[tuple[int, bytes]] | None:
    """A datagram that is a clean run of whole MAVLink 2 frames → ``[(msgid, frame), …]``, else None.

    Lengths are taken from the frames' own headers; CRCs are checked when a frame is decoded. Anything
    else (MAVLink 1, garbage, a truncated tail) returns None, and the caller uses the general parser.
    """
    out: list[tuple[int, bytes]] = []
    n = len(data)
    off = 0
    while off < n:
        if n - off < _V2_HEADER_LEN + _V2_CRC_LEN or data[off] != _V2_MARKER:
            return None
        end = off + _V2_HEADER_LEN + data[off + 1] + _V2_CRC_LEN
        if data[off + 2] & _V2_SIGNED:
            end += _V2_SIGNATURE_LEN
        if end > n:
            return None
        out.append((data[off + 7] | (data[off + 8] << 8) | (data[off + 9] << 16), data[off:end]))
        off = end
    return out


class MavlinkCodec:
    """Encoder and per-datagram decoder for one local identity (system id, component id)."""

    __slots__ = ("_mav", "stats")

    def __init__(self, system_id: int, component_id: int) -> None:
        if not (0 <= system_id <= 255 and 0 <= component_id <= 255):
            raise ValueError(f"system/component id out of range: {system_id}/{component_id}")
        self._mav = mavlink2.MAVLink(None, srcSystem=system_id, srcComponent=component_id)
        self._mav.robust_parsing = True
        self.stats = CodecStats()

    @property
    def system_id(self) -> int:
        """Local system id stamped on encoded messages."""
        return int(self._mav.srcSystem)

    @property
    def component_id(self) -> int:
        """Local component id stamped on encoded messages."""
        return int(self._mav.srcComponent)

    @property
    def mav(self) -> mavlink2.MAVLink:
        """The generated pymavlink object, for building messages (``codec.mav.heartbeat_encode(...)``)."""
        return self._mav

    def encode(self, msg: MAVLinkMessage) -> bytes:
        """Pack ``msg`` as a MAVLink 2 frame with the next sequence number."""
        mav = self._mav
        data: bytes = msg.pack(mav)
        mav.seq = (mav.seq + 1) % 256
        self.stats.messages_out += 1
        return data

    def frames(self, data: bytes) -> list[tuple[int, bytes]] | None:
        """:func:`split_frames` of one datagram, counted in the stats when it splits cleanly (a None
        answer is left for :meth:`decode_datagram`, which counts the datagram itself)."""
        out = split_frames(data)
        if out is not None:
            self.stats.datagrams_in += 1
        return out

    def pack(self, spec: FastSpec, values: tuple[Any, ...]) -> bytes:
        """One MAVLink 2 frame of ``spec`` holding ``values`` (flat, wire order), byte-identical to
        ``encode(spec.message(values))``: trailing zero bytes trimmed, next sequence number, CRC extra.

        Raises:
            ValueError: this codec signs outgoing messages (the fast path does not sign; the simulator
                link is unsigned, as PX4's is).
        """
        mav = self._mav
        if mav.signing.sign_outgoing:
            raise ValueError("FastSpec packing does not sign; use encode() on a signing link")
        payload = spec.payload.pack(*values)
        n = len(payload)
        while n > 1 and payload[n - 1] == 0:
            n -= 1
        msgid = spec.msgid
        head = _V2_HEADER.pack(
            _V2_MARKER, n, 0, 0, mav.seq, mav.srcSystem, mav.srcComponent, msgid & 0xFFFF, msgid >> 16
        )
        body = head + payload[:n]
        mav.seq = (mav.seq + 1) % 256
        self.stats.messages_out += 1
        return body + _CRC.pack(_x25(body[1:] + bytes((spec.crc_extra,))))

    def unpack(self, spec: FastSpec, frame: bytes) -> tuple[Any, ...] | None:
        """Flat wire-order values of one unsigned MAVLink 2 frame of ``spec``; None (counted as a bad
        frame) when its length, id or CRC is wrong. A signed frame returns None uncounted: decode it
        with :meth:`decode_frame`, which checks signatures."""
        stats = self.stats
        stats.messages_in += 1
        if frame[2] & _V2_SIGNED:
            stats.messages_in -= 1
            return None
        plen = frame[1]
        size = spec.payload.size
        if (
            len(frame) != _V2_HEADER_LEN + plen + _V2_CRC_LEN
            or plen > size
            or (frame[7] | (frame[8] << 8) | (frame[9] << 16)) != spec.msgid
            or _CRC.unpack_from(frame, _V2_HEADER_LEN + plen)[0]
            != _x25(frame[1 : _V2_HEADER_LEN + plen] + bytes((spec.crc_extra,)))
        ):
            stats.messages_in -= 1
            stats.bad_frames += 1
            stats.bad_datagrams += 1
            return None
        payload = frame[_V2_HEADER_LEN : _V2_HEADER_LEN + plen]
        if plen < size:  # MAVLink 2 trims trailing zeros: put them back
            payload += bytes(size - plen)
        return spec.payload.unpack(payload)

    def _reject(self, kind: str, frames: int = 1) -> None:
        stats = self.stats
        stats.bad_frames += frames
        stats.by_kind[kind] = stats.by_kind.get(kind, 0) + frames

    @staticmethod
    def _refusal(msg: MAVLinkMessage) -> str | None:
        """Why a decoded ``msg`` must never be dispatched, or None: an unknown id (pymavlink decodes
        those without a CRC check), a sender id of 0, an incompatibility flag we do not know (the
        spec says: drop the frame)."""
        if isinstance(msg, mavlink2.MAVLink_unknown):
            return "unknown_id"
        if msg.get_srcSystem() == 0 or msg.get_srcComponent() == 0:
            return "zero_source"
        if msg.get_header().incompat_flags & ~_V2_SIGNED:
            return "incompat_flags"
        return None

    def _screen(self, msg: MAVLinkMessage) -> MAVLinkMessage | None:
        """``msg``, or None (counted) when it must not be dispatched (:meth:`_refusal`)."""
        kind = self._refusal(msg)
        if kind is None:
            return msg
        self._reject(kind)
        return None

    def foreign_heartbeat(self, data: bytes) -> bool:
        """True (counted as one message in) when ``data`` is one clean, unsigned MAVLink 2 HEARTBEAT
        from a sender that is not a ground station (another vehicle, a companion, a camera): nothing
        in the vehicle acts on those (only a ground station's HEARTBEAT keeps the data link), so the
        ground link need not build a message for it. A flood of them (``safety-and-security.md`` A7)
        then costs a CRC check each instead of a full decode. Anything else, a malformed HEARTBEAT
        included, is False and left to :meth:`decode_datagram`, which decodes and counts it."""
        plen = len(data) - _V2_HEADER_LEN - _V2_CRC_LEN
        if (
            plen < 5  # type is payload byte 4
            or plen > _HEARTBEAT_LEN
            or data[0] != _V2_MARKER
            or data[1] != plen
            or data[2] != 0  # no incompatibility flag: unsigned, nothing unknown
            or data[5] == 0
            or data[6] == 0
            or data[7] | data[8] | data[9]  # msgid 0
            or data[_V2_HEADER_LEN + 4] == mavlink2.MAV_TYPE_GCS
            or _CRC.unpack_from(data, _V2_HEADER_LEN + plen)[0]
            != _x25(data[1 : _V2_HEADER_LEN + plen] + _HB_EXTRA)
        ):
            return False
        stats = self.stats
        stats.datagrams_in += 1
        stats.messages_in += 1
        return True

    def decode_frame(self, frame: bytes) -> MAVLinkMessage | None:
        """One whole MAVLink 2 frame through pymavlink's decoder (CRC, signature); None if undecodable
        or not to be dispatched (:meth:`_screen`)."""
        try:
            msg = self._mav.decode(bytearray(frame))
        except Exception as exc:  # pymavlink raises assorted error types on hostile input
            self.stats.bad_datagrams += 1
            self._reject(reject_kind(str(exc)))
            return None
        screened = self._screen(msg)
        if screened is None:
            self.stats.bad_datagrams += 1
            return None
        self.stats.messages_in += 1
        return screened

    def decode_datagram(self, data: bytes) -> list[MAVLinkMessage]:
        """All valid messages in one datagram, in order; anything undecodable is counted and skipped."""
        mav = self._mav
        stats = self.stats
        stats.datagrams_in += 1
        if _single_v2_frame(data):
            # the common case (one MAVLink 2 frame per datagram): pymavlink's frame decoder directly,
            # without the byte-stream reassembly of parse_buffer; it still checks CRC and signature
            try:
                msg = mav.decode(bytearray(data))
            except Exception as exc:  # pymavlink raises assorted error types on hostile input
                stats.bad_datagrams += 1
                self._reject(reject_kind(str(exc)))
                return []
            if self._screen(msg) is None:
                stats.bad_datagrams += 1
                return []
            stats.messages_in += 1
            return [msg]
        if mav.signing.secret_key is not None:
            # signing on: only whole MAVLink 2 frames (MAVLink 1 cannot be signed: a downgrade)
            frames = split_frames(data)
            if frames is None:
                stats.bad_datagrams += 1
                self._reject("mavlink1" if data[:1] == b"\xfe" else "prefix")
                return []
            return [m for m in (self.decode_frame(f) for _, f in frames) if m is not None]
        # one datagram, one parse: a partial frame left by the previous datagram is discarded
        mav.buf = bytearray()
        mav.buf_index = 0
        mav.expected_length = HEADER_LEN_V1 + 2
        mav.have_prefix_error = False
        out: list[MAVLinkMessage] = []
        reasons: list[str] = []
        try:
            parsed = mav.parse_buffer(data) or []
        except Exception as exc:  # pymavlink raises assorted error types on hostile input
            parsed = []
            reasons.append(reject_kind(str(exc)))
        for msg in parsed:
            if isinstance(msg, mavlink2.MAVLink_bad_data):
                reasons.append(reject_kind(str(msg.reason)))
            elif (kind := self._refusal(msg)) is not None:
                reasons.append(kind)
            else:
                out.append(msg)
        if mav.buf_len() > 0:  # a truncated frame at the end of the datagram
            reasons.append("length")
        if reasons:
            # one corrupted stretch of a datagram makes several pieces in pymavlink's parser (a wrong
            # length leaves the rest unframed, re-synchronised on a stray 0xFD): counted once, by
            # its first reason
            self._reject(reasons[0])
            stats.bad_datagrams += 1
        stats.messages_in += len(out)
        return out
