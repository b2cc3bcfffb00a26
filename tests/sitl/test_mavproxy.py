"""The vehicle driven by the real MAVProxy (1.8.75) over its GCS link, the way an operator types commands.

MAVProxy runs interactive with stdin piped and kept open (EOF makes it exit); every command is written only
after the output it depends on has been seen, and the assertions are on what MAVProxy prints.
Connection: ``--master=udpout:127.0.0.1:<gcs port>``; the vehicle answers the address it heard from.

Notes on MAVProxy 1.8.75 with a PX4 vehicle (see ../shared/docs/gcs-and-simulator-interfaces.md §1):

* ``mode LOITER`` / ``mode POSCTL`` send nothing (``required argument is not a float``), so modes are set with
  ``long DO_SET_MODE <base_mode> <main> <sub>``;
* ``takeoff ALT`` sends NAV_TAKEOFF with param7 = ALT, which PX4 reads as AMSL, so the climb is commanded with
  ``long NAV_TAKEOFF 0 0 0 nan nan nan nan`` (altitude from MIS_TAKEOFF_ALT);
* "Mode X" is announced at most every 2 s (wall clock), the prompt changes at once.
"""

from __future__ import annotations

import hashlib
import math
import os
import re
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest

from autopilot.messages import GroundTruth
from autopilot.rotation import quat_yaw
from sitl.supervisor import Child, ChildError
from sitl.testing import SitlVehicle
from tests.sitl.procs import PAIR_CPU

pytestmark = pytest.mark.sitl

LOITER = "long DO_SET_MODE 29 4 3"  # CUSTOM_MODE_ENABLED|AUTO|GUIDED|STABILIZE, AUTO, LOITER
LAND = "long DO_SET_MODE 29 4 6"
POSCTL = "long DO_SET_MODE 81 3 0"  # CUSTOM_MODE_ENABLED|STABILIZE|MANUAL_INPUT, POSCTL
RELATIVE_ALT = re.compile(r"GLOBAL_POSITION_INT \{.*relative_alt : (-?\d+)")


class MavProxy:
    """A MAVProxy process: write command lines, wait for the lines it prints after a given point."""

    def __init__(self, proc: Child) -> None:
        self.proc = proc

    def mark(self) -> int:
        return self.proc.line_count

    def send(self, command: str) -> int:
        """Write one command line; returns the mark of the output that follows it."""
        since = self.mark()
        assert self.proc.send_line(command), self.proc.text()
        return since

    def expect(
        self,
        pattern: str,
        since: int,
        timeout_s: float,
        accept: Callable[[re.Match[str]], bool] = lambda m: True,
    ) -> tuple[float, re.Match[str], int]:
        """First stdout line after ``since`` matching ``pattern`` (and ``accept``): (time, match, index)."""
        return self.proc.wait_match(pattern, timeout_s, stream="out", since=since, accept=accept)

    def command(self, command: str, *patterns: str, timeout_s: float = 10.0) -> list[re.Match[str]]:
        """Send ``command``, then expect each of ``patterns`` in order after it."""
        since = self.send(command)
        matches = []
        for pattern in patterns:
            _, m, since = self.expect(pattern, since, timeout_s)
            matches.append(m)
        return matches

    def close(self) -> None:
        """EOF on stdin (MAVProxy exits), then SIGTERM/SIGKILL whatever is left."""
        self.proc.stop(timeout_s=5.0)


@dataclass
class Session:
    plant: Child
    autopilot: Child
    mavproxy: MavProxy
    vehicle: SitlVehicle


def start_mavproxy(gcs_port: int, tmp_path: Path) -> MavProxy:
    """Real MAVProxy from this interpreter's environment; all its state (logs, tlog, .parm) in tmp_path."""
    state = tmp_path / "mavproxy"
    state.mkdir()
    args = [
        sys.executable,
        "-m",
        "MAVProxy.mavproxy",
        f"--master=udpout:127.0.0.1:{gcs_port}",
        f"--state-basedir={state}",
        "--aircraft=vehicle",
    ]
    env = dict(os.environ, HOME=str(tmp_path))
    env.pop("DISPLAY", None)
    return MavProxy(Child("mavproxy", args, cwd=state, env=env, stdin_pipe=True))


def _session(
    sitl_vehicle: Callable[..., SitlVehicle], tmp_path: Path, *autopilot_args: str
) -> Iterator[Session]:
    vehicle = sitl_vehicle(seed=2, cpu=PAIR_CPU, autopilot_args=autopilot_args)
    mavproxy = start_mavproxy(vehicle.gcs_port, tmp_path)
    try:
        yield Session(vehicle.plant, vehicle.autopilot, mavproxy, vehicle)
    finally:
        mavproxy.close()


@pytest.fixture
def session(sitl_vehicle: Callable[..., SitlVehicle], tmp_path: Path) -> Iterator[Session]:
    yield from _session(sitl_vehicle, tmp_path)


