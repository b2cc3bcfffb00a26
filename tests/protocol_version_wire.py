"""PROTOCOL_VERSION (message 300) on the wire, from the specification alone: shared by the unit tests of
the definition (``tests/unit/test_protocol_version.py``) and the real vehicle's over UDP
(``tests/sitl/test_protocol_version_udp.py``)."""

from __future__ import annotations

import struct

from autopilot.mavlink.codec import MAVLinkMessage

CRC_EXTRA_C_HEADERS = 217  # MAVLINK_MSG_ID_PROTOCOL_VERSION_CRC in the official C library
PAYLOAD_LEN_C_HEADERS = 22  # MAVLINK_MSG_ID_PROTOCOL_VERSION_LEN


def mcrf4xx(data: bytes) -> int:
    """CRC-16/MCRF4XX (MAVLink's "X.25"), bit by bit, independent of pymavlink."""
    crc = 0xFFFF
    for byte in data:
        crc ^= byte
        for _ in range(8):
            crc = (crc >> 1) ^ 0x8408 if crc & 1 else crc >> 1
    return crc


def expected_frame(
    seq: int, sysid: int, compid: int, fields: tuple[int, int, int, list[int], list[int]]
) -> bytes:
    """A PROTOCOL_VERSION MAVLink 2 frame from the spec alone: 3 × uint16 then 2 × uint8[8], trailing
    zero bytes of the payload trimmed (at least one byte kept), CRC over header[1:] + payload + 217."""
    version, lo, hi, spec, lib = fields
    payload = struct.pack("<3H", version, lo, hi) + bytes(spec) + bytes(lib)
    assert len(payload) == PAYLOAD_LEN_C_HEADERS
    payload = payload.rstrip(b"\x00") or payload[:1]
    header = bytes((0xFD, len(payload), 0, 0, seq, sysid, compid)) + (300).to_bytes(3, "little")
    body = header + payload
    return body + struct.pack("<H", mcrf4xx(body[1:] + bytes((CRC_EXTRA_C_HEADERS,))))


def fields_of(msg: MAVLinkMessage) -> tuple[int, int, int, list[int], list[int]]:
    return (
        msg.version,
        msg.min_version,
        msg.max_version,
        list(msg.spec_version_hash),
        list(msg.library_version_hash),
    )
