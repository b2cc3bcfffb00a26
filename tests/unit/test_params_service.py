"""The MAVLink parameter protocol and MAVLink FTP NAK, driven by real pymavlink frames; persistence.

A second :class:`MavlinkCodec` plays the GCS (sys 255 / comp 190): every request is encoded to bytes
and decoded by the vehicle's codec before it reaches the service, and every reply is encoded by the
vehicle's codec and decoded by the GCS, so the tests see what a client on the wire would see.
"""

from __future__ import annotations

import math
import os
import struct
import tomllib
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import pytest
from pymavlink import mavparm
from pymavlink.dialects.v20 import common as mavlink2

from autopilot.mavlink.codec import MavlinkCodec, MAVLinkMessage
from autopilot.mavlink.params_service import (
    PARAM_TYPE_INT32,
    PARAM_TYPE_REAL32,
    FtpHeader,
    ParamService,
    decode_param_set,
    float32,
    int_to_param_float,
    param_float_to_int,
)
from autopilot.mavlink.service import Address, Outgoing
from autopilot.params import (
    PARAMS,
    PARAMS_BY_NAME,
    ParamDef,
    ParamError,
    ParamStore,
    ParamType,
    format_params,
    load_params,
    save_params,
)

GCS: Address = ("127.0.0.1", 14550)
OTHER_GCS: Address = ("127.0.0.1", 14551)
GCS_SYS, GCS_COMP = 255, 190
NOW_US = 1_000_000


@dataclass
class Rig:
    """Service under test, its store, the GCS codec, and what the callbacks saw."""

    store: ParamStore
    vehicle: MavlinkCodec
    gcs: MavlinkCodec
    service: ParamService
    changes: list[tuple[str, float]] = field(default_factory=list)
    persists: list[None] = field(default_factory=list)

    def send(self, msg: MAVLinkMessage, sender: Address = GCS) -> list[tuple[MAVLinkMessage, Address | None]]:
        """Encode ``msg`` as the GCS, decode it as the vehicle, hand it to the service, decode the replies."""
        received = self.vehicle.decode_datagram(self.gcs.encode(msg))
        assert len(received) == 1
        return self.wire(self.service.handle(received[0], sender, NOW_US))

    def wire(self, outgoing: list[Outgoing]) -> list[tuple[MAVLinkMessage, Address | None]]:
        """The replies as the GCS decodes them off the wire, with their destinations."""
        out = []
        for o in outgoing:
            decoded = self.gcs.decode_datagram(self.vehicle.encode(o.msg))
            assert len(decoded) == 1
            out.append((decoded[0], o.to))
        return out

    def poll_all(self, limit: int = 1000) -> list[list[tuple[MAVLinkMessage, Address | None]]]:
        """Every non-empty poll batch until the list answer is complete (``limit`` calls at most)."""
        batches = []
        for i in range(limit):
            if not self.service.list_pending:
                break
            batches.append(self.wire(self.service.poll(NOW_US + 10_000 * (i + 1))))
        assert not self.service.list_pending
        return batches

    # --- GCS-side message builders (what MAVSDK / MAVProxy send) ---

    def request_list(self, target: tuple[int, int] = (1, 1)) -> MAVLinkMessage:
        return self.gcs.mav.param_request_list_encode(*target)

    def request_read(self, name: str, index: int = -1, target: tuple[int, int] = (1, 1)) -> MAVLinkMessage:
        return self.gcs.mav.param_request_read_encode(*target, name.encode("ascii"), index)

    def param_set(
        self, name: str, value: float, param_type: int, target: tuple[int, int] = (1, 1)
    ) -> MAVLinkMessage:
        return self.gcs.mav.param_set_encode(*target, name.encode("ascii"), value, param_type)


@pytest.fixture
def rig() -> Rig:
    store = ParamStore()
    vehicle, gcs = MavlinkCodec(1, 1), MavlinkCodec(GCS_SYS, GCS_COMP)
    changes: list[tuple[str, float]] = []
    persists: list[None] = []
    service = ParamService(
        store,
        vehicle,
        system_id=1,
        component_id=1,
        on_change=lambda name, value: changes.append((name, value)),
        persist=lambda: persists.append(None),
        list_batch=7,
    )
    return Rig(store, vehicle, gcs, service, changes, persists)


