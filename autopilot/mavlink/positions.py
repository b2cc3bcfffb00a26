"""MAVLink global positions (MAV_FRAME_GLOBAL*, AMSL or relative to home) as local ENU positions.

The conversion itself is the vehicle's :class:`~autopilot.geodesy.LocalFrame` (its estimator's
origin); what this module adds is MAVLink's frame semantics: ``MAV_FRAME_GLOBAL(_INT)`` altitudes are
AMSL, ``MAV_FRAME_GLOBAL_RELATIVE_ALT(_INT)`` ones are above home.
"""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import common as m2

from autopilot.geodesy import LocalFrame
from autopilot.nav.types import Home
from autopilot.rotation import Vec3

GLOBAL_FRAMES_AMSL = frozenset({m2.MAV_FRAME_GLOBAL, m2.MAV_FRAME_GLOBAL_INT})
GLOBAL_FRAMES_REL = frozenset({m2.MAV_FRAME_GLOBAL_RELATIVE_ALT, m2.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT})


def home_amsl(frame: LocalFrame | None, home: Home | None) -> float | None:
    """Home altitude [m AMSL], once the origin and home are known."""
    if frame is None or home is None:
        return None
    return frame.enu_to_geodetic(*home.pos_enu_m)[2]


def global_to_enu(
    frame: LocalFrame | None, home: Home | None, lat_deg: float, lon_deg: float, alt_m: float, mav_frame: int
) -> Vec3 | str:
    """The local position [m, ENU] of a MAVLink global position, or why there is none (a message for
    the refusal)."""
    if frame is None:
        return "no global position yet"
    if not (-90.0 <= lat_deg <= 90.0 and -180.0 <= lon_deg <= 180.0) or not math.isfinite(alt_m):
        return f"position out of range ({lat_deg}, {lon_deg}, {alt_m})"
    if mav_frame in GLOBAL_FRAMES_REL:
        home_alt = home_amsl(frame, home)
        if home_alt is None:
            return "no home yet for a relative altitude"
        alt_m = home_alt + alt_m
    elif mav_frame not in GLOBAL_FRAMES_AMSL:
        return f"frame {mav_frame} not supported"
    return frame.geodetic_to_enu(lat_deg, lon_deg, alt_m)
