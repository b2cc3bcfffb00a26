"""Flying one scenario case over UDP with the real processes, and judging it (``sitl campaign``).

A case is a :class:`sitl.scenario.Scenario`. It starts a vehicle (:func:`sitl.testing.start_vehicle`,
lockstep at full speed) and flies what the scenario says:

* a trajectory: the autopilot flies it itself (``autopilot --trajectory``), from t = 0; the case ends
  two seconds after the manoeuvre; tracking is judged from one second into the manoeuvre to its end;
* waypoints (E, N, U about home) or a QGroundControl ``.plan``: uploaded over the ground-station link
  with the MAVLink mission protocol, as a ground station does (waypoints become NAV_TAKEOFF, one
  NAV_WAYPOINT each, NAV_RETURN_TO_LAUNCH), then ARM and MISSION_START; the case ends when the vehicle
  has disarmed again (or at the time limit).

The criteria are judged on the plant's ground truth (:mod:`sitl.metrics`) and the autopilot's own log
lines (the failsafe expected). Every failure to fly (a process that does not start, a refused upload,
a timeout) is the case's ``error``, never an exception out of :func:`run_case`.
"""

from __future__ import annotations

import time
import traceback
from pathlib import Path
from typing import Any

from autopilot.trajectories import ReferenceTrajectory
from sitl.campaign_report import CaseResult
from sitl.metrics import judge, measure
from sitl.qgc_plan import PlanItem, load_plan, waypoint_mission
from sitl.scenario import Scenario
from sitl.testing import SitlVehicle, VehicleSpec, start_vehicle

DEFAULT_TIME_LIMIT_S = 300.0
"""Simulated seconds a mission case may take when the scenario sets no time limit."""


def mission_end_s(limit_s: float) -> float:
    """Simulated time [s] a mission case is flown to at most: past its limit, so that a slow mission is
    judged by the time-limit criterion rather than cut short."""
    return limit_s * 1.05 + 10.0


_ARMED = 128  # MAV_MODE_FLAG_SAFETY_ARMED


def trajectory_argument(traj: ReferenceTrajectory) -> str:
    """``autopilot --trajectory``'s text for ``traj``."""
    fields = {
        "alt_m": traj.alt_m, "duration_s": traj.duration_s, "radius_m": traj.radius_m,
        "freq_hz": traj.freq_hz, "hover_s": traj.hover_s, "yaw_rad": traj.yaw_rad,
    }  # fmt: skip
    text = ",".join(f"{k}={v!r}" for k, v in fields.items())
    return f"{traj.kind}:{text},step_enu_m={'/'.join(repr(v) for v in traj.step_enu_m)}"


def _spec(scenario: Scenario) -> VehicleSpec:
    wind = scenario.wind_enu_m_s if any(scenario.wind_enu_m_s) else None
    return VehicleSpec(
        frame=scenario.frame,
        vehicle=scenario.vehicle_file,
        home=scenario.home,
        params=dict(scenario.params),
        seed=scenario.seed,
        faults=scenario.faults,
        noise_scale=scenario.noise_scale,
        wind_enu_m_s=wind,
        gust_m_s=scenario.gust_m_s,
        trajectory=trajectory_argument(scenario.trajectory) if scenario.trajectory is not None else None,
    )


TRANSPORTS = ("udp", "inprocess")
"""How a case flies: the two real processes over UDP, or plant and flight core in one process."""