def f32_bits(value: float) -> bytes:
    return struct.pack("<f", value)


def mavproxy_decode(msg: MAVLinkMessage) -> float:
    """Independent reference: MAVProxy's ``handle_px4_param_value`` (big-endian bytes of the float)."""
    if msg.param_type == mavlink2.MAV_PARAM_TYPE_REAL32:
        return float(msg.param_value)
    assert msg.param_type == mavlink2.MAV_PARAM_TYPE_INT32
    return float(struct.unpack(">i", struct.pack(">f", msg.param_value))[0])


def expected_wire_value(definition: ParamDef, value: float) -> float:
    """What a client decodes for ``value``: the int itself, or the float32 nearest to it."""
    return float(int(value)) if definition.type is ParamType.INT else float32(value)


def only(replies: list[tuple[MAVLinkMessage, Address | None]], kind: str) -> list[MAVLinkMessage]:
    return [m for m, _ in replies if m.get_type() == kind]


# --- byte-wise encoding ----------------------------------------------------------------------------


def test_bytewise_int_encoding_matches_the_wire_observation_and_pymavlink() -> None:
    # mavsdk-vehicle-interface.md §6: set_param_int("SYS_AUTOSTART", 4010) went out as 5.619e-42
    assert int_to_param_float(4010) == pytest.approx(5.619e-42, rel=1e-3)
    for value in (0, 1, 250, 4001, 4010, 9_999_999, -1, -(2**31), 2**31 - 1):
        encoded = int_to_param_float(value)
        # pymavlink's own PX4 encoder (mavparm.MAVParmDict.mavset) packs big-endian: same bits
        assert f32_bits(encoded) == struct.pack("<f", struct.unpack(">f", struct.pack(">i", value))[0])
        assert param_float_to_int(encoded) == value


def test_every_int_parameter_range_is_bytewise_encodable() -> None:
    # building the service checks the table (signalling-NaN patterns would be corrupted in transit)
    ParamService(ParamStore(), MavlinkCodec(1, 1), system_id=1)
    for p in PARAMS:
        if p.type is ParamType.INT:
            for v in (int(p.min), int(p.default), int(p.max)):
                assert param_float_to_int(int_to_param_float(v)) == v


# --- PARAM_REQUEST_LIST ------------------------------------------------------------------------------


def test_list_sends_every_parameter_once_in_index_order_paced_through_poll(rig: Rig) -> None:
    first = rig.send(rig.request_list())
    batches = [first, *rig.poll_all()]
    assert all(1 <= len(b) <= 7 for b in batches)  # list_batch=7: never one 50-message burst
    assert len(batches) == math.ceil(len(PARAMS) / 7)
    values = [(m, to) for b in batches for m, to in b]
    assert {to for _, to in values} == {GCS}
    msgs = [m for m, _ in values]
    assert all(m.get_type() == "PARAM_VALUE" for m in msgs)
    assert [m.param_index for m in msgs] == list(range(len(PARAMS)))
    assert {m.param_count for m in msgs} == {len(PARAMS)}
    assert [m.param_id for m in msgs] == [p.name for p in PARAMS]
    for m, p in zip(msgs, PARAMS, strict=True):
        want_type = PARAM_TYPE_INT32 if p.type is ParamType.INT else PARAM_TYPE_REAL32
        assert m.param_type == want_type, p.name
        assert mavproxy_decode(m) == expected_wire_value(p, p.default), p.name
    sys_autostart = msgs[[p.name for p in PARAMS].index("SYS_AUTOSTART")]
    assert param_float_to_int(sys_autostart.param_value) == 4001
    assert sys_autostart.param_value < 1e-40  # byte-wise, not a C cast to 4001.0
    assert rig.service.poll(NOW_US) == []


