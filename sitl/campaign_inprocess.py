"""Flying one scenario case in one process (``sitl campaign --transport inprocess``).

The same case as :mod:`sitl.campaign` flies over UDP, on :class:`sitl.closed_loop.InProcessVehicle`:
the same plant, sensors, failures and flight core, stepped together without sockets. A trajectory is
the autopilot's setpoint source from t = 0 (``autopilot --trajectory``); waypoints and ``.plan`` items
are stored as the mission the MAVLink upload would store, then armed and started once the pre-arm
checks pass, and the case ends when the vehicle has disarmed (or at the time limit).
"""

from __future__ import annotations

from pathlib import Path

from autopilot.airframe import Frame, Vehicle, load_builtin_vehicle, load_vehicle
from autopilot.messages import GroundTruth
from autopilot.nav.mission import DEG_E7, MissionItem
from autopilot.params import ParamStore
from sitl.closed_loop import InProcessVehicle, with_wind
from sitl.faults import Fault, parse_fault
from sitl.gusts import GustModel
from sitl.link_faults import is_link_fault
from sitl.qgc_plan import PlanItem, load_plan, waypoint_mission
from sitl.scenario import Scenario
from sitl.sensors import DEFAULT_HOME, Home, SensorNoise

ARMABLE_WITHIN_S = 60.0
"""Simulated seconds a mission case waits for the pre-arm checks (estimator converged, GNSS fix)."""


def vehicle_of(scenario: Scenario) -> Vehicle:
    """The scenario's vehicle, in its mean wind."""
    if scenario.vehicle_file is not None:
        vehicle = load_vehicle(scenario.vehicle_file)
    else:
        vehicle = load_builtin_vehicle(Frame.parse(scenario.frame))
    return with_wind(vehicle, scenario.wind_enu_m_s) if any(scenario.wind_enu_m_s) else vehicle


def plant_faults(scenario: Scenario) -> tuple[Fault, ...]:
    """The scenario's failures; ValueError for link faults (they need datagrams: the UDP transport)."""
    link = [f for f in scenario.faults if is_link_fault(f)]
    if link:
        raise ValueError(f"link faults {', '.join(link)} need the UDP transport (--transport udp)")
    return tuple(parse_fault(f) for f in scenario.faults)


def mission_items(items: list[PlanItem]) -> list[MissionItem]:
    """The MissionItems an upload of ``items`` stores (MISSION_ITEM_INT fields, first item current)."""
    return [_mission_item(i, it) for i, it in enumerate(items)]


def _mission_item(seq: int, it: PlanItem) -> MissionItem:
    return MissionItem(
        seq=seq, frame=it.frame, command=it.command, current=int(seq == 0), autocontinue=int(it.autocontinue),
        param1=it.param1, param2=it.param2, param3=it.param3, param4=it.param4,
        x=round(it.lat_deg / DEG_E7), y=round(it.lon_deg / DEG_E7), z=it.alt_m,
    )  # fmt: skip


def build(scenario: Scenario) -> InProcessVehicle:
    """The vehicle of ``scenario``, at t = 0 on the ground at home."""
    home = Home(*scenario.home) if scenario.home is not None else DEFAULT_HOME
    gusts = (
        GustModel(scenario.wind_enu_m_s, scenario.gust_m_s, seed=scenario.seed)
        if scenario.gust_m_s > 0.0
        else None
    )
    vehicle = vehicle_of(scenario)
    if gusts is not None and not any(scenario.wind_enu_m_s):
        vehicle = with_wind(vehicle, (0.0, 0.0, 0.0))
    return InProcessVehicle(
        vehicle,
        ParamStore(dict(scenario.params)),
        home=home,
        noise=SensorNoise().scaled(scenario.noise_scale),
        seed=scenario.seed,
        faults=plant_faults(scenario),
        script=scenario.trajectory,
        gusts=gusts,
    )


def fly(
    scenario: Scenario, log_dir: Path, mission_end_s: float
) -> tuple[list[GroundTruth], list[str], float]:
    """Fly ``scenario`` (a mission until disarmed or simulated ``mission_end_s``); its truth samples,
    what the vehicle said, and the simulated seconds flown.

    The logs (``flight.csv``, ``truth.csv``, ``summary.json``) go to ``log_dir`` whatever happens.

    Raises:
        ValueError: a scenario this transport cannot fly (link faults) or a bad parameter.
        RuntimeError: the vehicle never became armable, or refused the mission, arming or start.
    """
    vehicle = build(scenario)
    try:
        traj = scenario.trajectory
        if traj is not None:
            vehicle.run_until(lambda: False, traj.end_s + 2.0)
        else:
            items = list(load_plan(scenario.plan).items) if scenario.plan is not None else None
            if items is None:
                home = scenario.home or (DEFAULT_HOME.lat_deg, DEFAULT_HOME.lon_deg, DEFAULT_HOME.alt_amsl_m)
                items = waypoint_mission(scenario.waypoints, home)
            if not vehicle.run_until(vehicle.armable, ARMABLE_WITHIN_S):
                raise RuntimeError(f"not armable within {ARMABLE_WITHIN_S:g} simulated s")
            vehicle.upload_mission(mission_items(items))
            vehicle.arm()
            vehicle.start_mission()
            nav = vehicle.core.navigator
            vehicle.run_until(lambda: not nav.armed, mission_end_s)
    finally:
        vehicle.write_logs(log_dir)
    return vehicle.truth, vehicle.texts, vehicle.sim_time_s
