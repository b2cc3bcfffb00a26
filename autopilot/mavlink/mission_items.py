"""Mission items on the wire: MISSION_ITEM_INT and MISSION_ITEM ↔ :class:`MissionItem`.

Items are stored verbatim (frame as sent, NaN parameters included), so a download returns the same
field values an upload sent; the float MISSION_ITEM of old ground stations becomes the INT item it
equals (degrees × 1e7 in global and terrain frames).
"""

from __future__ import annotations

import math
from typing import Any

from pymavlink.dialects.v20 import common as mavlink2

from autopilot.mavlink.codec import MAVLinkMessage
from autopilot.nav.mission import GLOBAL_FRAMES, TERRAIN_FRAMES, MissionItem, MissionResult, Rejection

Peer = tuple[int, int]
"""A MAVLink peer: (system id, component id)."""

_INT32_MIN, _INT32_MAX = -(2**31), 2**31 - 1


def _to_int32(value: float) -> int | None:
    """``value`` rounded to an int32, or None when it is not finite or out of range."""
    if not math.isfinite(value):
        return None
    rounded = round(value)
    return rounded if _INT32_MIN <= rounded <= _INT32_MAX else None


def item_from_msg(msg: MAVLinkMessage) -> MissionItem | Rejection:
    """The :class:`MissionItem` a MISSION_ITEM_INT or MISSION_ITEM carries.

    MISSION_ITEM_INT is taken verbatim. MISSION_ITEM's float x/y become the INT representation (degrees
    × 1e7 in global and terrain frames, rounded as-is otherwise); a NaN or out-of-int32 x/y gives the
    ``INVALID_PARAM5_X`` / ``INVALID_PARAM6_Y`` rejection instead.
    """
    frame = int(msg.frame)
    if msg.get_msgId() == mavlink2.MAVLINK_MSG_ID_MISSION_ITEM_INT:
        x, y = int(msg.x), int(msg.y)
    else:
        scale = 1e7 if frame in GLOBAL_FRAMES or frame in TERRAIN_FRAMES else 1.0
        x_int = _to_int32(float(msg.x) * scale)
        y_int = _to_int32(float(msg.y) * scale)
        if x_int is None:
            return Rejection(MissionResult.INVALID_PARAM5_X, f"x {msg.x} not representable")
        if y_int is None:
            return Rejection(MissionResult.INVALID_PARAM6_Y, f"y {msg.y} not representable")
        x, y = x_int, y_int
    return MissionItem(
        seq=int(msg.seq),
        frame=frame,
        command=int(msg.command),
        current=int(msg.current),
        autocontinue=int(msg.autocontinue),
        param1=float(msg.param1),
        param2=float(msg.param2),
        param3=float(msg.param3),
        param4=float(msg.param4),
        x=x,
        y=y,
        z=float(msg.z),
        mission_type=int(msg.mission_type),
    )


def item_message(mav: Any, item: MissionItem, peer: Peer) -> MAVLinkMessage:
    """MISSION_ITEM_INT of ``item`` for ``peer``."""
    return mav.mission_item_int_encode(
        peer[0], peer[1], item.seq, item.frame, item.command, item.current, item.autocontinue,
        item.param1, item.param2, item.param3, item.param4, item.x, item.y, item.z, item.mission_type,
    )  # fmt: skip
