"""The autopilot's simulator link over a real loopback socket: a bad transport (safety E3, E4).

The test plays the plant with a plain UDP socket: it packs HIL_SENSOR frames with the project's codec
and hands the datagrams to :meth:`SimLink.on_datagram` as the event loop would; the link's answers
arrive on the test's socket.
"""

from __future__ import annotations

import math
import socket
from collections.abc import AsyncIterator

import pytest

from autopilot.airframe import Frame, load_builtin_vehicle
from autopilot.clock import LockstepClock
from autopilot.core import FlightCore
from autopilot.mavlink.codec import MavlinkCodec
from autopilot.mavlink.hil import HIL_SENSOR, hil_sensor_values, pack_hil_gps
from autopilot.mavlink.simlink import SimLink
from autopilot.messages import ActuatorOutputs, BaroSample, GpsSample, ImuSample, MagSample
from autopilot.params import ParamStore

PLANT = MavlinkCodec(1, 200)


def sensor(t_us: int, **bad: float) -> bytes:
    """A HIL_SENSOR datagram of a level, still vehicle at ``t_us``; ``bad`` overrides wire fields by index
    name (``accel_x``, ``mag_x``, ``pressure``)."""
    wire = list(
        hil_sensor_values(
            ImuSample(t_us, (0.0, 0.0, 9.81), (0.0, 0.0, 0.0)),
            MagSample(t_us, (0.2, 0.0, -0.4)),
            BaroSample(t_us, 955.0, 15.0),
        )
    )
    index = {"accel_x": 1, "gyro_z": 6, "mag_x": 7, "pressure": 10}
    for name, value in bad.items():
        wire[index[name]] = value
    return PLANT.pack(HIL_SENSOR, tuple(wire))


@pytest.fixture
async def link() -> AsyncIterator[tuple[SimLink, socket.socket]]:
    plant = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    plant.bind(("127.0.0.1", 0))
    plant.settimeout(2.0)
    core = FlightCore(load_builtin_vehicle(Frame.X), ParamStore({}), lockstep=True)
    sim = SimLink(core, LockstepClock(), system_id=1, sim_addr=plant.getsockname())
    await sim.open()
    try:
        yield sim, plant
    finally:
        sim.close()
        plant.close()


def _answer(sim: SimLink, t_us: int) -> None:
    sim.send_actuators(ActuatorOutputs(t_us, (0.0, 0.0, 0.0, 0.0), False, True))


async def test_duplicate_and_late_frames_are_dropped_and_counted(link: tuple[SimLink, socket.socket]) -> None:
    sim, plant = link
    core, c = sim.core, sim.counters
    t = 0
    for _ in range(400):  # 1.6 s of samples, past the first second of the timeline
        t += 4_000
        sim.on_datagram(sensor(t), ("127.0.0.1", 0))
        _answer(sim, t)
    while True:  # the answers so far (the plant would have read each one)
        try:
            plant.settimeout(0.0)
            plant.recv(300)
        except BlockingIOError:
            break
    plant.settimeout(2.0)
    assert (c.sensor_messages, c.time_restarts) == (400, 0)
    # the same frame again: the plant did not get our answer, so the answer goes again
    sim.on_datagram(sensor(t), ("127.0.0.1", 0))
    assert (c.duplicate_sensor_messages, c.answers_repeated) == (1, 1)
    again = PLANT.decode_datagram(plant.recv(300))
    assert [m.get_type() for m in again] == ["HIL_ACTUATOR_CONTROLS"]
    assert again[0].time_usec == t
    # a late frame, 5 steps old: dropped, the clock and the estimate stay where they are
    sim.on_datagram(sensor(t - 20_000), ("127.0.0.1", 0))
    assert c.late_sensor_messages == 1
    assert core.sensor_time_us == t
    assert sim.clock.now_us() == t
    # a time far back is a restart, not a late frame
    sim.on_datagram(sensor(4_000), ("127.0.0.1", 0))
    assert c.time_restarts == 1
    assert c.sensor_messages == 401


async def test_stale_gps_is_not_fused_twice(link: tuple[SimLink, socket.socket]) -> None:
    sim, _ = link
    fix = GpsSample(100_000, 47.397742, 8.545594, 488.0, (0.0, 0.0, 0.0), 0.5, 0.8, 3, 10)
    datagram = pack_hil_gps(PLANT, fix)
    sim.on_datagram(datagram, ("127.0.0.1", 0))
    sim.on_datagram(datagram, ("127.0.0.1", 0))
    assert (sim.counters.gps_messages, sim.counters.stale_gps_messages) == (2, 1)


@pytest.mark.parametrize(
    ("bad", "valid"),
    [
        ({"accel_x": math.nan}, (False, True, True)),
        ({"gyro_z": math.inf}, (False, True, True)),
        ({"mag_x": math.nan}, (True, False, True)),
        ({"pressure": -math.inf}, (True, True, False)),
    ],
)
async def test_a_non_finite_reading_invalidates_that_sensor_and_never_reaches_the_estimate(
    link: tuple[SimLink, socket.socket], bad: dict[str, float], valid: tuple[bool, bool, bool]
) -> None:
    sim, _ = link
    core = sim.core
    t = 0
    for _ in range(50):
        t += 4_000
        sim.on_datagram(sensor(t), ("127.0.0.1", 0))
        core.after_output(t)
    for _ in range(200):  # 0.8 s of unusable readings of one sensor: longer than its timeout
        t += 4_000
        sim.on_datagram(sensor(t, **bad), ("127.0.0.1", 0))
        core.after_output(t)
        est = core.estimator.state()
        assert all(map(math.isfinite, (*est.pos_enu_m, *est.vel_enu_m_s, *est.q_enu_flu)))
    got = core.sensor_validity.valid(core.sensor_time_us)
    assert (got.imu, got.mag, got.baro) == valid
    assert sim.counters.invalid_sensor_groups == 200
    assert sim.clock.now_us() == t  # time moves on: the link is not stalled by a bad reading
    assert core.health(t).sensors_ok is valid[0]  # no IMU: arming refused
