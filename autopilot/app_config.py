"""The configuration of one flight-controller process (what ``autopilot`` parses its arguments into)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from autopilot.airframe import Vehicle
from autopilot.mavlink.link import LinkConfig
from autopilot.params import ParamStore
from autopilot.setpoint_script import ScriptItem
from autopilot.trajectories import ReferenceTrajectory


@dataclass(frozen=True, slots=True)
class AppConfig:
    """Configuration of one flight-controller process.

    Attributes:
        vehicle: the shared vehicle description.
        params: parameter values (the one table of :mod:`autopilot.params`).
        instance: instance number N (system id 1+N).
        sim_host: simulator address.
        sim_port: simulator UDP port (4560+N by default).
        lockstep: drive the loops from simulated time (True) or from the wall clock (False).
        ground_truth: fly on HIL_STATE_QUATERNION instead of the estimator.
        script: scripted setpoints, or None (stay disarmed).
        trajectory: a reference trajectory to fly instead (:mod:`autopilot.trajectories`), or None.
        duration_s: simulated seconds to run, then exit (None: until stopped).
        log_dir: where flight.csv and summary.json go at exit (None: nowhere).
        sim_timeout_s: wall time without simulator messages that counts as "simulator lost" [s].
        links: MAVLink ground links (empty: no ground interface).
        params_file: where parameter changes persist (None: not persisted).
        busy_poll_us: in lockstep, after a tick poll the simulator socket for the next sensor datagram
            for up to this long [µs] before sleeping in the event loop (0: never); see
            :func:`autopilot.runtime.busy_poll` for why, and the cost (a busy core).
        origin_lla: geodetic origin of the local frame ``(lat [deg], lon [deg], alt [m AMSL])``, as
            PX4's ``commander set_ekf_origin`` sets it (None: the first GPS fix; with ``ground_truth``
            the first truth sample).
        pace_factor: in lockstep, the plant's speed factor F (0: none, or as fast as it goes); F > 0
            also measures each tick's start against F × real time (:class:`autopilot.health.PaceLateness`).
        signing_key: the MAVLink 2 signing key file (:mod:`autopilot.mavlink.signing`; None: no file,
            signing only from a SETUP_SIGNING over a secure link, not kept).
    """

    vehicle: Vehicle
    params: ParamStore
    instance: int = 0
    sim_host: str = "127.0.0.1"
    sim_port: int = 4560
    lockstep: bool = True
    ground_truth: bool = False
    script: tuple[ScriptItem, ...] | None = None
    trajectory: ReferenceTrajectory | None = None
    duration_s: float | None = None
    log_dir: Path | None = None
    sim_timeout_s: float = 0.15
    links: tuple[LinkConfig, ...] = ()
    params_file: Path | None = None
    busy_poll_us: int = 0
    origin_lla: tuple[float, float, float] | None = None
    signing_key: Path | None = None
    pace_factor: float = 0.0
