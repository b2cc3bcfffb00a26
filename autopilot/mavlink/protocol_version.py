"""PROTOCOL_VERSION (MAVLink message 300), which pymavlink 2.4.50's generated dialects do not contain.

QGroundControl asks for it on connect (MAV_CMD_REQUEST_PROTOCOL_VERSION, or MAV_CMD_REQUEST_MESSAGE
with param1 = 300) and PX4 answers. :class:`MAVLink_protocol_version_message` is the class
pymavlink's Python generator (``mavgen_python``) emits for the common.xml definition, written out by
hand in the generated layout (the unit tests generate the class from the XML with pymavlink's own
generator and compare every attribute). The CRC extra is not typed in: it is computed at import by
pymavlink's generator code (:func:`pymavlink.generator.mavparse.message_checksum`) from the message
name and the wire-ordered fields; the tests hold it to 217, the value of the official C headers
(``MAVLINK_MSG_ID_PROTOCOL_VERSION_CRC``).

:func:`register` puts the class into the common dialect's ``mavlink_map`` (what pymavlink's
``MAVLink.decode`` / ``parse_buffer`` look message ids up in) and defines
``MAVLINK_MSG_ID_PROTOCOL_VERSION`` there; :mod:`autopilot.mavlink.vehicle` calls it at import.
"""

from __future__ import annotations

import operator
import struct
from collections.abc import Sequence
from typing import Any, ClassVar, Final

from pymavlink.dialects.v20 import common as mavlink2
from pymavlink.generator import mavparse

MAVLINK_MSG_ID_PROTOCOL_VERSION: Final = 300
MSG_NAME: Final = "PROTOCOL_VERSION"
# The common.xml definition: (type, name) in declaration order.
DEFINITION: Final[tuple[tuple[str, str], ...]] = (
    ("uint16_t", "version"),  # MAVLink version × 100 in use (200 for MAVLink 2)
    ("uint16_t", "min_version"),  # lowest MAVLink version supported × 100
    ("uint16_t", "max_version"),  # highest MAVLink version supported × 100
    ("uint8_t[8]", "spec_version_hash"),  # first 8 bytes (binary) of the spec (XML) git hash
    ("uint8_t[8]", "library_version_hash"),  # first 8 bytes (binary) of the library git hash
)
HASH_LEN: Final = 8

MAVLINK_VERSION: Final = 200  # every frame we send is MAVLink 2
MIN_MAVLINK_VERSION: Final = 100
MAX_MAVLINK_VERSION: Final = 200


def definition() -> Any:
    """The message as pymavlink's XML parser (``mavparse.MAVXML``) models it: a ``mavparse.MAVType``
    whose ``ordered_fields`` are the wire order (sorted by type size, largest first, stable; the
    message has no extension fields)."""
    msg = mavparse.MAVType(MSG_NAME, MAVLINK_MSG_ID_PROTOCOL_VERSION, 0)
    for ctype, name in DEFINITION:
        msg.fields.append(mavparse.MAVField(name, ctype, None, None))
        msg.fieldnames.append(name)
    end = msg.base_fields()
    msg.ordered_fields = sorted(msg.fields[:end], key=operator.attrgetter("type_length"), reverse=True)
    msg.ordered_fields.extend(msg.fields[end:])
    return msg


def compute_crc_extra() -> int:
    """CRC extra of the definition, by pymavlink's generator (``mavparse.message_checksum``): X.25 over
    the name and each wire-ordered field's type, name and array length, folded to one byte."""
    return int(mavparse.message_checksum(definition()))