@pytest.fixture
def secure_session(sitl_vehicle: Callable[..., SitlVehicle], tmp_path: Path) -> Iterator[Session]:
    """The GCS link marked secure (the first SETUP_SIGNING is accepted there), the key kept in a file."""
    key = str(tmp_path / "signing.key")
    yield from _session(sitl_vehicle, tmp_path, "--secure-link", "gcs", "--signing-key", key)


def connect(mp: MavProxy) -> int:
    """Heartbeat seen, then the parameter download (MAVFTP NAKed → PARAM_REQUEST_LIST); returns its size."""
    _, _, at = mp.expect(r"Detected vehicle 1:1 on link 0$", 0, 30.0)
    _, _, at = mp.expect(r"online system 1$", at, 10.0)
    _, _, at = mp.expect(r"Mode LOITER$", at, 10.0)  # PX4 AUTO.LOITER on the ground after boot
    _, m, _ = mp.expect(r"Received (\d+) parameters$", at, 30.0)
    return int(m.group(1))


def test_params_arm_takeoff_modes_land(session: Session) -> None:
    mp = session.mavproxy
    assert connect(mp) > 0
    # parameters: a float and a byte-wise encoded PX4 integer, shown from the downloaded cache
    mp.command("param show MIS_TAKEOFF_ALT", r"^(\S+> )*MIS_TAKEOFF_ALT\s+2\.5$")
    mp.command("param show SYS_AUTOSTART", r"^(\S+> )*SYS_AUTOSTART\s+4001$")
    # set, then read back over the wire (PARAM_REQUEST_READ) until the vehicle reports the new value
    mp.send("param set MIS_TAKEOFF_ALT 5")
    deadline = time.monotonic() + 10.0
    while True:
        (m,) = mp.command("param fetch MIS_TAKEOFF_ALT", r"MIS_TAKEOFF_ALT = (\S+)$")
        if float(m.group(1)) == 5.0 or time.monotonic() > deadline:
            break
    assert m.group(0) == "MIS_TAKEOFF_ALT = 5.0000000"
    mp.command("param show MIS_TAKEOFF_ALT", r"^(\S+> )*MIS_TAKEOFF_ALT\s+5\.0$")

    # arm: the ACK, then the armed flag in HEARTBEAT
    mp.command("arm throttle", r"Got COMMAND_ACK: COMPONENT_ARM_DISARM: ACCEPTED$", r"^(\S+> )*ARMED$")
    # take off to MIS_TAKEOFF_ALT (param7 NaN): a long action, acked IN_PROGRESS while it climbs; the end
    # comes as a STATUSTEXT and the final ACCEPTED (in either order)
    takeoff_mark = mp.send("long NAV_TAKEOFF 0 0 0 nan nan nan nan")
    mp.expect(r"Got COMMAND_ACK: NAV_TAKEOFF: IN_PROGRESS$", takeoff_mark, 10.0)
    mp.expect(r"AP: Takeoff complete: holding$", takeoff_mark, 30.0)
    mp.expect(r"Got COMMAND_ACK: NAV_TAKEOFF: ACCEPTED$", takeoff_mark, 10.0)
    mp.command(POSCTL, r"Got COMMAND_ACK: DO_SET_MODE: ACCEPTED$", r"Mode POSCTL$")
    # altitude from the GLOBAL_POSITION_INT stream as MAVProxy prints it (relative_alt in mm)
    since = mp.send("watch GLOBAL_POSITION_INT")
    _, m, _ = mp.expect(RELATIVE_ALT.pattern, since, 30.0, lambda m: int(m.group(1)) >= 4000)
    mp.send("watch")
    assert 4000 <= int(m.group(1)) <= 6000

    # LOITER holds the altitude; watched for 2.5 s (which also outlasts MAVProxy's 2 s mode-announce throttle)
    mp.command(LOITER, r"Got COMMAND_ACK: DO_SET_MODE: ACCEPTED$", r"Mode LOITER$")
    since = mp.send("watch GLOBAL_POSITION_INT")
    t_loiter = time.monotonic()
    alts: list[int] = []

    def held(m: re.Match[str]) -> bool:
        alts.append(int(m.group(1)))
        return time.monotonic() - t_loiter > 2.5

    mp.expect(RELATIVE_ALT.pattern, since, 10.0, held)
    mp.send("watch")
    assert len(alts) > 10
    assert all(4000 <= a <= 6000 for a in alts), alts

    # land: touchdown is reported (STATUSTEXT) and the vehicle disarms itself (HEARTBEAT), on the ground
    since = mp.send(LAND)
    _, _, since = mp.expect(r"Got COMMAND_ACK: DO_SET_MODE: ACCEPTED$", since, 10.0)
    _, _, since = mp.expect(r"Mode LAND$", since, 10.0)
    mp.expect(r"AP: Landed$", since, 30.0)
    mp.expect(r"^(\S+> )*DISARMED$", since, 30.0)
    (m,) = mp.command("status GLOBAL_POSITION_INT", RELATIVE_ALT.pattern)
    assert abs(int(m.group(1))) < 300


