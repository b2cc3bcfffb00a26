"""The commands of MAVSDK's Telemetry plugin: stream rates, one-off messages, the home position.

SET_MESSAGE_INTERVAL changes one stream of the link it arrives on (PX4 has per-link rates);
REQUEST_MESSAGE sends one message now, of the streamed kinds or of the identity messages.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from pymavlink.dialects.v20 import common as m2

from autopilot.mavlink.codec import MAVLinkMessage
from autopilot.mavlink.commands.info import autopilot_version
from autopilot.mavlink.commands.request import CommandRequest, Handler
from autopilot.mavlink.encoders import ENCODERS, heartbeat
from autopilot.mavlink.protocol_version import MAVLINK_MSG_ID_PROTOCOL_VERSION, protocol_version_message
from autopilot.mavlink.service import Outgoing

if TYPE_CHECKING:
    from autopilot.mavlink.vehicle import VehicleService


def set_message_interval(v: VehicleService, req: CommandRequest) -> list[Outgoing]:
    """MAV_CMD_SET_MESSAGE_INTERVAL: param1 message id, param2 interval [µs] (0 default, −1 off)."""
    msg_id, interval, _, _ = req.params
    if not (math.isfinite(msg_id) and math.isfinite(interval)):
        return req.refuse("Set message interval: id and interval must be numbers")
    mid = int(msg_id)
    if mid == m2.MAVLINK_MSG_ID_HEARTBEAT:
        return [req.ack(m2.MAV_RESULT_ACCEPTED)]  # always 1 Hz
    if not v.streams.streamable(mid):
        return req.refuse(f"Message {mid} is not streamed by this vehicle", m2.MAV_RESULT_UNSUPPORTED)
    if 0.0 < interval < 1000.0:
        return req.refuse("Set message interval: at most 1 kHz")
    v.streams.set_interval(mid, interval, req.link_us)
    return [req.ack(m2.MAV_RESULT_ACCEPTED)]


def request_message(v: VehicleService, req: CommandRequest) -> list[Outgoing]:
    """MAV_CMD_REQUEST_MESSAGE: param1 the message id."""
    msg_id = req.params[0]
    if not math.isfinite(msg_id):
        return req.refuse("Request message: id must be a number")
    mid = int(msg_id)
    reply: MAVLinkMessage | None
    if mid == m2.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
        reply = autopilot_version(req.mav, v.system_id)
    elif mid == MAVLINK_MSG_ID_PROTOCOL_VERSION:
        reply = protocol_version_message()
    elif mid == m2.MAVLINK_MSG_ID_HEARTBEAT:
        reply = heartbeat(v.codec, v.snapshot())
    elif mid == m2.MAVLINK_MSG_ID_MISSION_CURRENT and v.mission_current is not None:
        reply = v.mission_current()
    elif v.streams.streamable(mid):
        reply = ENCODERS[mid](v.codec, v.snapshot()) if mid in ENCODERS else None
        if reply is None:
            return req.refuse(f"Message {mid} not available yet", m2.MAV_RESULT_TEMPORARILY_REJECTED)
    else:
        return req.refuse(f"Message {mid} is not supported", m2.MAV_RESULT_UNSUPPORTED)
    return req.accept(reply) if reply is not None else [req.ack(m2.MAV_RESULT_ACCEPTED)]


def get_home_position(v: VehicleService, req: CommandRequest) -> list[Outgoing]:
    """MAV_CMD_GET_HOME_POSITION: HOME_POSITION (refused until there is a home)."""
    home = ENCODERS[m2.MAVLINK_MSG_ID_HOME_POSITION](v.codec, v.snapshot())
    if home is None:
        return req.refuse("No home position yet", m2.MAV_RESULT_TEMPORARILY_REJECTED)
    return req.accept(home)


TELEMETRY: dict[int, Handler] = {
    m2.MAV_CMD_SET_MESSAGE_INTERVAL: set_message_interval,
    m2.MAV_CMD_REQUEST_MESSAGE: request_message,
    m2.MAV_CMD_GET_HOME_POSITION: get_home_position,
}
