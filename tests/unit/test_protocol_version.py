"""PROTOCOL_VERSION (message 300): definition, wire format, and the vehicle answering both requests.

The class in :mod:`autopilot.mavlink.protocol_version` is checked against the class pymavlink's own
generator (``mavparse`` + ``mavgen_python``) emits for the common.xml definition, its CRC extra
against the official C headers (217), and its frames against pymavlink's generated parser and an
independent framing (header + payload + CRC-16/MCRF4XX with the CRC extra, ``tests/protocol_version_wire``).
The vehicle is driven sans-I/O (a :class:`VehicleService` fed frames decoded by its own codec); the real
processes over UDP answer the same requests in ``tests/sitl/test_protocol_version_udp.py``.
"""

from __future__ import annotations

import importlib.util
import inspect
import math
import struct
from dataclasses import dataclass
from types import ModuleType
from typing import Any

import pytest
from pymavlink.dialects.v20 import common as mavlink2
from pymavlink.generator import mavgen_python, mavparse

from autopilot.mavlink import protocol_version as pv
from autopilot.mavlink.codec import MavlinkCodec, MAVLinkMessage
from autopilot.mavlink.service import Address, Outgoing
from autopilot.mavlink.vehicle import VehicleService
from autopilot.nav.navigator import Navigator
from autopilot.params import ParamStore
from tests.protocol_version_wire import (
    CRC_EXTRA_C_HEADERS,
    PAYLOAD_LEN_C_HEADERS,
    expected_frame,
    fields_of,
    mcrf4xx,
)

NAN = math.nan
GCS_SYS, GCS_COMP = 255, 190
GCS_ADDR: Address = ("127.0.0.1", 14550)
VEHICLE = (1, 1)

# The message as common.xml defines it (descriptions shortened), for pymavlink's generator.
_XML = """<?xml version="1.0"?>
<mavlink>
  <version>3</version>
  <dialect>0</dialect>
  <messages>
    <message id="300" name="PROTOCOL_VERSION">
      <description>Version and capability of protocol version.</description>
      <field type="uint16_t" name="version">Currently active MAVLink version number * 100</field>
      <field type="uint16_t" name="min_version">Minimum MAVLink version supported</field>
      <field type="uint16_t" name="max_version">Maximum MAVLink version supported</field>
      <field type="uint8_t[8]" name="spec_version_hash">The first 8 bytes of the git hash.</field>
      <field type="uint8_t[8]" name="library_version_hash">The first 8 bytes of the git hash.</field>
    </message>
  </messages>
</mavlink>
"""

_LAYOUT = (
    "id", "msgname", "fieldnames", "ordered_fieldnames", "fieldtypes", "fielddisplays_by_name",
    "fieldenums_by_name", "fieldunits_by_name", "native_format", "orders", "lengths", "array_lengths",
    "crc_extra", "instance_field", "instance_offset",
)  # fmt: skip


SAMPLE = (0x1234, 0xBEEF, 0x00C8, [1, 2, 3, 4, 5, 6, 7, 0xFF], [0x11, 0, 0x33, 0, 0x55, 0, 0x77, 0x88])


# --- the definition -----------------------------------------------------------------------------------


def test_crc_extra_by_pymavlinks_generator_is_the_c_headers_217() -> None:
    assert pv.compute_crc_extra() == CRC_EXTRA_C_HEADERS
    assert pv.MAVLink_protocol_version_message.crc_extra == CRC_EXTRA_C_HEADERS
    # the algorithm of mavparse.message_checksum spelled out: CRC-16/MCRF4XX over the name, then type,
    # name and array length of each wire-ordered field, folded to one byte
    seed = b"PROTOCOL_VERSION "
    for ctype, name, length in (
        ("uint16_t", "version", 0),
        ("uint16_t", "min_version", 0),
        ("uint16_t", "max_version", 0),
        ("uint8_t", "spec_version_hash", 8),
        ("uint8_t", "library_version_hash", 8),
    ):
        seed += f"{ctype} {name} ".encode("ascii") + (bytes((length,)) if length else b"")
    crc = mcrf4xx(seed)
    assert crc == int(mavlink2.x25crc(seed).crc)
    assert (crc & 0xFF) ^ (crc >> 8) == CRC_EXTRA_C_HEADERS


