"""The commands of MAVSDK's Info and Core plugins: who the vehicle is and which protocol it speaks.

AUTOPILOT_VERSION carries the capabilities MAVSDK and QGroundControl check (mission and command INT,
parameter encoding, offboard setpoints, MAVLink 2, fence and rally plans) and a version reported in
PX4's numbering; PROTOCOL_VERSION says MAVLink 2 (:mod:`autopilot.mavlink.protocol_version`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from pymavlink.dialects.v20 import common as m2

from autopilot.mavlink.codec import MAVLinkMessage
from autopilot.mavlink.commands.request import CommandRequest, Handler
from autopilot.mavlink.protocol_version import protocol_version_message
from autopilot.mavlink.service import Outgoing

if TYPE_CHECKING:
    from autopilot.mavlink.vehicle import VehicleService

CAPABILITIES = (
    m2.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    | m2.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | m2.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
    | m2.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
    | m2.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
    | m2.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
    | m2.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    | m2.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
    | m2.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY
)
FLIGHT_SW_VERSION = (1 << 24) | (15 << 16) | (0 << 8) | 255  # reported as 1.15.0 official (PX4 numbering)
_VENDOR_ID = 0x26AC
_PRODUCT_ID = 0x0011
_UID_BASE = 0x5059_5155_4144_0000  # "PYQUAD" + the system id


def autopilot_version(mav: Any, system_id: int) -> MAVLinkMessage:
    """AUTOPILOT_VERSION of vehicle ``system_id``."""
    return mav.autopilot_version_encode(
        CAPABILITIES, FLIGHT_SW_VERSION, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, _VENDOR_ID, _PRODUCT_ID,
        _UID_BASE + system_id, [0] * 18,
    )  # fmt: skip


def request_capabilities(v: VehicleService, req: CommandRequest) -> list[Outgoing]:
    """MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: AUTOPILOT_VERSION."""
    return req.accept(autopilot_version(req.mav, v.system_id))


def request_protocol_version(v: VehicleService, req: CommandRequest) -> list[Outgoing]:  # noqa: ARG001
    """MAV_CMD_REQUEST_PROTOCOL_VERSION: param1 1 ("request the supported protocol versions", the only
    value MAVLink defines) → PROTOCOL_VERSION."""
    p1 = req.params[0]
    if p1 != 1.0:
        return req.refuse(f"Protocol version: param1 must be 1, got {p1}")
    return req.accept(protocol_version_message())


INFO: dict[int, Handler] = {
    m2.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: request_capabilities,
    m2.MAV_CMD_REQUEST_PROTOCOL_VERSION: request_protocol_version,
}
