"""What the plant process is told (:class:`PlantConfig`) and what it counts (:class:`PlantCounters`)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from autopilot.airframe import Vehicle
from sitl.faults import Fault
from sitl.link_faults import LinkFault
from sitl.sensors import Home, SensorNoise


@dataclass(frozen=True, slots=True)
class PlantConfig:
    """Everything the plant process needs.

    Attributes:
        vehicle: the shared vehicle description.
        home: geodetic origin of the plant's ENU frame.
        noise: sensor noise (``SensorNoise.IDEAL`` for ideal sensors).
        seed: seed of every random stream.
        host: address to bind.
        port: UDP port to bind (0: any free port; the bound port is printed).
        step_us: simulated time per lockstep step [µs] (250 Hz default).
        speed_factor: 0 = as fast as the controller answers; F > 0 = F × real time.
        actuator_timeout_s: wall time without actuator messages before the rotors are stopped [s].
        resend_s: in lockstep, wall time without the answer to a step before its sensor datagram
            goes again (a lost datagram; the autopilot drops the duplicate, or answers it again
            when its own answer was the one lost) [s].
        duration_s: simulated seconds to run, then exit (None: until stopped).
        truth_log: CSV file for the ground-truth trajectory (None: no log).
        truth_out: also send each step's HIL_STATE_QUATERNION to this ``(host, port)``, for a test
            harness that follows the flight as it happens (:mod:`sitl.testing`; None: only to the
            controller).
        summary_json: JSON file for the run's counters at exit (None: none).
        faults: failures scheduled in simulated time (``--fault``, :mod:`sitl.faults`).
        gust_m_s: 1-sigma gusts about the vehicle's mean wind [m/s] (:mod:`sitl.gusts`; 0: none).
        link_faults: faults of the link scheduled in simulated time (``--fault link_…``,
            :mod:`sitl.link_faults`).
        busy_poll_us: in lockstep, poll the socket for the controller's answer for up to this long
            [µs] before sleeping in the event loop (0: never). A sleeping process on another core is
            woken by an inter-processor interrupt, tens of µs on a virtual machine; a polling one
            sees the datagram at once. Costs a busy core; meant for two otherwise idle cores.
    """

    vehicle: Vehicle
    home: Home
    noise: SensorNoise
    seed: int = 0
    host: str = "127.0.0.1"
    port: int = 4560
    step_us: int = 4000
    speed_factor: float = 0.0
    actuator_timeout_s: float = 0.5
    resend_s: float = 0.02
    duration_s: float | None = None
    truth_log: Path | None = None
    truth_out: tuple[str, int] | None = None
    summary_json: Path | None = None
    busy_poll_us: int = 0
    faults: tuple[Fault, ...] = ()
    link_faults: tuple[LinkFault, ...] = ()
    gust_m_s: float = 0.0


@dataclass(slots=True)
class PlantCounters:
    """What the plant counted (published in the summary)."""

    steps: int = 0
    actuator_messages: int = 0
    lockstep_timeouts: int = 0
    controller_losses: int = 0
    stale_actuators: int = 0
    sensor_resends: int = 0