def test_wire_order_is_sorted_by_type_size() -> None:
    msg = pv.definition()
    assert [f.name for f in msg.ordered_fields] == [
        "version", "min_version", "max_version", "spec_version_hash", "library_version_hash",
    ]  # fmt: skip
    assert sum(f.wire_length for f in msg.ordered_fields) == PAYLOAD_LEN_C_HEADERS
    assert pv.MAVLink_protocol_version_message.unpacker.size == PAYLOAD_LEN_C_HEADERS


@pytest.fixture(scope="module")
def generated(tmp_path_factory: pytest.TempPathFactory) -> ModuleType:
    """The Python dialect pymavlink's generator writes for the PROTOCOL_VERSION definition."""
    out = tmp_path_factory.mktemp("pv_dialect")
    xml_path = out / "protocol_version.xml"
    xml_path.write_text(_XML, encoding="utf-8")
    xml = mavparse.MAVXML(str(xml_path), mavparse.PROTOCOL_2_0)
    assert xml.message_crcs == {300: CRC_EXTRA_C_HEADERS}
    assert xml.message_lengths == {300: PAYLOAD_LEN_C_HEADERS}
    mavgen_python.generate(str(out / "pv_dialect"), [xml])
    spec = importlib.util.spec_from_file_location("pv_dialect", out / "pv_dialect.py")
    assert spec is not None
    assert spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_class_matches_what_pymavlinks_generator_emits(generated: ModuleType) -> None:
    ref = generated.MAVLink_protocol_version_message
    ours = pv.MAVLink_protocol_version_message
    assert generated.mavlink_map == {300: ref}
    assert generated.MAVLINK_MSG_ID_PROTOCOL_VERSION == pv.MAVLINK_MSG_ID_PROTOCOL_VERSION
    for attr in _LAYOUT:
        assert getattr(ours, attr) == getattr(ref, attr), attr
    assert ours.unpacker.format == ref.unpacker.format
    assert list(inspect.signature(ours).parameters) == list(inspect.signature(ref).parameters)
    assert ours.__name__ == ref.__name__
    # the deprecated ``name`` alias of ``msgname``, as on generated classes (reading it logs a warning)
    assert isinstance(vars(ours)["name"], mavlink2.mavlink_msg_deprecated_name_property)
    assert type(vars(ref)["name"]).__name__ == "mavlink_msg_deprecated_name_property"
    # byte-identical frames for the same values, ids, sequence number (and signing key)
    for key in (None, bytes(range(32))):
        mav_ref = generated.MAVLink(None, srcSystem=7, srcComponent=42)
        mav_ours = mavlink2.MAVLink(None, srcSystem=7, srcComponent=42)
        for mav in (mav_ref, mav_ours):
            mav.seq = 99
            if key is not None:
                mav.signing.secret_key = key
                mav.signing.sign_outgoing = True
                mav.signing.timestamp = 1_000
        assert ours(*SAMPLE).pack(mav_ours) == mav_ref.protocol_version_encode(*SAMPLE).pack(mav_ref)


# --- registration and the builder ---------------------------------------------------------------------


def test_register_is_idempotent() -> None:
    pv.register()  # (the vehicle module did it at import)
    before = dict(mavlink2.mavlink_map)
    pv.register()
    pv.register()
    assert mavlink2.mavlink_map == before
    assert mavlink2.mavlink_map[300] is pv.MAVLink_protocol_version_message
    assert mavlink2.MAVLINK_MSG_ID_PROTOCOL_VERSION == 300


