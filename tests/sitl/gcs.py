"""A raw-MAVLink ground station for the SITL tests: a UDP socket on 127.0.0.1 and pymavlink's codec.

Identity 255/190 (MAVProxy's and QGroundControl's system id). Every exchange ends on a *sentinel*: after
the request the GCS sends a PING (target 0/0); the vehicle handles one link's datagrams in order and
sends a request's replies from within the same call, so the PING's answer arrives after everything the
request caused. Waits are socket timeouts, never sleeps.
"""

from __future__ import annotations

import math
import socket
import struct
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as m2

from autopilot.mavlink.codec import MavlinkCodec, MAVLinkMessage

NAN = math.nan
VEHICLE = (1, 1)  # instance 0: system 1, autopilot component 1
GCS_SYSID, GCS_COMPID = 255, 190
ACCEPTED = m2.MAV_RESULT_ACCEPTED
DENIED = m2.MAV_RESULT_DENIED
TEMPORARILY_REJECTED = m2.MAV_RESULT_TEMPORARILY_REJECTED
UNSUPPORTED = m2.MAV_RESULT_UNSUPPORTED


def nan_nonce(k: int) -> float:
    """A NaN ("unset") whose float32 payload is ``k`` (1 … 2**22 − 1).

    Requests repeated within the vehicle's de-duplication window (identical command and parameter
    bits count as a retransmission) carry one of these in an unused parameter, so each is a new
    command; NaN is what MAVSDK puts in unused parameters anyway.
    """
    assert 0 < k < 1 << 22
    value: float = struct.unpack("<f", struct.pack("<I", 0x7FC00000 | k))[0]
    return value


def result_name(result: int | None) -> str:
    if result is None:
        return "no ACK"
    return m2.enums["MAV_RESULT"][result].name


# --- the ground station ---------------------------------------------------------------------------------


def armable(msg: MAVLinkMessage) -> bool:
    """A SYS_STATUS saying the pre-arm checks pass (what a test waits for before it arms)."""
    return msg.get_type() == "SYS_STATUS" and bool(
        msg.onboard_control_sensors_health & m2.MAV_SYS_STATUS_PREARM_CHECK
    )


@dataclass(frozen=True)
class Reply:
    """What the vehicle sent in answer to one request (up to the sentinel)."""

    msgs: list[MAVLinkMessage]
    command: int | None = None

    @property
    def acks(self) -> list[MAVLinkMessage]:
        """COMMAND_ACKs for ``command`` addressed to us."""
        return [
            m
            for m in self.msgs
            if m.get_type() == "COMMAND_ACK"
            and m.command == self.command
            and (m.target_system, m.target_component) == (GCS_SYSID, GCS_COMPID)
        ]

    @property
    def result(self) -> int | None:
        """The result of the one ACK (None when there was none; more than one fails)."""
        acks = self.acks
        assert len(acks) <= 1, f"{len(acks)} COMMAND_ACKs for one command: {acks}"
        return acks[0].result if acks else None

    @property
    def texts(self) -> list[str]:
        """STATUSTEXT texts."""
        return [m.text for m in self.msgs if m.get_type() == "STATUSTEXT"]

    @property
    def warnings(self) -> list[str]:
        """STATUSTEXT texts of severity WARNING or worse."""
        return [
            m.text
            for m in self.msgs
            if m.get_type() == "STATUSTEXT" and m.severity <= m2.MAV_SEVERITY_WARNING
        ]

    def of_type(self, kind: str) -> list[MAVLinkMessage]:
        return [m for m in self.msgs if m.get_type() == kind]

    def describe(self) -> str:
        return f"result {result_name(self.result)}, texts {self.texts}"


@dataclass(frozen=True)
class State:
    """What must not change when a command is refused."""

    armed: bool
    custom_mode: int
    system_status: int
    landed_state: int


