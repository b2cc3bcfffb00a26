"""PROTOCOL_VERSION (message 300) from the real processes over UDP on 127.0.0.1 (plant + autopilot, as
``tests/sitl/test_bad_input.py`` does: waits by condition with socket timeouts, a PING sentinel after each
request, no sleeps). The definition and the sans-I/O service are tested in
``tests/unit/test_protocol_version.py``."""

from __future__ import annotations

import math
import socket
import time
from collections.abc import Iterator
from dataclasses import dataclass

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from autopilot.mavlink import protocol_version
from autopilot.mavlink.codec import MavlinkCodec, MAVLinkMessage
from sitl.supervisor import Child
from sitl.testing import VehicleSpec, start_vehicle
from tests.protocol_version_wire import expected_frame, fields_of
from tests.sitl.procs import PAIR_CPU

pytestmark = pytest.mark.sitl
protocol_version.register()  # the GCS codec decodes message 300 too (pymavlink 2.4.50 lacks it)

NAN = math.nan
GCS_SYS, GCS_COMP = 255, 190
VEHICLE = (1, 1)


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
    # module-wide, so from the harness itself rather than the function-scoped sitl_vehicle fixture
    vehicle = start_vehicle(VehicleSpec(seed=5, cpu=PAIR_CPU), tmp_path_factory.mktemp("protocol_version"))
    plant, autopilot = vehicle.plant, vehicle.autopilot
    gcs: Gcs | None = None
    try:
        gcs = Gcs(vehicle.gcs_port)
        gcs.exchange(gcs.mav.heartbeat_encode(mavlink2.MAV_TYPE_GCS, mavlink2.MAV_AUTOPILOT_INVALID, 0, 0, 0))
        yield Sitl(plant, autopilot, gcs)
    finally:
        if gcs is not None:
            gcs.close()
        vehicle.stop()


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


def test_real_vehicle_answers_request_protocol_version(sitl: Sitl) -> None:
    cmd = mavlink2.MAV_CMD_REQUEST_PROTOCOL_VERSION
    _check_sitl_reply(sitl.gcs.command(cmd, 1), cmd)
    assert sitl.autopilot.running, sitl.autopilot.text()


def test_real_vehicle_answers_request_message_300(sitl: Sitl) -> None:
    cmd = mavlink2.MAV_CMD_REQUEST_MESSAGE
    _check_sitl_reply(sitl.gcs.command(cmd, 300, NAN, NAN, NAN, NAN, NAN, 0), cmd)
    assert sitl.autopilot.running, sitl.autopilot.text()


def test_real_vehicle_denies_request_protocol_version_with_param1_nan(sitl: Sitl) -> None:
    cmd = mavlink2.MAV_CMD_REQUEST_PROTOCOL_VERSION
    replies = [m for m, _ in sitl.gcs.command(cmd, NAN)]
    acks = [m for m in replies if m.get_type() == "COMMAND_ACK" and m.command == cmd]
    assert [a.result for a in acks] == [mavlink2.MAV_RESULT_DENIED], replies
    assert not [m for m in replies if m.get_type() == "PROTOCOL_VERSION"], replies
