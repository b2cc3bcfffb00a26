"""A :class:`VehicleService` on a real :class:`FlightCore`, wired as ``autopilot.app`` wires it, with no
simulator and no sockets.

The core runs in ground-truth mode: each control period gets an empty sensor sample and a
:class:`GroundTruth` in the core's own local frame (as ``sitl.inprocess.fly`` feeds it). The truth is
an ideal vehicle: where the test puts it, or, while the core flies, where its last trajectory setpoint
was. Messages travel as on the wire: a GCS codec (255/190) encodes, the vehicle's codec decodes, the
service answers, and its answers are encoded and decoded back. Two clocks, both simulated: the
autopilot's (``sim_us``, what the flight logic sees) and the link's wall clock (``wall_us``).
"""

from __future__ import annotations

from typing import Any

from autopilot.airframe import Frame, load_builtin_vehicle
from autopilot.core import FlightCore
from autopilot.geodesy import LocalFrame
from autopilot.health import LoopHealthReport
from autopilot.mavlink.codec import MavlinkCodec, MAVLinkMessage
from autopilot.mavlink.mission_service import MissionService
from autopilot.mavlink.service import Address, Outgoing
from autopilot.mavlink.telemetry import TelemetrySnapshot, snapshot_of
from autopilot.mavlink.vehicle import VehicleService
from autopilot.messages import BaroSample, GroundTruth, ImuSample, MagSample
from autopilot.nav.types import FlightMode
from autopilot.params import ParamStore
from autopilot.rotation import Vec3, euler_to_quat

ORIGIN_LLA = (47.397742, 8.545594, 488.0)
GCS: Address = ("127.0.0.1", 14550)
GCS_IDS = (255, 190)
VEHICLE_IDS = (1, 1)
ZERO3: Vec3 = (0.0, 0.0, 0.0)
LOOP = LoopHealthReport(ticks=1000, late_p50_us=12.0, late_p99_us=80.0, late_max_us=400.0, overruns=1,
                        stalls=0, period_us=4000)  # fmt: skip
Reply = tuple[MAVLinkMessage, Address | None]