def test_register_keeps_a_compatible_generated_class_and_refuses_a_different_one(
    monkeypatch: pytest.MonkeyPatch, generated: ModuleType
) -> None:
    ref = generated.MAVLink_protocol_version_message
    monkeypatch.setitem(mavlink2.mavlink_map, 300, ref)
    pv.register()
    assert mavlink2.mavlink_map[300] is ref

    class Other:
        crc_extra = 1
        unpacker = struct.Struct("<I")

    monkeypatch.setitem(mavlink2.mavlink_map, 300, Other)
    with pytest.raises(RuntimeError, match="message 300"):
        pv.register()


def test_builder_says_mavlink2_with_zero_hashes() -> None:
    msg = pv.protocol_version_message()
    assert msg.get_type() == "PROTOCOL_VERSION"
    assert msg.get_msgId() == 300
    assert fields_of(msg) == (200, 100, 200, [0] * 8, [0] * 8)


# --- the wire ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "fields", [SAMPLE, fields_of(pv.protocol_version_message()), (0, 0, 0, [0] * 8, [0] * 8)]
)
def test_frames_match_an_independent_framing_and_decode_with_pymavlinks_parser(
    fields: tuple[int, int, int, list[int], list[int]],
) -> None:
    tx = MavlinkCodec(3, 1)
    tx.mav.seq = 250
    frame = tx.encode(pv.MAVLink_protocol_version_message(*fields))
    assert frame == expected_frame(250, 3, 1, fields)
    assert struct.unpack("<H", frame[-2:])[0] == int(mavlink2.x25crc(frame[1:-2] + bytes((217,))).crc)
    # pymavlink's generated parser: the frame decoder and the byte-stream parser (one byte at a time)
    rx = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)
    decoded = rx.decode(bytearray(frame))
    assert isinstance(decoded, pv.MAVLink_protocol_version_message)
    assert fields_of(decoded) == fields
    assert (decoded.get_srcSystem(), decoded.get_srcComponent(), decoded.get_seq()) == (3, 1, 250)
    stream = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)
    parsed = [m for b in frame if (m := stream.parse_char(bytes((b,)))) is not None]
    assert [m.get_type() for m in parsed] == ["PROTOCOL_VERSION"]
    assert fields_of(parsed[0]) == fields
    assert MavlinkCodec(255, 190).decode_datagram(frame + frame)[1].version == fields[0]


def test_a_corrupted_frame_is_refused_by_the_crc() -> None:
    frame = bytearray(MavlinkCodec(1, 1).encode(pv.protocol_version_message()))
    frame[10] ^= 0x01  # first payload byte
    codec = MavlinkCodec(255, 190)
    assert codec.decode_datagram(bytes(frame)) == []
    assert codec.stats.bad_frames == 1


# --- the vehicle, sans-I/O ---------------------------------------------------------------------------------


@dataclass
class Bench:
    """A VehicleService with a fresh navigator; the GCS codec encodes requests and decodes replies."""

    service: VehicleService
    vehicle: MavlinkCodec
    gcs: MavlinkCodec
    now_us: int = 1_000_000

    def request(self, msg: MAVLinkMessage) -> list[tuple[MAVLinkMessage, Address | None]]:
        """``msg`` over the wire to the service; its replies over the wire back, with their addresses."""
        (received,) = self.vehicle.decode_datagram(self.gcs.encode(msg))
        self.now_us += 2_000_000  # beyond the retransmission window: every request is new
        out: list[Outgoing] = self.service.handle(received, GCS_ADDR, self.now_us)
        replies = []
        for o in out:
            (back,) = self.gcs.decode_datagram(self.vehicle.encode(o.msg))
            replies.append((back, o.to))
        return replies

    def command_long(self, command: int, *params: float) -> list[tuple[MAVLinkMessage, Address | None]]:
        p = (*params, *([0.0] * (7 - len(params))))
        return self.request(self.gcs.mav.command_long_encode(*VEHICLE, command, 0, *p))


def _no_snapshot() -> Any:
    raise AssertionError("answering PROTOCOL_VERSION needs no telemetry snapshot")