def test_list_accepts_broadcast_targets_and_serves_two_peers(rig: Rig) -> None:
    rig.send(rig.request_list(target=(0, 0)), sender=GCS)
    rig.send(rig.request_list(target=(1, 0)), sender=OTHER_GCS)
    polled = [m for b in rig.poll_all() for m in b]
    for peer in (GCS, OTHER_GCS):
        # the first batch went out from handle(); together every peer gets the whole list
        indices = [m.param_index for m, to in polled if to == peer]
        assert len(indices) == len(set(indices))
    assert len(polled) == 2 * len(PARAMS) - 2 * 7


def test_repeated_list_request_restarts_from_index_zero(rig: Rig) -> None:
    rig.send(rig.request_list())
    rig.service.poll(NOW_US)
    again = rig.send(rig.request_list())
    assert [m.param_index for m, _ in again] == list(range(7))
    rest = [m.param_index for b in rig.poll_all() for m, _ in b]
    assert rest == list(range(7, len(PARAMS)))


# --- PARAM_REQUEST_READ ------------------------------------------------------------------------------


def test_read_by_name_and_by_index(rig: Rig) -> None:
    index = [p.name for p in PARAMS].index("MIS_TAKEOFF_ALT")
    (by_name, to), *rest = rig.send(rig.request_read("MIS_TAKEOFF_ALT"))
    assert rest == []
    assert to == GCS
    assert (by_name.param_id, by_name.param_index, by_name.param_count) == (
        "MIS_TAKEOFF_ALT",
        index,
        len(PARAMS),
    )
    assert by_name.param_type == PARAM_TYPE_REAL32
    assert f32_bits(by_name.param_value) == f32_bits(2.5)

    # MAVSDK asks for missing indices with an empty name
    int_index = [p.name for p in PARAMS].index("MAV_SYS_ID")
    [(by_index, _)] = rig.send(rig.request_read("", int_index))
    assert by_index.param_id == "MAV_SYS_ID"
    assert by_index.param_type == PARAM_TYPE_INT32
    assert param_float_to_int(by_index.param_value) == 1
    # with an index ≥ 0 the name is ignored (MAVLink spec)
    [(ignored_name, _)] = rig.send(rig.request_read("MIS_TAKEOFF_ALT", int_index))
    assert ignored_name.param_id == "MAV_SYS_ID"


def test_sixteen_character_names_fill_param_id_without_nul(rig: Rig) -> None:
    sixteen = [p.name for p in PARAMS if len(p.name) == 16]
    assert sixteen  # MPC_Z_VEL_MAX_UP, MPC_ACC_DOWN_MAX, MPC_YAWRAUTO_MAX …
    for name in sixteen:
        [(m, _)] = rig.send(rig.request_read(name))
        assert m.param_id == name
        frame = rig.vehicle.encode(rig.service.param_value(m.param_index))
        # MAVLink 2 header is 10 bytes; PARAM_VALUE payload: value f32, count u16, index u16, id char[16]
        assert frame[10 + 8 : 10 + 24] == name.encode("ascii")


@pytest.mark.parametrize(
    ("name", "index", "text"), [("NO_SUCH_PARAM", -1, "NO_SUCH_PARAM"), ("", 999, "999")]
)
def test_read_of_unknown_parameter_gets_only_a_statustext(rig: Rig, name: str, index: int, text: str) -> None:
    [(m, to)] = rig.send(rig.request_read(name, index))
    assert m.get_type() == "STATUSTEXT"
    assert m.severity == mavlink2.MAV_SEVERITY_WARNING
    assert "unknown parameter" in m.text
    assert text in m.text
    assert to == GCS


# --- PARAM_SET ---------------------------------------------------------------------------------------


def test_set_float_is_stored_as_float32_and_echoed_bit_exactly_to_every_peer(rig: Rig) -> None:
    replies = rig.send(rig.param_set("MPC_XY_CRUISE", 7.3, PARAM_TYPE_REAL32))
    [(echo, to)] = replies
    assert to is None
    assert echo.get_type() == "PARAM_VALUE"
    assert echo.param_id == "MPC_XY_CRUISE"
    assert echo.param_type == PARAM_TYPE_REAL32
    assert f32_bits(echo.param_value) == f32_bits(7.3)  # MAVSDK compares the bits
    assert echo.param_index == [p.name for p in PARAMS].index("MPC_XY_CRUISE")
    assert rig.store.get("MPC_XY_CRUISE") == float32(7.3)
    assert rig.changes == [("MPC_XY_CRUISE", float32(7.3))]
    assert len(rig.persists) == 1
    # a read returns exactly what was set
    [(read, _)] = rig.send(rig.request_read("MPC_XY_CRUISE"))
    assert f32_bits(read.param_value) == f32_bits(7.3)