class VehicleBench:
    """The service under test and the core behind it (see the module docstring)."""

    def __init__(self, params: dict[str, float] | None = None, frame: Frame = Frame.X) -> None:
        self.params = ParamStore(params or {})
        self.core = FlightCore(
            load_builtin_vehicle(frame), self.params, ground_truth=True, origin_lla=ORIGIN_LLA
        )
        self.local = LocalFrame(*ORIGIN_LLA)
        self.sim_us = 1_000_000
        self.wall_us = 50_000_000
        self.pos: Vec3 = ZERO3
        self.vel: Vec3 = ZERO3
        self.yaw = 0.0
        self.has_truth = False
        self.reboots = 0
        self.vehicle = MavlinkCodec(*VEHICLE_IDS)
        self.gcs = MavlinkCodec(*GCS_IDS)
        self.missions = MissionService(self.core.mission_store, MavlinkCodec(*VEHICLE_IDS), system_id=1)
        self.service = VehicleService(
            self.vehicle,
            system_id=1,
            navigator=self.core.navigator,
            snapshot=self.snapshot,
            state=self.core.state,
            clock_us=lambda: self.sim_us,
            on_reboot=self._reboot,
            mission_current=lambda: self.missions.mission_current(self.wall_us).msg,
        )

    @property
    def nav(self) -> Any:
        return self.core.navigator

    def _reboot(self) -> None:
        self.reboots += 1
        self.core.reboot()

    def snapshot(self) -> TelemetrySnapshot:
        return snapshot_of(self.core, now_us=self.sim_us, sim_healthy=self.has_truth, loop=LOOP)

    # --- the vehicle -------------------------------------------------------------------------------------

    def put(self, pos: Vec3, vel: Vec3 = ZERO3, yaw: float | None = None) -> None:
        """Where the vehicle is (it has a state from the next period on)."""
        self.pos, self.vel = pos, vel
        self.yaw = self.yaw if yaw is None else yaw
        self.has_truth = True

    def period(self) -> tuple[str, ...] | None:
        """One control period at ``sim_us``: sample, truth, control, after-output; then time moves on."""
        core, t = self.core, self.sim_us
        # level, still readings: the sensors count as valid (the core flies on the truth below)
        imu, mag, baro = (
            ImuSample(t, (0.0, 0.0, 9.81), ZERO3),
            MagSample(t, (0.2, 0.0, -0.4)),
            BaroSample(t, 955.0, 15.0),
        )
        core.on_sensor(t, imu, mag, baro)
        if self.has_truth:
            lat, lon, alt = self.local.enu_to_geodetic(*self.pos)
            q = euler_to_quat(0.0, 0.0, self.yaw)
            core.on_truth(
                GroundTruth(t, lat, lon, alt, self.pos, self.vel, q, ZERO3, (0.0, 0.0, 9.81)), local=True
            )
        core.control(t)
        events = core.after_output(t)
        self.sim_us += core.period_us
        self.wall_us += core.period_us
        return events

    def periods(self, n: int = 5) -> list[str]:
        """``n`` periods (5: one navigator run at 250/50 Hz); the navigator's events in them."""
        events: list[str] = []
        for _ in range(n):
            events += self.period() or ()
        return events

    def ready(self, pos: Vec3 = ZERO3, yaw: float = 0.0) -> None:
        """A state at ``pos`` and a few periods (home, a first navigator run)."""
        self.put(pos, yaw=yaw)
        for _ in range(10):
            self.period()

    def fly(self, seconds: float) -> None:
        """Periods in which the ideal vehicle follows the core's trajectory setpoint."""
        for _ in range(round(seconds * 1e6 / self.core.period_us)):
            self.period()
            sp = self.core.last_sp
            if self.nav.armed and sp is not None and sp.pos_enu_m is not None:
                x, y, z = sp.pos_enu_m
                self.put((x, y, max(0.0, z)), sp.vel_enu_m_s or ZERO3, sp.yaw_rad)

    def airborne(self, height_m: float = 5.0) -> None:
        """Armed, taken off and holding ``height_m`` up in AUTO.LOITER (through the navigator directly)."""
        self.ready()
        state = self.core.state()
        assert self.nav.commander.arm(self.sim_us, state).ok
        assert self.nav.takeoff(self.sim_us, state, height_m).ok
        for _ in range(40):
            self.fly(0.5)
            if self.nav.mode is FlightMode.AUTO_LOITER:
                break
        self.fly(2.0)
        assert self.nav.mode is FlightMode.AUTO_LOITER
        assert abs(self.pos[2] - height_m) < 0.01

    # --- the link ------------------------------------------------------------------------------------------

    def _back(self, out: list[Outgoing]) -> list[Reply]:
        replies = []
        for o in out:
            (msg,) = self.gcs.decode_datagram(self.vehicle.encode(o.msg))
            replies.append((msg, o.to))
        return replies

    def send(self, msg: MAVLinkMessage, *, wall_step_us: int = 2_000_000) -> list[Reply]:
        """``msg`` from the GCS, ``wall_step_us`` of link time after the previous one (by default beyond the
        retransmission window); the answers with their addresses."""
        self.wall_us += wall_step_us
        (received,) = self.vehicle.decode_datagram(self.gcs.encode(msg))
        return self._back(self.service.handle(received, GCS, self.wall_us))

    def long(self, cmd: int, *params: float, target: tuple[int, int] = VEHICLE_IDS, **kw: int) -> list[Reply]:
        p = (*params, *([0.0] * (7 - len(params))))
        return self.send(self.gcs.mav.command_long_encode(*target, cmd, 0, *p), **kw)

    def int_(
        self, cmd: int, frame: int, p: tuple[float, float, float, float], x: int, y: int, z: float
    ) -> list[Reply]:
        return self.send(self.gcs.mav.command_int_encode(*VEHICLE_IDS, frame, cmd, 0, 0, *p, x, y, z))

    def poll(self, wall_us: int) -> list[MAVLinkMessage]:
        self.wall_us = wall_us
        return [m for m, _ in self._back(self.service.poll(wall_us))]


def ack_of(replies: list[Reply], cmd: int) -> MAVLinkMessage:
    """The one COMMAND_ACK of ``cmd`` (sent to the GCS, targeted at it)."""
    acks = [(m, to) for m, to in replies if m.get_type() == "COMMAND_ACK"]
    assert len(acks) == 1, replies
    ack, to = acks[0]
    assert ack.command == cmd
    assert to == GCS
    assert (ack.target_system, ack.target_component) == GCS_IDS
    return ack


def texts(replies: list[Reply]) -> list[str]:
    return [m.text for m, _ in replies if m.get_type() == "STATUSTEXT"]


def types(replies: list[Reply]) -> list[str]:
    return [m.get_type() for m, _ in replies]