class Gcs:
    """A raw-MAVLink ground station on a UDP socket (see the module docstring)."""

    def __init__(self, port: int) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        self.vehicle = ("127.0.0.1", port)
        self.codec = MavlinkCodec(GCS_SYSID, GCS_COMPID)
        self.mav = self.codec.mav
        self._ping_seq = 0
        self._heartbeat_sent_s = -1e9
        self._nonce = 0
        self.last_heartbeat: MAVLinkMessage | None = None
        self.armed_log: list[bool] = []  # the armed flag of every HEARTBEAT received, drained ones too

    def close(self) -> None:
        self.sock.close()

    # raw I/O

    def send(self, *msgs: MAVLinkMessage) -> None:
        for msg in msgs:
            self.sock.sendto(self.codec.encode(msg), self.vehicle)

    def send_raw(self, data: bytes) -> None:
        self.sock.sendto(data, self.vehicle)

    def _decode(self, data: bytes) -> list[MAVLinkMessage]:
        out = [m for m in self.codec.decode_datagram(data) if m.get_srcSystem() == VEHICLE[0]]
        for m in out:
            if m.get_type() == "HEARTBEAT":
                self.last_heartbeat = m
                self.armed_log.append(bool(m.base_mode & m2.MAV_MODE_FLAG_SAFETY_ARMED))
        return out

    def messages(self, timeout_s: float) -> Iterator[MAVLinkMessage]:
        """Everything the vehicle sends us for ``timeout_s`` (socket timeouts bound every read)."""
        deadline = time.monotonic() + timeout_s
        while (remaining := deadline - time.monotonic()) > 0:
            self.sock.settimeout(remaining)
            try:
                data = self.sock.recv(65535)
            except TimeoutError:
                return
            yield from self._decode(data)

    def first(
        self, predicate: Callable[[MAVLinkMessage], bool], timeout_s: float, what: str
    ) -> MAVLinkMessage:
        """The first message for which ``predicate`` holds, within ``timeout_s``."""
        for msg in self.messages(timeout_s):
            if predicate(msg):
                return msg
        raise AssertionError(f"no {what} within {timeout_s} s")

    def drain(self) -> None:
        """Read (and forget) everything already queued: streams, replies of earlier checks."""
        self.sock.setblocking(False)
        try:
            while True:
                try:
                    self._decode(self.sock.recv(65535))
                except BlockingIOError:
                    return
        finally:
            self.sock.setblocking(True)

    # exchanges

    def exchange(
        self, *msgs: MAVLinkMessage, timeout_s: float = 3.0, one_datagram: bool = False
    ) -> list[MAVLinkMessage]:
        """Send ``msgs`` then the PING sentinel; all the vehicle sent until the sentinel came back.

        ``one_datagram`` packs ``msgs`` into a single datagram, so the vehicle handles them all in one
        pass of its receive path, at one reading of its clock.

        A ground station's HEARTBEAT goes first when a second has passed since the last one, as a
        real one keeps its 1 Hz heartbeat (else the vehicle's data-link failsafe, on wall time, acts)."""
        self.drain()
        if time.monotonic() - self._heartbeat_sent_s >= 1.0:
            self.send(self.mav.heartbeat_encode(m2.MAV_TYPE_GCS, m2.MAV_AUTOPILOT_INVALID, 0, 0, 0))
            self._heartbeat_sent_s = time.monotonic()
        if one_datagram:
            self.send_raw(b"".join(self.codec.encode(m) for m in msgs))
        else:
            self.send(*msgs)
        self._ping_seq += 1
        seq = self._ping_seq
        self.send(self.mav.ping_encode(seq, seq, 0, 0))
        out: list[MAVLinkMessage] = []
        for msg in self.messages(timeout_s):
            if (
                msg.get_type() == "PING"
                and msg.seq == seq
                and (msg.target_system, msg.target_component) == (GCS_SYSID, GCS_COMPID)
            ):
                return out
            out.append(msg)
        raise AssertionError(f"PING sentinel not answered within {timeout_s} s; got {out[-20:]}")

    def command_long(
        self,
        command: int,
        *params: float,
        target: tuple[int, int] = VEHICLE,
        confirmation: int = 0,
    ) -> MAVLinkMessage:
        p = (*params, *([0.0] * (7 - len(params))))
        return self.mav.command_long_encode(target[0], target[1], command, confirmation, *p)

    def command(
        self,
        command: int,
        *params: float,
        target: tuple[int, int] = VEHICLE,
        confirmation: int = 0,
    ) -> Reply:
        """COMMAND_LONG with ``params`` (missing ones 0) and what came back."""
        return Reply(
            self.exchange(self.command_long(command, *params, target=target, confirmation=confirmation)),
            command,
        )

    def command_int(
        self,
        command: int,
        p1: float,
        p2: float,
        p3: float,
        p4: float,
        x: int,
        y: int,
        z: float,
        frame: int = m2.MAV_FRAME_GLOBAL_INT,
    ) -> Reply:
        msg = self.mav.command_int_encode(*VEHICLE, frame, command, 0, 0, p1, p2, p3, p4, x, y, z)
        return Reply(self.exchange(msg), command)

    def nonce(self) -> float:
        """A fresh :func:`nan_nonce`."""
        self._nonce += 1
        return nan_nonce(self._nonce)

    def set_mode(self, main: int, sub: int = 0) -> Reply:
        """DO_SET_MODE to a PX4 custom mode (p4..p7 NaN, as MAVSDK; p7 a nonce)."""
        flag = m2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        return self.command(m2.MAV_CMD_DO_SET_MODE, flag, main, sub, NAN, NAN, NAN, self.nonce())

    def state(self) -> State:
        """Arming, custom mode, system status and landed state, asked for now (REQUEST_MESSAGE)."""
        nonce = self.nonce()  # in the unused param 6: each request is new, never a retransmission
        request = m2.MAV_CMD_REQUEST_MESSAGE
        reply = Reply(
            self.exchange(
                self.command_long(request, m2.MAVLINK_MSG_ID_HEARTBEAT, NAN, NAN, NAN, NAN, nonce, 0),
                self.command_long(
                    request, m2.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, NAN, NAN, NAN, NAN, nonce, 0
                ),
            )
        )
        heartbeats, ext = reply.of_type("HEARTBEAT"), reply.of_type("EXTENDED_SYS_STATE")
        assert heartbeats, f"no HEARTBEAT for REQUEST_MESSAGE: {reply.msgs}"
        assert ext, f"no EXTENDED_SYS_STATE for REQUEST_MESSAGE: {reply.msgs}"
        hb = heartbeats[-1]
        return State(
            armed=bool(hb.base_mode & m2.MAV_MODE_FLAG_SAFETY_ARMED),
            custom_mode=int(hb.custom_mode),
            system_status=int(hb.system_status),
            landed_state=int(ext[-1].landed_state),
        )

    def param(self, name: str) -> MAVLinkMessage:
        """PARAM_VALUE of ``name`` (PARAM_REQUEST_READ by name)."""
        reply = Reply(self.exchange(self.mav.param_request_read_encode(*VEHICLE, name.encode(), -1)))
        values = [m for m in reply.of_type("PARAM_VALUE") if m.param_id == name]
        assert len(values) == 1, f"PARAM_REQUEST_READ {name}: {reply.msgs}"
        return values[0]


# --- mission helpers ------------------------------------------------------------------------------------
