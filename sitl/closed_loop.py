"""One vehicle in one process: the plant, its sensors and failures, and the autopilot's flight core.

``sitl campaign --transport inprocess`` flies its cases here. It is the lockstep exchange of the two
SITL processes with the sockets taken out, in the same order, through the same code at both ends:

1. the plant's sensor readings at ``t`` become HIL_SENSOR / HIL_GPS values (``sitl.bridge``'s
   functions, failures applied to the values as the plant applies them), and the autopilot takes them
   back apart with the decoders its simulator link uses;
2. :class:`~autopilot.core.FlightCore` runs the period at ``t`` (``control``, then ``after_output``, as
   ``autopilot.app`` schedules it) on its own estimate, not on the truth;
3. the actuator outputs travel as HIL_ACTUATOR_CONTROLS values, the motor failures act on the rotor
   speeds, and the plant advances one step with them held.

What is left out is only what lies between: packing to bytes, UDP and the event loops. Link faults
(datagram loss, corruption) need the datagrams and so the UDP transport. Commands a ground station
would send (arm, mission start) are made on the navigator and commander directly, the calls the
MAVLink command handlers make.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path

from autopilot.airframe import Vehicle
from autopilot.core import FlightCore
from autopilot.flight_log import FlightLog
from autopilot.mavlink.hil import (
    hil_actuator_controls_values,
    hil_actuator_outputs,
    hil_gps_sample,
    hil_gps_values,
    hil_sensor_samples,
    hil_sensor_values_flu,
)
from autopilot.messages import GroundTruth
from autopilot.nav.mission import MissionItem, MissionType
from autopilot.nav.types import FlightMode, Outcome
from autopilot.params import ParamStore
from autopilot.setpoint_script import SetpointSource
from sitl.dynamics import Plant, PlantState, plant_array
from sitl.faults import Fault, Faults
from sitl.gusts import GustModel
from sitl.sensors import Home, SensorNoise, SensorSuite
from sitl.truth import TruthLog, ground_truth


class CommandRefusedError(RuntimeError):
    """A command the vehicle refused (the reason its STATUSTEXT would carry)."""


class InProcessVehicle:
    """Plant and flight core stepped together on simulated time (see the module docstring).

    Args:
        vehicle: the shared vehicle description (wind and options as the plant should fly them).
        params: the autopilot's parameters.
        home: the plant's geodetic origin (the autopilot finds it from GNSS, as over UDP).
        noise: sensor-noise sigmas.
        seed: seed of every noise stream and of the failures' garbage readings.
        faults: the plant's failures by simulated time.
        script: the autopilot's setpoint source (a trajectory or script), or None.
        gusts: a gust model added to the vehicle's mean wind each step, or None.
        step_us: simulated time per lockstep step [µs] (the plant's and the autopilot's period).
    """

    def __init__(
        self,
        vehicle: Vehicle,
        params: ParamStore,
        *,
        home: Home,
        noise: SensorNoise,
        seed: int = 0,
        faults: tuple[Fault, ...] = (),
        script: SetpointSource | None = None,
        gusts: GustModel | None = None,
        step_us: int = 4000,
    ) -> None:
        self.vehicle = vehicle
        self.plant = Plant(vehicle)
        self.sensors = SensorSuite(home, noise, seed)
        self.faults = Faults(faults, seed)
        self.gusts = gusts
        self.core = FlightCore(vehicle, params, lockstep=True, script=script)
        # no ground station here: its link-loss clock is the simulated one (never seen, never lost)
        self.core.navigator.commander.link_clock = None
        if self.core.period_us != step_us:
            raise ValueError(
                f"the autopilot's period ({self.core.period_us} µs, LOOP_ATT_HZ) must equal the "
                f"plant's step ({step_us} µs) in one process"
            )
        self.step_s = step_us / 1e6
        self.state: PlantState = self.plant.initial_state()
        self.truth: list[GroundTruth] = []
        """Ground truth of every step, positions about the home (as the UDP harness collects it)."""
        self.texts: list[str] = []
        """What the vehicle said: its navigator's events (STATUSTEXT over MAVLink) and refusals."""
        self.flight_log = FlightLog()
        self.truth_log = TruthLog()
        self.core.row_sink = self.flight_log.record

    @property
    def sim_time_s(self) -> float:
        """Simulated time of the plant [s]."""
        return self.state.time_us / 1e6

    def step(self) -> None:
        """One lockstep step: sensors out, the autopilot's period, the plant's advance."""
        state, core, sensors, faults = self.state, self.core, self.sensors, self.faults
        t_us = state.time_us
        truth = ground_truth(state, sensors.local_frame)
        self.truth.append(truth)
        self.truth_log.record(state)
        self.flight_log.truth(truth)
        y = plant_array(state)
        gps = sensors.gps_fix(state) if sensors.gps_schedule(t_us) else None
        wire = hil_sensor_values_flu(t_us, sensors.sample_array(y, t_us))
        if faults.any:
            wire = faults.sensor(wire, t_us)
            gps = faults.gps(gps, t_us) if gps is not None else None
        if gps is not None:  # HIL_GPS travels ahead of HIL_SENSOR in the plant's datagram
            core.on_gps(hil_gps_sample(hil_gps_values(gps)))
        imu, mag, baro, _ = hil_sensor_samples(wire)
        core.on_sensor(t_us, imu, mag, baro)
        out = hil_actuator_outputs(
            self.vehicle.frame, hil_actuator_controls_values(self.vehicle.frame, core.control(t_us))
        )
        events = core.after_output(t_us)
        if events:
            self.texts.extend(events)
        faults.update(t_us)
        w_max = self.vehicle.rotor_speed_max_rad_s
        n = out.rotor_norm if out.armed else (0.0, 0.0, 0.0, 0.0)
        speeds_rad_s = (n[0] * w_max, n[1] * w_max, n[2] * w_max, n[3] * w_max)
        if faults.any:
            speeds_rad_s = faults.motors(speeds_rad_s, t_us)
        if self.gusts is not None:
            self.plant.set_wind(self.gusts.wind_enu_m_s(t_us))
        y, t_next = self.plant.advance_array(state, speeds_rad_s, self.step_s)
        self.state = self.plant.state_of(y, t_next)

    def run_until(self, done: Callable[[], bool], limit_s: float) -> bool:
        """Step until ``done()`` or simulated ``limit_s`` [s]; True when ``done()`` held."""
        while self.sim_time_s < limit_s:
            if done():
                return True
            self.step()
        return done()

    def _check(self, outcome: Outcome, what: str) -> None:
        if not outcome.ok:
            self.texts.append(outcome.reason)
            raise CommandRefusedError(f"{what} refused: {outcome.reason or outcome.result.name}")

    def upload_mission(self, items: Sequence[MissionItem]) -> None:
        """Store ``items`` as the mission (as a completed MISSION_COUNT … MISSION_ACK upload does).

        Raises:
            autopilot.nav.mission.PlanRejectedError: the plan is refused (its MISSION_ACK result).
        """
        self.core.mission_store.replace(MissionType.MISSION, items)

    def arm(self) -> None:
        """MAV_CMD_COMPONENT_ARM_DISARM(1): CommandRefusedError with the reason when refused."""
        now = self.state.time_us
        self._check(self.core.navigator.commander.arm(now, self.core.state()), "arming")

    def start_mission(self) -> None:
        """MAV_CMD_MISSION_START: AUTO.MISSION from the current item."""
        now = self.state.time_us
        self._check(self.core.navigator.set_mode(FlightMode.AUTO_MISSION, now, self.core.state()), "mission")

    def armable(self) -> bool:
        """The pre-arm checks pass now (what ``SitlVehicle.wait_armable`` waits for over MAVLink)."""
        core = self.core
        return core.navigator.commander.prearm_check(self.state.time_us, core.state()) is None

    def write_logs(self, log_dir: Path) -> None:
        """``flight.csv``, ``summary.json`` and ``truth.csv`` into ``log_dir``, as a UDP run writes them."""
        summary: dict[str, object] = {"transport": "inprocess", "sim_time_s": self.sim_time_s}
        self.flight_log.write(log_dir, summary, self.core.origin_lla)
        self.truth_log.write(log_dir / "truth.csv")


def with_wind(vehicle: Vehicle, wind_enu_m_s: tuple[float, float, float]) -> Vehicle:
    """``vehicle`` flying in a mean wind [m/s, ENU] (as ``sitl plant --wind`` sets it)."""
    return replace(vehicle, wind_enu_m_s=wind_enu_m_s, options=replace(vehicle.options, wind=True))