def test_set_int_bytewise_through_pymavlinks_own_px4_encoder(rig: Rig) -> None:
    class MavsetLink:
        """The two calls ``mavparm.MAVParmDict.mavset`` makes on a connection, wired to the service."""

        def __init__(self) -> None:
            self.sent: list[float] = []
            self.replies: list[MAVLinkMessage] = []

        def param_set_send(self, name: str, value: float, parm_type: int) -> None:
            self.sent.append(value)
            self.replies += [m for m, _ in rig.send(rig.param_set(name, value, parm_type))]

        def recv_match(self, type: str, blocking: bool) -> MAVLinkMessage | None:
            assert (type, blocking) == ("PARAM_VALUE", False)
            return self.replies.pop(0) if self.replies else None

    link = MavsetLink()
    assert mavparm.MAVParmDict().mavset(link, "SYS_AUTOSTART", 4010, retries=1, parm_type=PARAM_TYPE_INT32)
    assert link.sent[0] == pytest.approx(5.619e-42, rel=1e-3)
    assert rig.store.get_int("SYS_AUTOSTART") == 4010
    assert rig.changes == [("SYS_AUTOSTART", 4010.0)]
    # the echo as MAVSDK checks it: same name, same type, identical bits
    [(echo, _)] = rig.send(rig.request_read("SYS_AUTOSTART"))
    assert echo.param_type == PARAM_TYPE_INT32
    assert f32_bits(echo.param_value) == f32_bits(link.sent[0])
    assert mavproxy_decode(echo) == 4010


def test_setting_the_same_value_again_echoes_but_does_not_persist_again(rig: Rig) -> None:
    for _ in range(3):  # MAVSDK resends when an echo is lost
        [(echo, _)] = rig.send(rig.param_set("MIS_TAKEOFF_ALT", 10.0, PARAM_TYPE_REAL32))
        assert echo.param_value == 10.0
    assert rig.changes == [("MIS_TAKEOFF_ALT", 10.0)]
    assert len(rig.persists) == 1


@pytest.mark.parametrize(
    ("name", "value", "param_type", "reason"),
    [
        ("MPC_XY_CRUISE", 50.0, PARAM_TYPE_REAL32, "outside"),
        ("MPC_XY_CRUISE", -1.0, PARAM_TYPE_REAL32, "outside"),
        ("MPC_XY_CRUISE", math.nan, PARAM_TYPE_REAL32, "finite"),
        ("MPC_XY_CRUISE", math.inf, PARAM_TYPE_REAL32, "finite"),
        ("ATT_LAW", int_to_param_float(2), PARAM_TYPE_INT32, "outside"),
        ("MAV_SYS_ID", int_to_param_float(-1), PARAM_TYPE_INT32, "outside"),  # the bits of −1 are a NaN
        ("MPC_XY_CRUISE", int_to_param_float(7), PARAM_TYPE_INT32, "type"),  # INT32 for a float param
        ("SYS_AUTOSTART", 4010.0, PARAM_TYPE_REAL32, "type"),  # a C-cast float for an int param
        ("SYS_AUTOSTART", 4010.0, mavlink2.MAV_PARAM_TYPE_INT16, "type"),
        ("MPC_XY_CRUISE", 7.0, mavlink2.MAV_PARAM_TYPE_REAL64, "type"),
    ],
)
def test_refused_set_keeps_and_echoes_the_old_value_with_a_reason(
    rig: Rig, name: str, value: float, param_type: int, reason: str
) -> None:
    definition = PARAMS_BY_NAME[name]
    before = rig.store.snapshot()
    replies = rig.send(rig.param_set(name, value, param_type))
    assert rig.store.snapshot() == before
    assert rig.changes == []
    assert rig.persists == []
    [echo] = only(replies, "PARAM_VALUE")
    [text] = only(replies, "STATUSTEXT")
    assert {to for _, to in replies} == {GCS}
    assert echo.param_id == name
    assert mavproxy_decode(echo) == expected_wire_value(definition, definition.default)
    assert text.severity == mavlink2.MAV_SEVERITY_WARNING
    assert name in text.text
    assert reason in text.text


