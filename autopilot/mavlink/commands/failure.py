"""MAV_CMD_INJECT_FAILURE, as PX4 implements it (MAVSDK's Failure plugin sends it).

Refused (DENIED, with a STATUSTEXT) unless ``SYS_FAILURE_EN`` is 1, as PX4 refuses it. A failure acts
where a real one would:

* sensors (GPS, baro, mag, accel, gyro) and motors fail in the plant, so the estimator and the
  controller meet them honestly: the request is forwarded to the plant over the simulator link
  (:attr:`VehicleService.inject_failure`), which applies the units and types it models
  (:mod:`sitl.faults`) and answers; this command is ACCEPTED once forwarded;
* the battery fails in the autopilot's simulated pack (:mod:`autopilot.battery`): OFF or WRONG report
  an empty pack (the battery failsafe then acts), OK restores it;
* the MAVLink signal fails in the autopilot: OFF stops every outgoing message on the ground links
  (the ground station sees the vehicle vanish; commands still arrive, so OK restores it).

Other units and types get UNSUPPORTED, as PX4 answers.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING

from pymavlink.dialects.v20 import common as m2

from autopilot.mavlink.commands.request import CommandRequest, Handler
from autopilot.mavlink.service import Outgoing

if TYPE_CHECKING:
    from autopilot.battery import SimBattery
    from autopilot.mavlink.ground import GroundInterface
    from autopilot.mavlink.vehicle import VehicleService

PLANT_UNITS = frozenset(
    {
        m2.FAILURE_UNIT_SENSOR_GYRO,
        m2.FAILURE_UNIT_SENSOR_ACCEL,
        m2.FAILURE_UNIT_SENSOR_MAG,
        m2.FAILURE_UNIT_SENSOR_BARO,
        m2.FAILURE_UNIT_SENSOR_GPS,
        m2.FAILURE_UNIT_SYSTEM_MOTOR,
    }
)
PLANT_TYPES = frozenset(
    {
        m2.FAILURE_TYPE_OK,
        m2.FAILURE_TYPE_OFF,
        m2.FAILURE_TYPE_STUCK,
        m2.FAILURE_TYPE_GARBAGE,
        m2.FAILURE_TYPE_WRONG,
        m2.FAILURE_TYPE_INTERMITTENT,
    }
)


def inject_failure(v: VehicleService, req: CommandRequest) -> list[Outgoing]:
    """param1 the FAILURE_UNIT, param2 the FAILURE_TYPE, param3 the instance (0: all)."""
    if v.nav.params.get_int("SYS_FAILURE_EN") != 1:
        return req.refuse("Failure injection disabled: set SYS_FAILURE_EN to 1")
    p1, p2, p3, _ = req.params
    if not all(math.isfinite(x) and abs(x) < 1e6 for x in (p1, p2, p3)):
        return req.refuse("Failure injection: unit, type and instance must be numbers")
    unit, kind, instance = round(p1), round(p2), round(p3)
    if unit in PLANT_UNITS and kind in PLANT_TYPES:
        if unit == m2.FAILURE_UNIT_SYSTEM_MOTOR and not 0 <= instance <= 4:
            return req.refuse(f"Failure injection: motor instance {instance} (0 all, 1-4)")
        if v.inject_failure is None:
            return req.refuse("Failure injection: no simulator link", m2.MAV_RESULT_FAILED)
        v.inject_failure(unit, kind, instance)
        return [req.ack(m2.MAV_RESULT_ACCEPTED), req.statustext(_text(unit, kind, instance))]
    if unit == m2.FAILURE_UNIT_SYSTEM_BATTERY and kind in (
        m2.FAILURE_TYPE_OK,
        m2.FAILURE_TYPE_OFF,
        m2.FAILURE_TYPE_WRONG,
    ):
        v.battery_failed(kind != m2.FAILURE_TYPE_OK)
        return [req.ack(m2.MAV_RESULT_ACCEPTED), req.statustext(_text(unit, kind, instance))]
    if unit == m2.FAILURE_UNIT_SYSTEM_MAVLINK_SIGNAL and kind in (m2.FAILURE_TYPE_OK, m2.FAILURE_TYPE_OFF):
        out = [req.ack(m2.MAV_RESULT_ACCEPTED), req.statustext(_text(unit, kind, instance))]
        v.mute(kind == m2.FAILURE_TYPE_OFF)
        return out
    return req.refuse(f"Failure injection: unit {unit} type {kind} not supported", m2.MAV_RESULT_UNSUPPORTED)


def _text(unit: int, kind: int, instance: int) -> str:
    u = m2.enums["FAILURE_UNIT"][unit].name.removeprefix("FAILURE_UNIT_").lower()
    k = m2.enums["FAILURE_TYPE"][kind].name.removeprefix("FAILURE_TYPE_").lower()
    return f"Failure injected: {u}{instance or ''} {k}"


FAILURE: dict[int, Handler] = {m2.MAV_CMD_INJECT_FAILURE: inject_failure}


def attach_failures(
    ground: GroundInterface, to_simulator: Callable[[int, int, int], None], battery: SimBattery
) -> None:
    """Give every link's vehicle service what :func:`inject_failure` reaches: the simulator link, the
    simulated battery and the ground links themselves."""

    def fail_battery(failed: bool) -> None:
        battery.failed = failed

    for service in ground.vehicle_services:
        service.inject_failure = to_simulator
        service.battery_failed = fail_battery
        service.mute = ground.mute