class MAVLink_protocol_version_message(mavlink2.MAVLink_message):  # type: ignore[misc]  # noqa: N801
    """Version and capability of protocol version (common.xml): requested with MAV_CMD_REQUEST_MESSAGE
    or MAV_CMD_REQUEST_PROTOCOL_VERSION, part of the handshake that settles which MAVLink version a
    network uses. Every node should answer a request for it.
    """

    id = MAVLINK_MSG_ID_PROTOCOL_VERSION
    msgname = MSG_NAME
    fieldnames: ClassVar[list[str]] = [
        "version", "min_version", "max_version", "spec_version_hash", "library_version_hash"
    ]  # fmt: skip
    ordered_fieldnames: ClassVar[list[str]] = [
        "version", "min_version", "max_version", "spec_version_hash", "library_version_hash"
    ]  # fmt: skip
    fieldtypes: ClassVar[list[str]] = ["uint16_t", "uint16_t", "uint16_t", "uint8_t", "uint8_t"]
    fielddisplays_by_name: ClassVar[dict[str, str]] = {}
    fieldenums_by_name: ClassVar[dict[str, str]] = {}
    fieldunits_by_name: ClassVar[dict[str, str]] = {}
    native_format = bytearray(b"<HHHBB")
    orders: ClassVar[list[int]] = [0, 1, 2, 3, 4]  # wire position of each declared field
    lengths: ClassVar[list[int]] = [1, 1, 1, 8, 8]  # elements of each wire-order field
    array_lengths: ClassVar[list[int]] = [0, 0, 0, 8, 8]  # array length of each wire-order field (0: scalar)
    crc_extra = compute_crc_extra()
    unpacker = struct.Struct("<HHH8B8B")
    instance_field = None
    instance_offset = -1

    def __init__(
        self,
        version: int,
        min_version: int,
        max_version: int,
        spec_version_hash: Sequence[int],
        library_version_hash: Sequence[int],
    ) -> None:
        """Fields in declaration order (as the generated constructors and ``MAVLink.decode`` call it)."""
        cls = MAVLink_protocol_version_message
        mavlink2.MAVLink_message.__init__(self, cls.id, cls.msgname)
        self._fieldnames = cls.fieldnames
        self._instance_field = cls.instance_field
        self._instance_offset = cls.instance_offset
        self.version = version
        self.min_version = min_version
        self.max_version = max_version
        self.spec_version_hash = spec_version_hash
        self.library_version_hash = library_version_hash

    def pack(self, mav: Any, force_mavlink1: bool = False) -> bytes:
        """The frame for ``mav`` (its sequence number, ids and signing), as pymavlink packs messages."""
        spec, lib = self.spec_version_hash, self.library_version_hash
        payload = self.unpacker.pack(
            self.version, self.min_version, self.max_version, *spec[:HASH_LEN], *lib[:HASH_LEN]
        )
        packed: bytes = self._pack(mav, self.crc_extra, payload, force_mavlink1=force_mavlink1)
        return packed


# the deprecated ``name`` alias of ``msgname`` that generated classes carry (set with setattr there too,
# out of mypy's view)
setattr(MAVLink_protocol_version_message, "name", mavlink2.mavlink_msg_deprecated_name_property())  # noqa: B010


def register() -> None:
    """Teach pymavlink's common dialect message 300 (idempotent; safe to call at every import).

    Sets ``mavlink_map[300]`` (the table ``MAVLink.decode`` looks ids up in) and the
    ``MAVLINK_MSG_ID_PROTOCOL_VERSION`` constant. A pymavlink whose dialect already has message 300
    keeps its own class, provided it has the same wire layout.

    Raises:
        RuntimeError: the dialect defines message 300 with a different CRC extra or payload layout.
    """
    known = mavlink2.mavlink_map.get(MAVLINK_MSG_ID_PROTOCOL_VERSION)
    ours = MAVLink_protocol_version_message
    if known is not None and known is not ours:
        if (known.crc_extra, known.unpacker.format) != (ours.crc_extra, ours.unpacker.format):
            raise RuntimeError(
                f"pymavlink defines message 300 as {known.__name__} with CRC extra {known.crc_extra} "
                f"and payload {known.unpacker.format}, not PROTOCOL_VERSION ({ours.crc_extra}, "
                f"{ours.unpacker.format})"
            )
    else:
        mavlink2.mavlink_map[MAVLINK_MSG_ID_PROTOCOL_VERSION] = ours
    mavlink2.MAVLINK_MSG_ID_PROTOCOL_VERSION = MAVLINK_MSG_ID_PROTOCOL_VERSION


def protocol_version_message() -> MAVLink_protocol_version_message:
    """PROTOCOL_VERSION as this vehicle sends it: MAVLink 2 in use, 1.0 to 2.0 supported, zero hashes.

    No git hash of the MAVLink spec or library is known to us (pymavlink does not record the
    definitions' commit), so both hashes are zero. PX4 leaves ``spec_version_hash`` zero too and puts
    the git hash of its MAVLink submodule in ``library_version_hash``.
    """
    zeros = [0] * HASH_LEN
    return MAVLink_protocol_version_message(
        MAVLINK_VERSION, MIN_MAVLINK_VERSION, MAX_MAVLINK_VERSION, zeros, list(zeros)
    )