def run_case(scenario: Scenario, log_dir: Path, transport: str = "udp") -> CaseResult:
    """Fly ``scenario`` with its logs in ``log_dir`` over ``transport`` and judge it (never raises for
    a failed flight)."""
    started = time.monotonic()
    vehicle: SitlVehicle | None = None
    sim_s = 0.0
    try:
        traj = scenario.trajectory
        limit = scenario.criteria.time_limit_s or DEFAULT_TIME_LIMIT_S
        if transport == "inprocess":
            # the flight core and its filters load only where a case flies in process: the plant
            # process imports this module's siblings too and should start fast
            from sitl import campaign_inprocess  # noqa: PLC0415

            samples, texts, sim_s = campaign_inprocess.fly(scenario, log_dir, mission_end_s(limit))
        elif transport == "udp":
            vehicle = start_vehicle(_spec(scenario), log_dir)
            if traj is not None:
                vehicle.wait_until(lambda: vehicle.sim_time_s >= traj.end_s + 2.0, traj.end_s + 30.0,
                                   what="the end of the trajectory")  # fmt: skip
            else:
                _fly_mission(vehicle, scenario, limit)
            samples = vehicle.truth_history
            texts = [text for _, _, text in vehicle.autopilot.lines]
            sim_s = vehicle.sim_time_s
        else:
            raise ValueError(f"transport {transport!r}: expected one of {', '.join(TRANSPORTS)}")
        if traj is not None:
            window: tuple[float, float] | None = (traj.hover_s + 1.0, traj.end_s)
            reference: Any = lambda t: traj.reference(t)[0]  # noqa: E731
        else:
            window, reference = None, None
        metrics = measure(samples, reference, window)
        failures = tuple(judge(metrics, scenario.criteria, texts))
        error = None
    except Exception as exc:  # a case that cannot fly is a result, not a crash
        metrics, failures = None, ()
        sim_s = vehicle.sim_time_s if vehicle is not None else sim_s
        error = f"{type(exc).__name__}: {exc}" if str(exc) else traceback.format_exc(limit=3)
    finally:
        if vehicle is not None:
            vehicle.stop()
    return CaseResult(scenario.source, scenario.name, scenario.case, failures, error, metrics,
                      time.monotonic() - started, sim_s, log_dir)  # fmt: skip


def _fly_mission(vehicle: SitlVehicle, scenario: Scenario, limit: float) -> None:
    items = (
        list(load_plan(scenario.plan).items)
        if scenario.plan is not None
        else waypoint_mission(scenario.waypoints, vehicle.home)
    )
    vehicle.wait_armable()
    conn = vehicle.mavlink()
    upload_mission(conn, items)
    _command(conn, 400, 1.0)  # MAV_CMD_COMPONENT_ARM_DISARM
    _command(conn, 300, 0.0, 0.0)  # MAV_CMD_MISSION_START
    armed = [True]

    def disarmed() -> bool:
        while (msg := conn.recv_match(type="HEARTBEAT", blocking=False)) is not None:
            if msg.get_srcSystem() == 1 and msg.get_srcComponent() == 1:
                armed[0] = bool(msg.base_mode & _ARMED)
        return not armed[0]

    try:
        vehicle.wait_until(disarmed, mission_end_s(limit), what="the end of the mission (disarmed)")
    except AssertionError:
        if vehicle.sim_time_s < limit:
            raise  # not a slow mission: the simulation stopped or a process died
        # the time limit passed: judged by the criteria (time_limit_s), not an error


def upload_mission(conn: Any, items: list[PlanItem], timeout_s: float = 10.0) -> None:
    """The MAVLink mission protocol (MISSION_COUNT, answer each MISSION_REQUEST[_INT], MISSION_ACK).

    Raises:
        RuntimeError: no request within ``timeout_s`` (wall), or an ACK other than ACCEPTED.
    """
    conn.mav.mission_count_send(1, 1, len(items), 0)
    while True:
        msg = conn.recv_match(type=["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"], blocking=True,
                              timeout=timeout_s)  # fmt: skip
        if msg is None:
            raise RuntimeError("mission upload: the vehicle stopped asking for items")
        if msg.get_type() == "MISSION_ACK":
            if msg.type != 0:
                raise RuntimeError(f"mission upload refused: MISSION_ACK type {msg.type}")
            return
        item = items[msg.seq]
        conn.mav.mission_item_int_send(
            1, 1, msg.seq, item.frame, item.command, 0, int(item.autocontinue),
            item.param1, item.param2, item.param3, item.param4,
            round(item.lat_deg * 1e7), round(item.lon_deg * 1e7), item.alt_m, 0,
        )  # fmt: skip


def _command(conn: Any, command: int, *params: float, timeout_s: float = 10.0) -> None:
    values = (*params, *([0.0] * (7 - len(params))))
    conn.mav.command_long_send(1, 1, command, 0, *values)
    while True:
        ack = conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=timeout_s)
        if ack is None:
            raise RuntimeError(f"no COMMAND_ACK for command {command}")
        if ack.command == command and ack.result != 5:  # 5: IN_PROGRESS, the result follows
            if ack.result != 0:
                raise RuntimeError(f"command {command} refused: MAV_RESULT {ack.result}")
            return