def test_rc_overrides_fly_posctl_then_their_loss_returns(session: Session) -> None:
    """MAVProxy's ``rc CHANNEL PWM`` (RC_CHANNELS_OVERRIDE at 10 Hz; PX4's map: 1 roll, 2 pitch,
    3 throttle, 4 yaw; 1000-1500-2000 us) flies POSCTL: throttle up climbs, pitch up flies forward
    along the nose, centred holds; ``rc clear`` releases every channel: the loss failsafe."""
    mp, v = session.mavproxy, session.vehicle
    connect(mp)
    for ch in (1, 2, 3, 4):
        mp.send(f"rc {ch} 1500")
    mp.command(POSCTL, r"Got COMMAND_ACK: DO_SET_MODE: ACCEPTED$", r"Mode POSCTL$")
    mp.command("arm throttle", r"Got COMMAND_ACK: COMPONENT_ARM_DISARM: ACCEPTED$", r"^(\S+> )*ARMED$")

    def truth() -> GroundTruth:
        t = v.truth
        assert t is not None
        return t

    mp.send("rc 3 1800")  # climb stick: expo_deadzone(0.6) of MPC_Z_VEL_MAX_UP, 0.97 m/s
    v.wait_until(lambda: truth().pos_enu_m[2] > 4.0, 30.0, what="4 m up")
    mp.send("rc 3 1500")
    v.wait_until(lambda: abs(truth().vel_enu_m_s[2]) < 0.05, 20.0, what="the climb to stop")
    yaw = quat_yaw(truth().q_enu_flu)
    nose = (math.cos(yaw), math.sin(yaw))

    def forward_m_s() -> float:
        ve, vn, _ = truth().vel_enu_m_s
        return ve * nose[0] + vn * nose[1]

    mp.send("rc 2 1800")  # pitch stick 0.6 forward: 0.325 of MPC_VEL_MANUAL, 3.25 m/s along the nose
    v.wait_until(lambda: forward_m_s() > 3.0, 20.0, what="3 m/s forward")
    mp.send("rc 2 1500")
    v.wait_until(lambda: math.hypot(*truth().vel_enu_m_s[:2]) < 0.1, 20.0, what="the stop")
    since = mp.send("rc clear")
    mp.expect(r"AP: Failsafe: manual control lost: hold, return in 5 s$", since, 10.0)
    mp.expect(r"Mode RTL$", since, 30.0)


def test_arm_disarm_arm(session: Session) -> None:
    """arm / disarm / arm, each sent as soon as the previous one is acknowledged: the vehicle ends armed.

    MAVProxy sends every command with confirmation 0 (a first transmission). The second arm equals the first
    (same params and source) and follows it within milliseconds, but it is a new command all the same, to be
    executed, not answered from a retransmission cache.
    """
    mp = session.mavproxy
    connect(mp)
    ack = r"Got COMMAND_ACK: COMPONENT_ARM_DISARM: ACCEPTED$"
    for command in ("arm throttle", "disarm", "arm throttle"):  # MAVProxy's disarm targets component 0
        mp.command(command, ack)
    since = mp.send("watch HEARTBEAT")  # prints "< HEARTBEAT {...}" received and "> HEARTBEAT {...}" sent
    _, m, _ = mp.expect(r"< HEARTBEAT \{type : 2, .*base_mode : (\d+),", since, 5.0)
    assert int(m.group(1)) & 128, f"the first HEARTBEAT after the last arm's ACK is disarmed: {m.group(0)}"
    mp.expect(r"^(\S+> )*ARMED$", since, 5.0)


def test_signing_setup_then_the_right_key_works_and_a_wrong_one_is_refused(
    secure_session: Session, tmp_path: Path
) -> None:
    """C1/C5 with MAVProxy's ``signing`` module: ``signing setup`` sends SETUP_SIGNING (key = SHA-256 of
    the passphrase) over the secure GCS link; then commands signed with that key are answered, and the
    same commands signed with a wrong key get no answer and change nothing; the key file is mode 0600."""
    mp = secure_session.mavproxy
    assert connect(mp) > 0  # (MAVProxy loads its signing module by default)
    mp.command("signing setup correcthorse", r"AP: Signing enabled$", timeout_s=10.0)
    key_file = tmp_path / "signing.key"
    assert key_file.stat().st_mode & 0o777 == 0o600
    assert key_file.read_bytes() == hashlib.sha256(b"correcthorse").digest()
    mp.command("arm throttle", r"Got COMMAND_ACK: COMPONENT_ARM_DISARM: ACCEPTED$", r"^(\S+> )*ARMED$")
    # a wrong key: the vehicle drops the frames (no ACK) and stays armed
    mp.send("signing key batterystaple")
    since = mp.send("disarm")
    with pytest.raises(ChildError, match="no line matching"):
        mp.expect(r"Got COMMAND_ACK: COMPONENT_ARM_DISARM", since, 3.0)
    # the right key again: answered
    mp.send("signing key correcthorse")
    mp.command("disarm", r"Got COMMAND_ACK: COMPONENT_ARM_DISARM: ACCEPTED$", r"^(\S+> )*DISARMED$")
    summary_text = secure_session.autopilot.text()
    assert "correcthorse" not in summary_text
    assert key_file.read_bytes().hex() not in summary_text
