"""Signing over a real UDP link (safety matrix C1): 10⁴ unsigned and 10⁴ wrongly signed frames of each
dangerous type reach a vehicle whose signing is on, and none of them does anything.

The attacker uses the ground station's own identity (255/190), the strongest case: its frames sit in
the very stream the real, correctly signing ground station uses. Every 20 rounds the real ground station
sends a signed PING and waits for its answer (the sentinel of :meth:`Gcs.exchange`), which paces the flood
to what the vehicle reads (no datagram is lost in a socket buffer, so the counters must be exact) and
collects everything the vehicle sent meanwhile: not one COMMAND_ACK, PARAM_VALUE or mission reply.
"""

from __future__ import annotations

import random
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as m2

from autopilot.mavlink.codec import MavlinkCodec
from autopilot.mavlink.signing import save_key, wall_timestamp
from sitl.supervisor import Child
from sitl.testing import SitlVehicle
from tests.sitl.gcs import GCS_COMPID, GCS_SYSID, VEHICLE, Gcs, armable
from tests.sitl.procs import PAIR_CPU, read_json, stop_pair

pytestmark = pytest.mark.sitl

ROUNDS = 10_000
PACE = 20  # rounds between two sentinels
KEY = random.Random(20261217).randbytes(32)
WRONG = random.Random(1).randbytes(32)
_ANSWERS = {"COMMAND_ACK", "PARAM_VALUE", "MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_ACK"}


def _signed(codec: MavlinkCodec, key: bytes) -> MavlinkCodec:
    s = codec.mav.signing
    s.secret_key, s.sign_outgoing, s.link_id, s.timestamp = key, True, 0, wall_timestamp()
    return codec


def _attack_frames(key: bytes | None) -> list[bytes]:
    """One of each of the seven types, unsigned (``key`` None) or signed with a wrong key."""
    codec = MavlinkCodec(GCS_SYSID, GCS_COMPID)
    if key is not None:
        _signed(codec, key)
    mav = codec.mav
    return [
        codec.encode(m)
        for m in (
            mav.command_long_encode(*VEHICLE, m2.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 21196, 0, 0, 0, 0, 0),
            mav.command_long_encode(*VEHICLE, m2.MAV_CMD_DO_SET_MODE, 0, 1, 4, 5, 0, 0, 0, 0),
            mav.command_long_encode(*VEHICLE, m2.MAV_CMD_DO_FLIGHTTERMINATION, 0, 1, 0, 0, 0, 0, 0, 0),
            mav.param_set_encode(*VEHICLE, b"MPC_XY_CRUISE", 9.0, m2.MAV_PARAM_TYPE_REAL32),
            mav.set_position_target_local_ned_encode(
                0, *VEHICLE, m2.MAV_FRAME_LOCAL_NED, 0b110111111000, 0, 0, -5, 0, 0, 0, 0, 0, 0, 0, 0
            ),
            mav.mission_count_encode(*VEHICLE, 3, 0),
            mav.setup_signing_encode(*VEHICLE, list(WRONG), 0),
        )
    ]


@dataclass
class Signed:
    gcs: Gcs
    plant: Child
    autopilot: Child
    out_dir: Path


@pytest.fixture
def signed_vehicle(sitl_vehicle: Callable[..., SitlVehicle], tmp_path: Path) -> Iterator[Signed]:
    key_file = tmp_path / "signing.key"
    save_key(key_file, KEY)
    vehicle = sitl_vehicle(seed=2, cpu=PAIR_CPU, autopilot_args=("--signing-key", str(key_file)))
    plant, autopilot = vehicle.plant, vehicle.autopilot
    gcs: Gcs | None = None
    try:
        gcs = Gcs(vehicle.gcs_port)
        _signed(gcs.codec, KEY)
        gcs.exchange()  # a signed HEARTBEAT and PING: the vehicle streams to the peers it heard from
        gcs.first(armable, 60.0, "SYS_STATUS with the pre-arm check passed")
        yield Signed(gcs, plant, autopilot, vehicle.log_dir)
    finally:
        if gcs is not None:
            gcs.close()


def test_ten_thousand_frames_of_each_type_unsigned_or_wrongly_signed_do_nothing(
    signed_vehicle: Signed,
) -> None:
    v = signed_vehicle
    gcs = v.gcs
    before = (gcs.state(), gcs.param("MPC_XY_CRUISE").param_value)
    answers: list[str] = []
    for key in (None, WRONG):
        frames = _attack_frames(key)
        for _ in range(0, ROUNDS, PACE):
            for _ in range(PACE):
                for frame in frames:
                    gcs.send_raw(frame)
            answers.extend(m.get_type() for m in gcs.exchange() if m.get_type() in _ANSWERS)
    assert answers == [], f"{len(answers)} answers to frames that should have been refused: {answers[:10]}"
    assert (gcs.state(), gcs.param("MPC_XY_CRUISE").param_value) == before
    # the mission is still empty: the download finds no items
    listing = gcs.exchange(gcs.mav.mission_request_list_encode(*VEHICLE, 0))
    assert [m.count for m in listing if m.get_type() == "MISSION_COUNT"] == [0]
    # the genuine, signed ground station is still served (a command the vehicle answers)
    reply = gcs.command(m2.MAV_CMD_REQUEST_MESSAGE, m2.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    assert reply.result == m2.MAV_RESULT_ACCEPTED, reply.describe()
    stop_pair(v.autopilot, v.plant)  # summary.json is written at exit
    summary = read_json(v.out_dir / "summary.json")
    assert summary["signing"] == {"unsigned": 7 * ROUNDS, "bad_signature": 7 * ROUNDS}, summary["signing"]
    print(f"signing: {summary['signing']}, answers 0")
