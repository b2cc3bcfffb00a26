"""Sans-I/O MAVLink 2 codec over pymavlink's generated ``MAVLink`` class.

No sockets and no ``mavutil`` here: bytes in, messages out, and messages in, bytes out. The link
modules move the bytes. Each datagram is parsed on its own (the parser is reset first), so a truncated
or malformed datagram can never swallow the start of the next one; what cannot be decoded is counted
and dropped.
"""

from __future__ import annotations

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
        bad_frames: undecodable frames (bad prefix, CRC, length, unknown id).
        messages_out: messages encoded.
    """

    datagrams_in: int = 0
    messages_in: int = 0
    bad_datagrams: int = 0
    bad_frames: int = 0
    messages_out: int = 0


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


def peek_msgid(data: bytes) -> int | None:
    """Message id of a datagram holding exactly one MAVLink 2 frame, without decoding (None otherwise).

    Lets a link skip decoding messages nobody reads right now (they are decoded when read).
    """
    if not _single_v2_frame(data):
        return None
    return data[7] | (data[8] << 8) | (data[9] << 16)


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
            except Exception:  # pymavlink raises assorted error types on hostile input
                stats.bad_datagrams += 1
                stats.bad_frames += 1
                return []
            stats.messages_in += 1
            return [msg]
        # one datagram, one parse: a partial frame left by the previous datagram is discarded
        mav.buf = bytearray()
        mav.buf_index = 0
        mav.expected_length = HEADER_LEN_V1 + 2
        mav.have_prefix_error = False
        out: list[MAVLinkMessage] = []
        bad = 0
        try:
            parsed = mav.parse_buffer(data) or []
        except Exception:  # pymavlink raises assorted error types on hostile input
            parsed = []
            bad += 1
        for msg in parsed:
            if isinstance(msg, mavlink2.MAVLink_bad_data):
                bad += 1
            else:
                out.append(msg)
        if mav.buf_len() > 0:  # a truncated frame at the end of the datagram
            bad += 1
        if bad:
            stats.bad_datagrams += 1
            stats.bad_frames += bad
        stats.messages_in += len(out)
        return out
