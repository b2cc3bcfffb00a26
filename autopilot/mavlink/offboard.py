"""Offboard setpoints from the wire: SET_POSITION_TARGET_LOCAL_NED / _GLOBAL_INT and SET_ATTITUDE_TARGET.

Every ``type_mask`` MAVSDK's offboard plugin sends is understood: position, velocity, acceleration,
yaw and yaw rate each may be ignored. Frames: ``MAV_FRAME_LOCAL_NED``; ``MAV_FRAME_BODY_NED`` for
velocities (MAVSDK's ``set_velocity_body``: forward, right, down along the heading); the global
frames of :mod:`autopilot.mavlink.positions`. A setpoint with a NaN/Inf or absurd field is refused
whole, with a STATUSTEXT (no COMMAND_ACK exists for these messages); a valid one goes to the
navigator, which flies it in OFFBOARD.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from pymavlink.dialects.v20 import common as m2

from autopilot.geodesy import LocalFrame
from autopilot.mavlink.codec import MAVLinkMessage
from autopilot.mavlink.frames import (
    heading_frd_to_ned,
    ned_to_enu,
    q_ned_frd_to_enu_flu,
    yaw_ned_to_enu,
    yaw_rate_ned_to_enu,
)
from autopilot.mavlink.positions import global_to_enu
from autopilot.messages import VehicleState
from autopilot.nav.commander import yaw_of
from autopilot.nav.types import Home, OffboardTarget

# type_mask bits of SET_POSITION_TARGET_*
_IGNORE_POS = 0b111
_IGNORE_VEL = 0b111 << 3
_IGNORE_ACC = 0b111 << 6
_IGNORE_YAW = 1 << 10
_IGNORE_YAW_RATE = 1 << 11
# plausibility bounds of offboard fields (beyond them a setpoint is a bug or an attack, not a command)
_MAX_POS_M = 1.0e5
_MAX_VEL_M_S = 100.0
_MAX_ACC_M_S2 = 100.0
_MAX_YAW = 100.0  # rad, rad/s
# type_mask bits of SET_ATTITUDE_TARGET
_ATT_IGNORE_THRUST = 1 << 6
_ATT_IGNORE_ATTITUDE = 1 << 7

Refusal = str
"""Why a setpoint was refused (sent as STATUSTEXT)."""


def position_target(
    msg: MAVLinkMessage,
    now_us: int,
    state: VehicleState | None,
    where: Callable[[], tuple[LocalFrame | None, Home | None]],
) -> OffboardTarget | Refusal:
    """The navigator's target of a SET_POSITION_TARGET_* at ``now_us`` [µs, autopilot clock], or why not.

    ``where()`` gives the local frame and home for global positions (asked only for those).
    """
    mask = int(msg.type_mask)
    local = msg.get_type() == "SET_POSITION_TARGET_LOCAL_NED"
    checks: list[tuple[float, float]] = []  # (value, largest plausible magnitude) of unmasked fields
    if not mask & _IGNORE_POS and local:
        checks += [(msg.x, _MAX_POS_M), (msg.y, _MAX_POS_M), (msg.z, _MAX_POS_M)]
    if not mask & _IGNORE_VEL:
        checks += [(msg.vx, _MAX_VEL_M_S), (msg.vy, _MAX_VEL_M_S), (msg.vz, _MAX_VEL_M_S)]
    if not mask & _IGNORE_ACC:
        checks += [(msg.afx, _MAX_ACC_M_S2), (msg.afy, _MAX_ACC_M_S2), (msg.afz, _MAX_ACC_M_S2)]
    if not mask & _IGNORE_YAW:
        checks.append((msg.yaw, _MAX_YAW))
    if not mask & _IGNORE_YAW_RATE:
        checks.append((msg.yaw_rate, _MAX_YAW))
    if any(not (math.isfinite(v) and abs(v) <= limit) for v, limit in checks):
        return "Offboard setpoint refused: NaN/Inf or absurd field"
    pos = vel = acc = None
    if not mask & _IGNORE_POS:
        if local:
            if msg.coordinate_frame != m2.MAV_FRAME_LOCAL_NED:
                return f"Offboard frame {msg.coordinate_frame} not supported"
            pos = ned_to_enu((msg.x, msg.y, msg.z))
        else:
            frame, home = where()
            found = global_to_enu(
                frame, home, msg.lat_int / 1e7, msg.lon_int / 1e7, msg.alt, msg.coordinate_frame
            )
            if isinstance(found, str):
                return f"Offboard setpoint refused: {found}"
            pos = found
    elif local and msg.coordinate_frame not in (m2.MAV_FRAME_LOCAL_NED, m2.MAV_FRAME_BODY_NED):
        return f"Offboard frame {msg.coordinate_frame} not supported"
    if not mask & _IGNORE_VEL:
        v_ned = (msg.vx, msg.vy, msg.vz)
        if local and msg.coordinate_frame == m2.MAV_FRAME_BODY_NED:
            v_ned = heading_frd_to_ned(v_ned, yaw_of(state) if state is not None else 0.0)
        vel = ned_to_enu(v_ned)
    if not mask & _IGNORE_ACC:
        acc = ned_to_enu((msg.afx, msg.afy, msg.afz))
    yaw = None if mask & _IGNORE_YAW else yaw_ned_to_enu(msg.yaw)
    yaw_rate = None if mask & _IGNORE_YAW_RATE else yaw_rate_ned_to_enu(msg.yaw_rate)
    return OffboardTarget(now_us, pos, vel, acc, yaw, yaw_rate)


def attitude_target(msg: MAVLinkMessage, now_us: int) -> OffboardTarget | Refusal:
    """The navigator's target of a SET_ATTITUDE_TARGET (attitude body FRD → NED, collective thrust in
    [0, 1]), or why not. Body-rate targets are not flown."""
    mask = int(msg.type_mask)
    if mask & _ATT_IGNORE_ATTITUDE:
        return "Offboard body-rate targets are not supported"
    q = tuple(float(c) for c in msg.q)
    thrust = float(msg.thrust)
    norm = math.sqrt(sum(c * c for c in q)) if all(math.isfinite(c) for c in q) else math.nan
    if not 0.9 < norm < 1.1:
        return "Offboard attitude refused: not a unit quaternion"
    if not mask & _ATT_IGNORE_THRUST and not (math.isfinite(thrust) and 0.0 <= thrust <= 1.0):
        return "Offboard attitude refused: thrust not in [0, 1]"
    q_ned = (q[0] / norm, q[1] / norm, q[2] / norm, q[3] / norm)
    return OffboardTarget(
        now_us,
        q_enu_flu=q_ned_frd_to_enu_flu(q_ned),
        thrust_norm=None if mask & _ATT_IGNORE_THRUST else thrust,
    )