def test_set_of_unknown_parameter_gets_only_a_statustext(rig: Rig) -> None:
    [(text, to)] = rig.send(rig.param_set("NO_SUCH_PARAM", 1.0, PARAM_TYPE_REAL32))
    assert text.get_type() == "STATUSTEXT"
    assert "unknown parameter NO_SUCH_PARAM" in text.text
    assert to == GCS
    assert rig.changes == []


def test_set_accepts_the_float32_nearest_to_a_bound_that_is_not_a_float32() -> None:
    definition = ParamDef("X_TEST", ParamType.FLOAT, 0.2, 0.1, 0.3, "m", "test bound", "test")
    assert float32(0.3) > 0.3  # so a client that sends the maximum sends a value just above it
    assert decode_param_set(definition, float32(0.3), PARAM_TYPE_REAL32) == 0.3
    assert f32_bits(0.3) == f32_bits(float32(0.3))  # and the echo of the stored bound has its bits
    assert decode_param_set(definition, 0.25, PARAM_TYPE_REAL32) == 0.25
    assert decode_param_set(definition, float32(0.31), PARAM_TYPE_REAL32) == float32(0.31)  # store refuses


def test_persist_failure_is_reported_and_the_value_stays_set() -> None:
    def broken_disk() -> None:
        raise OSError(28, "No space left on device")

    store = ParamStore()
    vehicle, gcs = MavlinkCodec(1, 1), MavlinkCodec(GCS_SYS, GCS_COMP)
    rig = Rig(store, vehicle, gcs, ParamService(store, vehicle, system_id=1, persist=broken_disk))
    replies = rig.send(rig.param_set("RTL_RETURN_ALT", 40.0, PARAM_TYPE_REAL32))
    [echo] = only(replies, "PARAM_VALUE")
    [text] = only(replies, "STATUSTEXT")
    assert echo.param_value == 40.0
    assert text.severity == mavlink2.MAV_SEVERITY_ERROR
    assert "not saved" in text.text
    assert store.get("RTL_RETURN_ALT") == 40.0


# --- targeting -----------------------------------------------------------------------------------


def test_messages_for_another_system_or_component_are_ignored(rig: Rig) -> None:
    ftp = rig.gcs.mav.file_transfer_protocol_encode(0, 2, 1, [0] * 251)
    for msg in (
        rig.request_list(target=(2, 1)),
        rig.request_read("MIS_TAKEOFF_ALT", target=(2, 1)),
        rig.request_read("MIS_TAKEOFF_ALT", target=(1, 100)),  # e.g. a camera on our system
        rig.param_set("MIS_TAKEOFF_ALT", 10.0, PARAM_TYPE_REAL32, target=(2, 1)),
        rig.param_set("MIS_TAKEOFF_ALT", 10.0, PARAM_TYPE_REAL32, target=(1, 100)),
        rig.param_set("MIS_TAKEOFF_ALT", 10.0, PARAM_TYPE_REAL32, target=(0, 0)),  # no broadcast writes
        ftp,
    ):
        assert rig.send(msg) == []
    assert not rig.service.list_pending
    assert rig.store.get("MIS_TAKEOFF_ALT") == 2.5
    assert rig.changes == []


def test_unrelated_messages_are_ignored(rig: Rig) -> None:
    hb = rig.gcs.mav.heartbeat_encode(mavlink2.MAV_TYPE_GCS, mavlink2.MAV_AUTOPILOT_INVALID, 0, 0, 0)
    assert rig.send(hb) == []


# --- MAVLink FTP ------------------------------------------------------------------------------------