@pytest.fixture
def bench() -> Bench:
    vehicle = MavlinkCodec(*VEHICLE)
    service = VehicleService(
        vehicle,
        system_id=VEHICLE[0],
        navigator=Navigator(ParamStore()),
        snapshot=_no_snapshot,
        state=lambda: None,
        clock_us=lambda: 0,
    )
    return Bench(service, vehicle, MavlinkCodec(GCS_SYS, GCS_COMP))


def assert_ack_then_protocol_version(
    replies: list[tuple[MAVLinkMessage, Address | None]], command: int
) -> None:
    assert [m.get_type() for m, _ in replies] == ["COMMAND_ACK", "PROTOCOL_VERSION"], replies
    assert all(to == GCS_ADDR for _, to in replies), "replies go to the sender only"
    ack, version = replies[0][0], replies[1][0]
    assert (ack.command, ack.result) == (command, mavlink2.MAV_RESULT_ACCEPTED)
    assert (ack.target_system, ack.target_component) == (GCS_SYS, GCS_COMP)
    assert fields_of(version) == (200, 100, 200, [0] * 8, [0] * 8)
    assert (version.get_srcSystem(), version.get_srcComponent()) == VEHICLE


def test_service_answers_request_protocol_version(bench: Bench) -> None:
    replies = bench.command_long(mavlink2.MAV_CMD_REQUEST_PROTOCOL_VERSION, 1)
    assert_ack_then_protocol_version(replies, mavlink2.MAV_CMD_REQUEST_PROTOCOL_VERSION)
    # as COMMAND_INT too
    cmd = mavlink2.MAV_CMD_REQUEST_PROTOCOL_VERSION
    msg = bench.gcs.mav.command_int_encode(*VEHICLE, 0, cmd, 0, 0, 1, 0, 0, 0, 0, 0, 0)
    assert_ack_then_protocol_version(bench.request(msg), cmd)


def test_service_answers_request_message_300(bench: Bench) -> None:
    # unused params 2-6 NaN and response target 0, as MAVSDK and QGC send them
    replies = bench.command_long(mavlink2.MAV_CMD_REQUEST_MESSAGE, 300, NAN, NAN, NAN, NAN, NAN, 0)
    assert_ack_then_protocol_version(replies, mavlink2.MAV_CMD_REQUEST_MESSAGE)


@pytest.mark.parametrize("param1", [0.0, 2.0, -1.0, NAN, math.inf])
def test_service_denies_request_protocol_version_without_param1_1(bench: Bench, param1: float) -> None:
    replies = bench.command_long(mavlink2.MAV_CMD_REQUEST_PROTOCOL_VERSION, param1)
    assert [m.get_type() for m, _ in replies] == ["COMMAND_ACK", "STATUSTEXT"], replies
    assert replies[0][0].result == mavlink2.MAV_RESULT_DENIED
    assert replies[1][0].severity == mavlink2.MAV_SEVERITY_WARNING
    assert "param1 must be 1" in replies[1][0].text


def test_service_retransmission_repeats_only_the_ack(bench: Bench) -> None:
    request = bench.gcs.mav.command_long_encode(
        *VEHICLE, mavlink2.MAV_CMD_REQUEST_PROTOCOL_VERSION, 0, 1, 0, 0, 0, 0, 0, 0
    )
    (first,) = bench.vehicle.decode_datagram(bench.gcs.encode(request))
    assert [o.msg.get_type() for o in bench.service.handle(first, GCS_ADDR, 5_000_000)] == [
        "COMMAND_ACK", "PROTOCOL_VERSION",
    ]  # fmt: skip
    (again,) = bench.vehicle.decode_datagram(bench.gcs.encode(request))
    repeat = bench.service.handle(again, GCS_ADDR, 5_500_000)
    assert [(o.msg.get_type(), o.msg.result) for o in repeat] == [("COMMAND_ACK", 0)]
