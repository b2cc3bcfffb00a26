"""Fuzz targets: one datagram in, the real decoding and handling code, invariants checked (no I/O).

Each target takes the bytes of one datagram as a hostile peer would send it and runs the code that
meets it in the running vehicle, with nothing catching exceptions in between (the ground interface
logs and survives a service's exception; here it is a finding):

* ``codec`` — :meth:`MavlinkCodec.decode_datagram` of a ground link, with signing off and on: what
  comes out is never an unknown or bad-data message, never from system or component 0, and with
  signing on only signed frames or the discovery allow-list;
* ``services`` — every message that decodes goes to a fresh vehicle's vehicle, parameter and mission
  services, as the ground interface hands them on; afterwards every parameter is finite and in its
  declared range, every stored plan passes the plan checks, and the telemetry of the vehicle encodes;
* ``simlink`` — the datagram arrives on the simulator link of a fresh vehicle
  (:meth:`SimLink.on_datagram`); afterwards the estimate, when there is one, is finite.

``tools/fuzz_coverage.py`` drives them under atheris (coverage-guided) and replays the corpus kept in
``tests/fuzz_corpus/<target>/``.
"""

from __future__ import annotations

import math
import random
from collections.abc import Callable

from pymavlink.dialects.v20 import common as m2

from autopilot.airframe import Frame, load_builtin_vehicle
from autopilot.clock import LockstepClock
from autopilot.core import FlightCore
from autopilot.health import LoopHealthReport
from autopilot.mavlink.codec import MavlinkCodec
from autopilot.mavlink.encoders import ENCODERS
from autopilot.mavlink.hil import (
    HIL_GPS,
    HIL_SENSOR,
    HIL_STATE_QUATERNION,
    hil_gps_values,
    hil_sensor_values,
    hil_state_quaternion_values,
)
from autopilot.mavlink.mission_service import MissionService
from autopilot.mavlink.params_service import ParamService
from autopilot.mavlink.signing import Signing
from autopilot.mavlink.simlink import SimLink
from autopilot.mavlink.telemetry import TelemetrySnapshot, snapshot_of
from autopilot.mavlink.vehicle import VehicleService
from autopilot.messages import BaroSample, GpsSample, GroundTruth, ImuSample, MagSample
from autopilot.nav.mission import PLAN_TYPES
from autopilot.nav.mission_checks import validate_plan
from autopilot.params import ParamStore
from tools.mavlink_mutations import handled_frames

ORIGIN_LLA = (47.397742, 8.545594, 488.0)
KEY = bytes(range(32))
GCS_ADDRESS = ("127.0.0.1", 14550)
_LOOP = LoopHealthReport(ticks=0, late_p50_us=0, late_p99_us=0, late_max_us=0, overruns=0, stalls=0,
                         period_us=4000)  # fmt: skip
_ALLOW_UNSIGNED = {m2.MAVLINK_MSG_ID_HEARTBEAT, m2.MAVLINK_MSG_ID_RADIO_STATUS}
_VEHICLE = load_builtin_vehicle(Frame.X)


class InvariantError(AssertionError):
    """An invariant that does not hold after an input (the fuzzer reports it as a crash)."""


def _check(ok: bool, what: str) -> None:
    if not ok:
        raise InvariantError(what)


def check_decoded(msgs: list[object], signed_only: bool) -> None:
    """What a ground link's decoder hands on: never unknown, bad data or id 0; signed when required."""
    for msg in msgs:
        kind = msg.get_type()  # type: ignore[attr-defined]
        _check(not kind.startswith("UNKNOWN") and kind != "BAD_DATA", f"dispatched {kind}")
        _check(msg.get_srcSystem() != 0 and msg.get_srcComponent() != 0, f"{kind} from id 0")  # type: ignore[attr-defined]
        if signed_only:
            signed = bool(getattr(msg, "_signed", False))
            _check(signed or msg.get_msgId() in _ALLOW_UNSIGNED, f"unsigned {kind} passed")  # type: ignore[attr-defined]


_PLAIN = MavlinkCodec(1, 1)
_SIGNED = MavlinkCodec(1, 1)
_SIGNING = Signing()
_SIGNING.attach(_SIGNED.mav)
_SIGNING.set_key(KEY)