def mavproxy_ftp_request(seq: int, session: int, opcode: int, data: bytes) -> list[int]:
    """A request payload packed the way MAVProxy's FTP_OP.pack does it, padded to 251 bytes."""
    head = struct.pack("<HBBBBBBI", seq, session, opcode, len(data), 0, 0, 0, 0)
    return list((head + data).ljust(251, b"\x00"))


@pytest.mark.parametrize(
    ("seq", "opcode", "error"),
    [
        (0, mavlink2.MAV_FTP_OPCODE_OPENFILERO, mavlink2.MAV_FTP_ERR_FILENOTFOUND),
        (41, mavlink2.MAV_FTP_OPCODE_LISTDIRECTORY, mavlink2.MAV_FTP_ERR_FILENOTFOUND),
        (7, mavlink2.MAV_FTP_OPCODE_TERMINATESESSION, mavlink2.MAV_FTP_ERR_INVALIDSESSION),
        (8, mavlink2.MAV_FTP_OPCODE_BURSTREADFILE, mavlink2.MAV_FTP_ERR_INVALIDSESSION),
        (9, mavlink2.MAV_FTP_OPCODE_CREATEFILE, mavlink2.MAV_FTP_ERR_FAIL),
        (65535, 77, mavlink2.MAV_FTP_ERR_UNKNOWNCOMMAND),  # seq wraps to 0
    ],
)
def test_every_ftp_request_gets_a_nak(rig: Rig, seq: int, opcode: int, error: int) -> None:
    # what MAVProxy sends on connect: OpenFileRO "@PARAM/param.pck?withdefaults=1"
    path = b"@PARAM/param.pck?withdefaults=1"
    request = rig.gcs.mav.file_transfer_protocol_encode(0, 1, 1, mavproxy_ftp_request(seq, 3, opcode, path))
    [(reply, to)] = rig.send(request)
    assert to == GCS
    assert reply.get_type() == "FILE_TRANSFER_PROTOCOL"
    # MAVProxy reads only FTP addressed to its own sys/comp
    assert (reply.target_network, reply.target_system, reply.target_component) == (0, GCS_SYS, GCS_COMP)
    payload = bytes(reply.payload)
    header = FtpHeader.unpack(payload)
    assert header == FtpHeader(
        seq_number=(seq + 1) % 65536,
        session=3,
        opcode=mavlink2.MAV_FTP_OPCODE_NAK,
        size=1,  # QGC: a NAK has exactly one data byte unless the error is FAILERRNO
        req_opcode=opcode,
        burst_complete=0,
        offset=0,
    )
    assert payload[12] == error
    assert payload[13:] == bytes(len(payload) - 13)


def test_ftp_responses_are_never_answered(rig: Rig) -> None:
    for opcode in (mavlink2.MAV_FTP_OPCODE_ACK, mavlink2.MAV_FTP_OPCODE_NAK):
        msg = rig.gcs.mav.file_transfer_protocol_encode(0, 1, 1, mavproxy_ftp_request(1, 0, opcode, b"\x01"))
        assert rig.send(msg) == []


# --- persistence ------------------------------------------------------------------------------------


def test_save_and_load_round_trip_exactly(tmp_path: Path) -> None:
    path = tmp_path / "params.toml"
    store = ParamStore()
    store.set("MPC_XY_CRUISE", float32(7.3))  # as a MAVLink set leaves it
    store.set("NAV_ACC_RAD", 0.1)
    store.set("SYS_AUTOSTART", 4010)
    store.set("ATT_LAW", 1)
    save_params(store, path)
    loaded = load_params(path)
    assert loaded.snapshot() == store.snapshot()
    text = path.read_text(encoding="utf-8")
    assert "SYS_AUTOSTART = 4010\n" in text
    assert "MIS_TAKEOFF_ALT" not in text  # only values that differ from the default are written
    # the file is TOML
    assert tomllib.loads(text) == {
        "MPC_XY_CRUISE": float32(7.3),
        "NAV_ACC_RAD": 0.1,
        "SYS_AUTOSTART": 4010,
        "ATT_LAW": 1,
    }
    assert [p.name for p in tmp_path.iterdir()] == ["params.toml"]  # no temporary file left


def test_missing_file_gives_defaults(tmp_path: Path) -> None:
    assert load_params(tmp_path / "absent.toml").snapshot() == ParamStore().snapshot()


