"""E5: the autopilot killed (SIGKILL) in flight and started again: the plant stops the rotors on its own
within its actuator timeout, and the autopilot comes back disarmed, with its parameters and its signing
key as they were."""

from __future__ import annotations

import hashlib
import signal
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as m2

from autopilot.mavlink.signing import wall_timestamp
from tests.sitl.gcs import ACCEPTED, NAN, Gcs, armable
from tests.sitl.procs import start_autopilot, start_plant, stop_pair

pytestmark = pytest.mark.sitl

KEY = hashlib.sha256(b"e5").digest()


def _gcs(autopilot_line: str) -> Gcs:
    gcs = Gcs(int(autopilot_line.split("gcs link on 127.0.0.1:")[1].split(",", maxsplit=1)[0]))
    s = gcs.mav.signing
    s.secret_key, s.sign_outgoing, s.timestamp = KEY, True, wall_timestamp()
    gcs.exchange()  # a HEARTBEAT and a PING: the link streams to those it has heard from
    return gcs


def test_autopilot_killed_in_flight_restarts_disarmed_with_params_and_key(tmp_path: Path) -> None:
    params_file, key_file = tmp_path / "params.toml", tmp_path / "signing.key"
    params_file.write_text("MIS_TAKEOFF_ALT = 6.0\nCOM_DISARM_PRFLT = 60.0\n", encoding="utf-8")
    key_file.write_bytes(KEY)
    key_file.chmod(0o600)
    args = ("--params-file", str(params_file), "--signing-key", str(key_file))
    plant, port = start_plant(tmp_path / "sitl", "--seed", "6")
    autopilot = start_autopilot(port, tmp_path / "ap1", *args)
    try:
        _, line = autopilot.wait_line(r"gcs link on 127\.0\.0\.1:\d+", 60.0)
        gcs = _gcs(line)
        gcs.first(armable, 60.0, "an armable vehicle")
        # a parameter changed over MAVLink persists in the params file
        gcs.exchange(gcs.mav.param_set_encode(1, 1, b"MPC_XY_CRUISE", 7.5, m2.MAV_PARAM_TYPE_REAL32))
        assert gcs.param("MPC_XY_CRUISE").param_value == pytest.approx(7.5)
        assert gcs.command(m2.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == ACCEPTED
        takeoff = gcs.command(m2.MAV_CMD_NAV_TAKEOFF, NAN, NAN, NAN, NAN, NAN, NAN, NAN)
        assert takeoff.result in (ACCEPTED, m2.MAV_RESULT_IN_PROGRESS), takeoff.describe()
        gcs.first(lambda m: m.get_type() == "GLOBAL_POSITION_INT" and m.relative_alt > 5500, 60.0, "6 m up")
        autopilot.signal(signal.SIGKILL)
        # the plant's own rule: no actuator message for 0.5 s of wall time, rotors stopped
        plant.wait_line(r"no actuator message for 0\.5 s of wall time: rotors stopped", 10.0)
        autopilot.wait(10.0)
        gcs.close()
        again = start_autopilot(port, tmp_path / "ap2", *args)
        try:
            _, line = again.wait_line(r"gcs link on 127\.0\.0\.1:\d+", 60.0)
            gcs = _gcs(line)
            hb = gcs.first(lambda m: m.get_type() == "HEARTBEAT", 30.0, "a signed HEARTBEAT")
            assert not hb.base_mode & m2.MAV_MODE_FLAG_SAFETY_ARMED
            assert hb.get_header().incompat_flags & 0x01  # the vehicle signs: the key came back
            assert gcs.param("MPC_XY_CRUISE").param_value == pytest.approx(7.5)
            assert gcs.param("MIS_TAKEOFF_ALT").param_value == pytest.approx(6.0)
            # signing is still required: an unsigned PARAM_SET changes nothing
            unsigned = Gcs(gcs.vehicle[1])
            unsigned.send(
                unsigned.mav.param_set_encode(1, 1, b"MPC_XY_CRUISE", 3.0, m2.MAV_PARAM_TYPE_REAL32)
            )
            unsigned.close()
            assert gcs.param("MPC_XY_CRUISE").param_value == pytest.approx(7.5)
        finally:
            gcs.close()
            stop_pair(again, plant)
    finally:
        stop_pair(autopilot, plant)
