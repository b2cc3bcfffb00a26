"""Requests repeated by MAVSDK are answered again; retransmissions of other commands still are not.

MAVSDK asks for AUTOPILOT_VERSION when it connects and its Info plugin asks again, about 0.8 s later,
when ``info.get_version()`` is first called, then waits 0.5 s for the answer. Sans-I/O, over real
frames: the GCS codec (MAVSDK's 245/190) encodes, the vehicle's decodes, the service answers, and the
answers are decoded again.
"""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import common as m2

from autopilot.mavlink.codec import MavlinkCodec, MAVLinkMessage
from autopilot.mavlink.service import Address
from autopilot.mavlink.vehicle import VehicleService
from autopilot.nav.navigator import Navigator
from autopilot.params import ParamStore

NAN = math.nan
VEHICLE = (1, 1)
MAVSDK = (245, 190)
SENDER: Address = ("127.0.0.1", 14540)


class Bench:
    def __init__(self) -> None:
        self.vehicle = MavlinkCodec(*VEHICLE)
        self.gcs = MavlinkCodec(*MAVSDK)
        self.now_us = 10_000_000
        self.service = VehicleService(
            self.vehicle,
            system_id=VEHICLE[0],
            navigator=Navigator(ParamStore()),
            snapshot=self._no_snapshot,
            state=lambda: None,
            clock_us=lambda: self.now_us,
        )

    @staticmethod
    def _no_snapshot() -> object:
        raise AssertionError("these requests need no telemetry snapshot")

    def command(self, command: int, p1: float, *, after_s: float, confirmation: int = 0) -> list[str]:
        """COMMAND_LONG as MAVSDK sends it (unused params NaN), ``after_s`` after the previous one."""
        self.now_us += round(after_s * 1e6)
        msg = self.gcs.mav.command_long_encode(
            *VEHICLE, command, confirmation, p1, NAN, NAN, NAN, NAN, NAN, NAN
        )
        (received,) = self.vehicle.decode_datagram(self.gcs.encode(msg))
        replies: list[MAVLinkMessage] = []
        for out in self.service.handle(received, SENDER, self.now_us):
            assert out.to == SENDER
            replies += self.gcs.decode_datagram(self.vehicle.encode(out.msg))
        for reply in replies:
            if reply.get_type() == "COMMAND_ACK":
                assert (reply.command, reply.result) == (command, m2.MAV_RESULT_ACCEPTED)
        return [reply.get_type() for reply in replies]


ANSWERED = ["COMMAND_ACK", "AUTOPILOT_VERSION"]


def test_mavsdks_second_request_for_the_version_is_answered() -> None:
    """The wire of a MAVSDK 3.17.4 ``firmware_version.py`` run: REQUEST_MESSAGE(148) on connecting, the
    same again 0.81 s later from the Info plugin. The second got only an ACK before."""
    bench = Bench()
    request = m2.MAV_CMD_REQUEST_MESSAGE
    version = m2.MAVLINK_MSG_ID_AUTOPILOT_VERSION
    assert bench.command(request, version, after_s=0.0) == ANSWERED
    assert bench.command(request, version, after_s=0.81) == ANSWERED
    assert bench.command(request, version, after_s=0.01) == ANSWERED  # however soon
    # MAVSDK's fallback, REQUEST_AUTOPILOT_CAPABILITIES (param1 = 1), likewise
    capabilities = m2.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES
    assert bench.command(capabilities, 1, after_s=0.5) == ANSWERED
    assert bench.command(capabilities, 1, after_s=0.5) == ANSWERED


@pytest.mark.parametrize("command", [m2.MAV_CMD_REQUEST_MESSAGE, m2.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES])
def test_a_retransmission_that_says_so_is_still_answered_once(command: int) -> None:
    """confirmation > 0 marks a retransmission of the same command: the ACK again, not the message."""
    bench = Bench()
    p1 = m2.MAVLINK_MSG_ID_AUTOPILOT_VERSION if command == m2.MAV_CMD_REQUEST_MESSAGE else 1
    assert bench.command(command, p1, after_s=0.0) == ANSWERED
    assert bench.command(command, p1, after_s=0.2, confirmation=1) == ["COMMAND_ACK"]
    assert bench.command(command, p1, after_s=0.2, confirmation=2) == ["COMMAND_ACK"]


def test_other_commands_repeated_in_the_window_are_still_deduplicated() -> None:
    """The change is for the two requests only: a repeated REQUEST_PROTOCOL_VERSION (confirmation 0,
    as MAVSDK retransmits) is acknowledged again without a second PROTOCOL_VERSION."""
    bench = Bench()
    command = m2.MAV_CMD_REQUEST_PROTOCOL_VERSION
    assert bench.command(command, 1, after_s=0.0) == ["COMMAND_ACK", "PROTOCOL_VERSION"]
    assert bench.command(command, 1, after_s=0.5) == ["COMMAND_ACK"]
    assert bench.command(command, 1, after_s=2.0) == ["COMMAND_ACK", "PROTOCOL_VERSION"]  # window over