def test_load_accepts_comments_blank_lines_and_toml_number_forms(tmp_path: Path) -> None:
    path = tmp_path / "p.toml"
    path.write_text(
        "# hand edited\n\nMPC_XY_CRUISE = 7.5  # faster\n  RTL_RETURN_ALT=4e1\nSYS_AUTOSTART = 4_010\n",
        encoding="utf-8",
    )
    store = load_params(path)
    assert store.get("MPC_XY_CRUISE") == 7.5
    assert store.get("RTL_RETURN_ALT") == 40.0
    assert store.get_int("SYS_AUTOSTART") == 4010


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ("MPC_XY_CRUISE = 99.0\n", r"p\.toml:1: MPC_XY_CRUISE: 99 outside"),
        ("\nMPC_XY_CRUISE = abc\n", r"p\.toml:2: MPC_XY_CRUISE: not a number"),
        ("MPC_XY_CRUISE = nan\n", r"MPC_XY_CRUISE: not a number"),
        ("MPC_XY_CRUISE = inf\n", r"MPC_XY_CRUISE: not a number"),
        ('MPC_XY_CRUISE = "7.5"\n', r"MPC_XY_CRUISE: not a number"),
        ("MPC_XY_CRUISE = 1e999\n", r"MPC_XY_CRUISE: value must be finite"),
        ("ATT_LAW = 0.5\n", r"ATT_LAW: integer parameter"),
        ("NOT_A_PARAM = 1\n", r"unknown parameter 'NOT_A_PARAM'"),
        ("ATT_LAW = 1\nATT_LAW = 0\n", r"p\.toml:2: ATT_LAW given twice"),
        ("[section]\n", r"p\.toml:1: expected 'NAME = value'"),
    ],
)
def test_bad_file_content_names_the_parameter(tmp_path: Path, content: str, message: str) -> None:
    path = tmp_path / "p.toml"
    path.write_text(content, encoding="utf-8")
    with pytest.raises(ParamError, match=message):
        load_params(path)


def test_non_utf8_file_is_a_param_error(tmp_path: Path) -> None:
    path = tmp_path / "p.toml"
    path.write_bytes(b"MPC_XY_CRUISE = 7.5\n\xff\xfe\n")
    with pytest.raises(ParamError, match="not UTF-8"):
        load_params(path)


def test_failed_save_leaves_the_old_file_and_no_temporary(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = tmp_path / "params.toml"
    save_params(ParamStore({"MPC_XY_CRUISE": 6.0}), path)
    old = path.read_text(encoding="utf-8")

    def failing_replace(src: str | os.PathLike[str], dst: str | os.PathLike[str]) -> None:
        raise OSError("simulated crash before the rename")

    monkeypatch.setattr(os, "replace", failing_replace)
    with pytest.raises(OSError, match="simulated"):
        save_params(ParamStore({"MPC_XY_CRUISE": 9.0}), path)
    assert path.read_text(encoding="utf-8") == old
    assert [p.name for p in tmp_path.iterdir()] == ["params.toml"]


def test_defaults_only_store_writes_just_the_header() -> None:
    assert all(line.startswith("#") for line in format_params(ParamStore()).splitlines())


def test_service_persists_through_save_params(tmp_path: Path) -> None:
    path = tmp_path / "params.toml"
    store = load_params(path)
    vehicle, gcs = MavlinkCodec(1, 1), MavlinkCodec(GCS_SYS, GCS_COMP)
    persist: Callable[[], None] = lambda: save_params(store, path)  # noqa: E731
    rig = Rig(store, vehicle, gcs, ParamService(store, vehicle, system_id=1, persist=persist))
    rig.send(rig.param_set("MIS_TAKEOFF_ALT", 12.5, PARAM_TYPE_REAL32))
    rig.send(rig.param_set("LOOP_POS_HZ", int_to_param_float(100), PARAM_TYPE_INT32))
    reloaded = load_params(path)
    assert reloaded.get("MIS_TAKEOFF_ALT") == 12.5
    assert reloaded.get_int("LOOP_POS_HZ") == 100
