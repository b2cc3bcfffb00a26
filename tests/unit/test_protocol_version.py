"""PROTOCOL_VERSION (message 300): definition, wire format, and the vehicle answering both requests.

The class in :mod:`autopilot.mavlink.protocol_version` is checked against the class pymavlink's own
generator (``mavparse`` + ``mavgen_python``) emits for the common.xml definition, its CRC extra
against the official C headers (217), and its frames against pymavlink's generated parser and an
independent framing (header + payload + CRC-16/MCRF4XX with the CRC extra). The vehicle is driven
both sans-I/O (a :class:`VehicleService` fed frames decoded by its own codec) and as the real
processes over UDP on 127.0.0.1 (plant + autopilot, as ``tests/sitl/test_bad_input.py`` does: waits by
condition with socket timeouts, a PING sentinel after each request, no sleeps).
"""

from __future__ import annotations

import importlib.util
import inspect
import math
import socket
import struct
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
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
from sitl.supervisor import Child
from tests.sitl.procs import start_autopilot, start_plant

NAN = math.nan
CRC_EXTRA_C_HEADERS = 217  # MAVLINK_MSG_ID_PROTOCOL_VERSION_CRC in the official C library
PAYLOAD_LEN_C_HEADERS = 22  # MAVLINK_MSG_ID_PROTOCOL_VERSION_LEN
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


# --- the vehicle, real processes over UDP -------------------------------------------------------------------


class Gcs:
    """A raw-MAVLink ground station (255/190) on a UDP socket; every exchange ends on a PING sentinel."""

    def __init__(self, port: int) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.vehicle = ("127.0.0.1", port)
        self.codec = MavlinkCodec(GCS_SYS, GCS_COMP)
        self.mav = self.codec.mav
        self._ping_seq = 0

    def close(self) -> None:
        self.sock.close()

    def _drain(self) -> None:
        self.sock.setblocking(False)
        try:
            while True:
                try:
                    self.sock.recv(65535)
                except BlockingIOError:
                    return
        finally:
            self.sock.setblocking(True)

    def exchange(self, msg: MAVLinkMessage, timeout_s: float = 5.0) -> list[tuple[MAVLinkMessage, bytes]]:
        """Send ``msg`` then a PING (target 0/0); what the vehicle sent us until the PING came back, each
        message with its datagram (one frame per datagram)."""
        self._drain()
        self.sock.sendto(self.codec.encode(msg), self.vehicle)
        self._ping_seq += 1
        seq = self._ping_seq
        self.sock.sendto(self.codec.encode(self.mav.ping_encode(seq, seq, 0, 0)), self.vehicle)
        out: list[tuple[MAVLinkMessage, bytes]] = []
        deadline = time.monotonic() + timeout_s
        while (remaining := deadline - time.monotonic()) > 0:
            self.sock.settimeout(remaining)
            try:
                data = self.sock.recv(65535)
            except TimeoutError:
                break
            for m in self.codec.decode_datagram(data):
                if m.get_srcSystem() != VEHICLE[0]:
                    continue
                if m.get_type() == "PING" and m.seq == seq and m.target_system == GCS_SYS:
                    return out
                out.append((m, data))
        raise AssertionError(f"PING sentinel not answered within {timeout_s} s; got {out[-20:]}")

    def command(self, command: int, *params: float) -> list[tuple[MAVLinkMessage, bytes]]:
        p = (*params, *([0.0] * (7 - len(params))))
        return self.exchange(self.mav.command_long_encode(*VEHICLE, command, 0, *p))


@dataclass
class Sitl:
    plant: Child
    autopilot: Child
    gcs: Gcs


@pytest.fixture(scope="module")
def sitl(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Sitl]:
    out_dir: Path = tmp_path_factory.mktemp("protocol_version")
    plant, port = start_plant(out_dir, "--seed", "5")
    autopilot = start_autopilot(port, out_dir, "--gcs-port", "0", "--api-port", "0")
    gcs: Gcs | None = None
    try:
        _, line = autopilot.wait_line(r"gcs link on 127\.0\.0\.1:\d+", 60.0)
        gcs = Gcs(int(line.split("gcs link on 127.0.0.1:")[1].split(",")[0]))
        gcs.exchange(gcs.mav.heartbeat_encode(mavlink2.MAV_TYPE_GCS, mavlink2.MAV_AUTOPILOT_INVALID, 0, 0, 0))
        yield Sitl(plant, autopilot, gcs)
    finally:
        if gcs is not None:
            gcs.close()
        autopilot.terminate()
        plant.terminate()
        for proc in (autopilot, plant):
            try:
                proc.wait(20.0)
            finally:
                proc.kill()


def _check_sitl_reply(replies: list[tuple[MAVLinkMessage, bytes]], command: int) -> None:
    mine = [
        (m, raw)
        for m, raw in replies
        if m.get_type() == "PROTOCOL_VERSION"
        or (m.get_type() == "COMMAND_ACK" and m.command == command and m.target_system == GCS_SYS)
    ]
    assert [m.get_type() for m, _ in mine] == ["COMMAND_ACK", "PROTOCOL_VERSION"], replies
    ack, (version, raw) = mine[0][0], mine[1]
    assert ack.result == mavlink2.MAV_RESULT_ACCEPTED
    assert (ack.target_system, ack.target_component) == (GCS_SYS, GCS_COMP)
    assert fields_of(version) == (200, 100, 200, [0] * 8, [0] * 8)
    assert raw == expected_frame(version.get_seq(), *VEHICLE, fields_of(version))


@pytest.mark.sitl
def test_real_vehicle_answers_request_protocol_version(sitl: Sitl) -> None:
    cmd = mavlink2.MAV_CMD_REQUEST_PROTOCOL_VERSION
    _check_sitl_reply(sitl.gcs.command(cmd, 1), cmd)
    assert sitl.autopilot.running, sitl.autopilot.text()


@pytest.mark.sitl
def test_real_vehicle_answers_request_message_300(sitl: Sitl) -> None:
    cmd = mavlink2.MAV_CMD_REQUEST_MESSAGE
    _check_sitl_reply(sitl.gcs.command(cmd, 300, NAN, NAN, NAN, NAN, NAN, 0), cmd)
    assert sitl.autopilot.running, sitl.autopilot.text()


@pytest.mark.sitl
def test_real_vehicle_denies_request_protocol_version_with_param1_nan(sitl: Sitl) -> None:
    cmd = mavlink2.MAV_CMD_REQUEST_PROTOCOL_VERSION
    replies = [m for m, _ in sitl.gcs.command(cmd, NAN)]
    acks = [m for m in replies if m.get_type() == "COMMAND_ACK" and m.command == cmd]
    assert [a.result for a in acks] == [mavlink2.MAV_RESULT_DENIED], replies
    assert not [m for m in replies if m.get_type() == "PROTOCOL_VERSION"], replies
