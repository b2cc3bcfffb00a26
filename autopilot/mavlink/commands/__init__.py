"""MAVLink commands as a table: one handler per command, grouped by capability as MAVSDK groups its
plugins (action, mission, info, telemetry, failure).

A handler takes the link's :class:`~autopilot.mavlink.vehicle.VehicleService` and the
:class:`CommandRequest` and returns its replies; :data:`COMMANDS` maps each MAV_CMD to its handler.
"""

from __future__ import annotations

from autopilot.mavlink.commands.action import ACTION
from autopilot.mavlink.commands.failure import FAILURE
from autopilot.mavlink.commands.info import INFO
from autopilot.mavlink.commands.mission import MISSION
from autopilot.mavlink.commands.request import CommandRequest, Handler
from autopilot.mavlink.commands.telemetry import TELEMETRY

COMMANDS: dict[int, Handler] = {**ACTION, **MISSION, **INFO, **TELEMETRY, **FAILURE}
"""MAV_CMD → its handler: every command this vehicle carries out."""

__all__ = ["COMMANDS", "CommandRequest", "Handler"]
