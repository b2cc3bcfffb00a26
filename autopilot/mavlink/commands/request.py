"""One received command (COMMAND_LONG or COMMAND_INT) and the replies a handler builds from it."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from pymavlink.dialects.v20 import common as m2

from autopilot.mavlink.codec import MAVLinkMessage
from autopilot.mavlink.service import Address, Outgoing
from autopilot.messages import VehicleState
from autopilot.nav.types import Outcome, Result

if TYPE_CHECKING:
    from autopilot.mavlink.vehicle import VehicleService

RESULT = {
    Result.ACCEPTED: m2.MAV_RESULT_ACCEPTED,
    Result.DENIED: m2.MAV_RESULT_DENIED,
    Result.TEMPORARILY_REJECTED: m2.MAV_RESULT_TEMPORARILY_REJECTED,
    Result.UNSUPPORTED: m2.MAV_RESULT_UNSUPPORTED,
    Result.FAILED: m2.MAV_RESULT_FAILED,
}


@dataclass(frozen=True, slots=True)
class CommandRequest:
    """A command to answer.

    Attributes:
        msg: the COMMAND_LONG or COMMAND_INT.
        sender: where it came from (the replies go there).
        now_us: the autopilot's clock [µs] (simulated time in lockstep): what the flight logic gets.
        link_us: the link's wall clock [µs]: what link timing (stream schedules) runs on.
        state: the vehicle's state now (None before the estimate is aligned).
        mav: the link's encoder (``codec.mav``).
    """

    msg: MAVLinkMessage
    sender: Address
    now_us: int
    link_us: int
    state: VehicleState | None
    mav: Any

    @property
    def is_int(self) -> bool:
        """A COMMAND_INT (integer position fields and a frame) rather than a COMMAND_LONG."""
        return bool(self.msg.get_type() == "COMMAND_INT")

    @property
    def params(self) -> tuple[float, float, float, float]:
        """param1 … param4."""
        m = self.msg
        return (m.param1, m.param2, m.param3, m.param4)

    def position(self) -> tuple[float, float, float, int]:
        """(lat [deg], lon [deg], alt [m], MAV_FRAME) of param5-7 (COMMAND_LONG: MAV_FRAME_GLOBAL) or
        x, y [degE7], z (COMMAND_INT with its frame)."""
        m = self.msg
        if self.is_int:
            return m.x / 1e7, m.y / 1e7, m.z, int(m.frame)
        return m.param5, m.param6, m.param7, m2.MAV_FRAME_GLOBAL

    # --- replies ---------------------------------------------------------------------------------

    def ack(self, result: int, progress: int = 0) -> Outgoing:
        """COMMAND_ACK with ``result`` (MAV_RESULT) to the sender."""
        m = self.msg
        return Outgoing(
            self.mav.command_ack_encode(
                m.command, result, progress, 0, m.get_srcSystem(), m.get_srcComponent()
            ),
            self.sender,
        )

    def statustext(self, text: str, severity: int = m2.MAV_SEVERITY_INFO) -> Outgoing:
        """STATUSTEXT to the sender (cut to the 50-byte field)."""
        return Outgoing(self.mav.statustext_encode(severity, text.encode()[:50]), self.sender)

    def outcome(self, outcome: Outcome) -> list[Outgoing]:
        """The ACK of a navigator or commander outcome, with its reason as STATUSTEXT."""
        out = [self.ack(RESULT[outcome.result])]
        if outcome.reason:
            out.append(
                self.statustext(
                    outcome.reason, m2.MAV_SEVERITY_INFO if outcome.ok else m2.MAV_SEVERITY_WARNING
                )
            )
        return out

    def refuse(self, reason: str, result: int = m2.MAV_RESULT_DENIED) -> list[Outgoing]:
        """A refusal: the ACK and a STATUSTEXT saying why."""
        return [self.ack(result), self.statustext(reason, m2.MAV_SEVERITY_WARNING)]

    def accept(self, *replies: MAVLinkMessage) -> list[Outgoing]:
        """ACCEPTED, then ``replies`` to the sender."""
        return [self.ack(m2.MAV_RESULT_ACCEPTED), *(Outgoing(r, self.sender) for r in replies)]


Handler = Callable[["VehicleService", CommandRequest], list[Outgoing]]
"""Answers one command on one link's vehicle service."""
