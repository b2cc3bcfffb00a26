"""The command of MAVSDK's Mission plugin: start (or resume) the uploaded mission.

The mission transfer protocol itself (upload, download, clear, set current) is the mission service's
(:mod:`autopilot.mavlink.mission_service`); MAVSDK's ``start_mission`` sends DO_SET_MODE AUTO.MISSION
(:func:`~autopilot.mavlink.commands.action.set_mode`), QGroundControl MISSION_START.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from pymavlink.dialects.v20 import common as m2

from autopilot.mavlink.commands.request import CommandRequest, Handler
from autopilot.mavlink.service import Outgoing
from autopilot.nav.types import FlightMode

if TYPE_CHECKING:
    from autopilot.mavlink.vehicle import VehicleService


def mission_start(v: VehicleService, req: CommandRequest) -> list[Outgoing]:
    """MAV_CMD_MISSION_START: AUTO.MISSION from the current item."""
    return req.outcome(v.nav.set_mode(FlightMode.AUTO_MISSION, req.now_us, req.state))


MISSION: dict[int, Handler] = {m2.MAV_CMD_MISSION_START: mission_start}