def codec_target(data: bytes) -> None:
    """``codec``: a ground link's decoder, signing off and on."""
    check_decoded(list(_PLAIN.decode_datagram(data)), signed_only=False)
    check_decoded(list(_SIGNED.decode_datagram(data)), signed_only=True)


class _Vehicle:
    """A fresh vehicle's core and ground services (ground truth at the origin, on the ground)."""

    def __init__(self) -> None:
        self.params = ParamStore({})
        self.core = FlightCore(_VEHICLE, self.params, ground_truth=True, origin_lla=ORIGIN_LLA)
        self.codec = MavlinkCodec(1, 1)
        self.now_us = 50_000_000
        self.missions = MissionService(self.core.mission_store, MavlinkCodec(1, 1), system_id=1)
        self.param_service = ParamService(self.params, MavlinkCodec(1, 1), system_id=1,
                                          on_change=lambda _n, _v: self.core.apply_params())  # fmt: skip
        self.service = VehicleService(
            self.codec,
            system_id=1,
            navigator=self.core.navigator,
            snapshot=self.snapshot,
            state=self.core.state,
            clock_us=lambda: self.now_us,
            on_reboot=self.core.reboot,
            mission_current=lambda: self.missions.mission_current(self.now_us).msg,
        )

    def snapshot(self) -> TelemetrySnapshot:
        return snapshot_of(self.core, now_us=self.now_us, sim_healthy=True, loop=_LOOP)


def services_target(data: bytes) -> None:
    """``services``: the decoded messages through the vehicle, parameter and mission services."""
    v = _Vehicle()
    for msg in v.codec.decode_datagram(data):
        v.now_us += 20_000
        for service in (v.service, v.param_service, v.missions):
            for out in service.handle(msg, GCS_ADDRESS, v.now_us):
                v.codec.encode(out.msg)  # what goes back must encode
    for p in v.params:
        value = v.params.get(p.name)
        _check(math.isfinite(value) and p.min <= value <= p.max, f"{p.name} = {value}")
    for plan_type in PLAN_TYPES:
        rejection = validate_plan(plan_type, v.core.mission_store.items(plan_type))
        _check(rejection is None, f"stored plan {plan_type} invalid: {rejection}")
    snap = v.snapshot()
    for encode in ENCODERS.values():
        msg = encode(v.codec, snap)
        if msg is not None:
            v.codec.encode(msg)


def simlink_target(data: bytes) -> None:
    """``simlink``: the datagram on a fresh vehicle's simulator link."""
    core = FlightCore(_VEHICLE, ParamStore({}), lockstep=True)
    sim = SimLink(core, LockstepClock(), system_id=1, sim_addr=("127.0.0.1", 9))
    sim.on_datagram(data, ("127.0.0.1", 4560))
    state = core.state()
    if state is not None:
        values = (*state.pos_enu_m, *state.vel_enu_m_s, *state.q_enu_flu)
        _check(all(map(math.isfinite, values)), f"estimate not finite: {state}")


TARGETS: dict[str, Callable[[bytes], None]] = {
    "codec": codec_target,
    "services": services_target,
    "simlink": simlink_target,
}


def seed_inputs(target: str) -> dict[str, bytes]:
    """The seed inputs of ``target`` by file name: one valid frame of each message it handles."""
    rng = random.Random(20261217)
    if target != "simlink":
        return {f"seed-{k:02d}": f for k, f in enumerate(handled_frames(rng))}
    plant = MavlinkCodec(1, 200)

    imu = ImuSample(4000, (0.0, 0.0, 9.81), (0.0, 0.0, 0.0))
    sensor = plant.pack(
        HIL_SENSOR, hil_sensor_values(imu, MagSample(4000, (0.2, 0.0, -0.4)), BaroSample(4000, 955.0, 15.0))
    )
    fix = GpsSample(4000, 47.397742, 8.545594, 488.0, (0.0, 0.0, 0.0), 0.5, 0.8, 3, 10)
    gps = plant.pack(HIL_GPS, hil_gps_values(fix))
    truth = GroundTruth(4000, 47.397742, 8.545594, 488.0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0),
                        (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 9.81))  # fmt: skip
    state = plant.pack(HIL_STATE_QUATERNION, hil_state_quaternion_values(truth))
    return {"seed-sensor": sensor, "seed-gps-sensor": gps + sensor, "seed-truth": state}
