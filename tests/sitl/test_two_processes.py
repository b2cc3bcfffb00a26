"""The plant and the autopilot as two real processes over UDP (issue 3), in lockstep at full speed."""

from __future__ import annotations

import math
import os
import random
import re
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from autopilot import runtime
from autopilot.mavlink.codec import MavlinkCodec
from sitl import placement
from tests.sitl.procs import (
    attitude_error_deg,
    fly,
    read_csv,
    read_json,
    spawn,
    start_autopilot,
    start_plant,
    yaw_enu,
)

pytestmark = pytest.mark.sitl
FRAMES = ["x", "+"]


def estimate_errors(flight: dict[str, list[float]], after_s: float) -> tuple[float, float]:
    """RMS position error [m] and RMS attitude error [deg] of the estimate against ground truth."""
    t = np.array(flight["time_us"]) / 1e6
    keep = t >= t[0] + after_s
    est = np.column_stack([flight[k] for k in ("x_enu_m", "y_enu_m", "z_enu_m")])[keep]
    tru = np.column_stack([flight[k] for k in ("truth_x_enu_m", "truth_y_enu_m", "truth_z_enu_m")])[keep]
    pos_rms = float(np.sqrt(np.mean(np.sum((est - tru) ** 2, axis=1))))
    q_est = np.column_stack([flight[k] for k in ("qw", "qx", "qy", "qz")])[keep]
    q_tru = np.column_stack([flight[k] for k in ("truth_qw", "truth_qx", "truth_qy", "truth_qz")])[keep]
    att = np.array([attitude_error_deg(tuple(a), tuple(b)) for a, b in zip(q_est, q_tru, strict=True)])
    return pos_rms, float(np.sqrt(np.mean(att**2)))


@pytest.mark.parametrize("frame", FRAMES)
def test_takeoff_and_hover_60s_with_estimator(tmp_path: Path, frame: str) -> None:
    # GIVEN default sensor noise WHEN the vehicle takes off to 10 m and hovers for 60 s (simulated)
    fly(tmp_path, "0:0,0,10", 72.0, frame=frame, seed=3)
    flight = read_csv(tmp_path / "flight.csv")
    # THEN the estimate tracks ground truth (after the 12 s climb and settle)
    pos_rms, att_rms = estimate_errors(flight, after_s=12.0)
    assert pos_rms <= 0.15, f"position RMS {pos_rms:.3f} m"
    assert att_rms <= 1.0, f"attitude RMS {att_rms:.3f} deg"
    t = np.array(flight["time_us"]) / 1e6
    hover = t >= t[0] + 12.0
    z = np.array(flight["truth_z_enu_m"])[hover]
    assert abs(float(np.mean(z)) - 10.0) < 0.2
    assert float(np.max(np.abs(z - 10.0))) < 0.5


def step_overshoot(t: np.ndarray, y: np.ndarray, t0: float, t1: float, start: float, target: float) -> float:
    seg = (t >= t0) & (t < t1)
    frac = (y[seg] - start) / (target - start)
    assert frac[-1] == pytest.approx(1.0, abs=0.05), "did not settle at the target"
    return float(max(0.0, frac.max() - 1.0))


@pytest.mark.parametrize("frame", FRAMES)
def test_ten_metre_steps_north_east_up(tmp_path: Path, frame: str) -> None:
    script = "0:0,0,10;15:0,10,10;35:10,10,10;55:10,10,20"
    fly(tmp_path, script, 75.0, frame=frame, seed=5)
    f = read_csv(tmp_path / "flight.csv")
    t = (np.array(f["time_us"]) - f["time_us"][0]) / 1e6
    x, y, z = (np.array(f[k]) for k in ("truth_x_enu_m", "truth_y_enu_m", "truth_z_enu_m"))
    # overshoot beyond 10 % is a failure on each axis
    assert step_overshoot(t, y, 15.0, 35.0, 0.0, 10.0) <= 0.10  # north
    assert step_overshoot(t, x, 35.0, 55.0, 0.0, 10.0) <= 0.10  # east
    assert step_overshoot(t, z, 55.0, 75.0, 10.0, 20.0) <= 0.10  # up
    # frames across the wire: north is +y inside the plant and north on HIL_STATE_QUATERNION
    truth = read_csv(tmp_path / "truth.csv")
    plant_t = np.array(truth["time_us"]) / 1e6
    north_phase = (plant_t > 30.0) & (plant_t < 35.0)
    assert np.all(np.array(truth["y_enu_m"])[north_phase] > 9.0)  # plant: ENU y is north
    assert np.all(np.abs(np.array(truth["x_enu_m"])[north_phase]) < 1.0)


@pytest.mark.parametrize("frame", FRAMES)
def test_yaw_setpoint_across_180_turns_the_short_way(tmp_path: Path, frame: str) -> None:
    fly(tmp_path, "0:0,0,8,170;12:0,0,8,-170", 20.0, frame=frame, seed=1)
    truth = read_csv(tmp_path / "truth.csv")
    t = np.array(truth["time_us"]) / 1e6
    yaws = np.array(
        [yaw_enu(*q) for q in zip(truth["qw"], truth["qx"], truth["qy"], truth["qz"], strict=True)]
    )
    turning = (t >= 12.0) & (t <= 20.0)
    assert np.min(np.abs(yaws[turning])) > math.radians(150)  # never swings through 0
    final = yaws[turning][-1]
    assert abs(math.remainder(final - math.radians(-170), 2 * math.pi)) < math.radians(3)


def test_ground_truth_mode_flies_on_the_truth_of_each_step(tmp_path: Path) -> None:
    # GIVEN --ground-truth: the plant sends each step's HIL_STATE_QUATERNION after its HIL_SENSOR
    fly(tmp_path, "0:0,0,5;6:5,0,5", 14.0, seed=2, autopilot_args=("--ground-truth",))
    f = read_csv(tmp_path / "flight.csv")
    # THEN every tick flew on the truth of its own time (the logged state is that truth), not the
    # previous step's (which would lag by 4 ms: centimetres at the 2 m/s of the move)
    for axis in ("x", "y", "z"):
        gap = np.abs(np.array(f[f"{axis}_enu_m"]) - np.array(f[f"truth_{axis}_enu_m"]))
        assert float(np.max(gap)) < 1e-6, axis
    assert float(np.max(np.abs(np.diff(f["x_enu_m"])))) > 0.004  # it did move fast enough to tell
    summary = read_json(tmp_path / "summary.json")
    # and waiting for the truth skipped no tick: one per 4 ms step
    assert abs(summary["loop_health"]["ticks"] - 14.0 * 250) <= 1, summary["loop_health"]
    assert summary["loop_health"]["overruns"] == 0
    assert abs(f["x_enu_m"][-1] - 5.0) < 0.3 and abs(f["z_enu_m"][-1] - 5.0) < 0.3


def test_same_seed_is_bit_identical_and_seeds_differ(tmp_path: Path) -> None:
    runs = {}
    for name, seed in (("a", 11), ("b", 11), ("c", 12)):
        fly(tmp_path / name, "0:0,0,5;4:3,0,5", 8.0, seed=seed)
        runs[name] = (tmp_path / name / "truth.csv").read_bytes()
    assert runs["a"] == runs["b"]
    assert runs["a"] != runs["c"]


def _fake_controller_rates(plant_port: int, frame: str, bump_channel: int) -> tuple[float, float]:
    """Act as a PX4-style controller: lift off on all four motors, then raise one wire channel.

    Returns the mean FRD roll and pitch rates from HIL_STATE_QUATERNION during the bump.
    """
    codec = MavlinkCodec(1, 1)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.settimeout(5.0)  # a bound on each receive, not a pacing sleep
    sock.bind(("127.0.0.1", 0))
    plant = ("127.0.0.1", plant_port)
    mav = codec.mav
    sock.sendto(codec.encode(mav.heartbeat_encode(2, 12, 0, 0, 4)), plant)
    rates: list[tuple[float, float]] = []
    hover = 0.72  # ω/ω_max a little above hover (0.71): the vehicle lifts off gently
    try:
        while True:
            data, _ = sock.recvfrom(2048)
            for msg in codec.decode_datagram(data):
                kind = msg.get_type()
                if kind == "HIL_STATE_QUATERNION" and msg.time_usec > 1_500_000:
                    rates.append((msg.rollspeed, msg.pitchspeed))
                if kind != "HIL_SENSOR":
                    continue
                t_s = msg.time_usec / 1e6
                controls = [hover] * 4 + [0.0] * 12
                if t_s > 1.5:
                    controls[bump_channel] = hover + 0.15
                sock.sendto(
                    codec.encode(mav.hil_actuator_controls_encode(msg.time_usec, controls, 129, 1)), plant
                )
                if t_s > 1.7:
                    roll = float(np.mean([r for r, _ in rates]))
                    pitch = float(np.mean([p for _, p in rates]))
                    return roll, pitch
    finally:
        sock.close()


@pytest.mark.parametrize(
    ("frame", "channel", "roll_sign", "pitch_sign"),
    [
        ("x", 0, -1, +1),  # X output 1: front-right → right side up (roll −), nose up (pitch +)
        ("x", 1, +1, -1),  # X output 2: rear-left → left side up, nose down
        ("x", 2, +1, +1),  # X output 3: front-left
        ("x", 3, -1, -1),  # X output 4: rear-right
        ("+", 0, -1, 0),  # + output 1: right
        ("+", 1, +1, 0),  # + output 2: left
        ("+", 2, 0, +1),  # + output 3: front
        ("+", 3, 0, -1),  # + output 4: back
    ],
)
def test_motor_order_on_the_wire(
    tmp_path: Path, frame: str, channel: int, roll_sign: int, pitch_sign: int
) -> None:
    plant, port = start_plant(tmp_path, "--no-noise", "--duration", "5", frame=frame)
    try:
        roll, pitch = _fake_controller_rates(port, frame, channel)
    finally:
        plant.kill()
    for value, sign in ((roll, roll_sign), (pitch, pitch_sign)):
        if sign == 0:
            assert abs(value) < 0.02
        else:
            assert value * sign > 0.05, (roll, pitch)


def test_killed_plant_is_detected_and_reported(tmp_path: Path) -> None:
    # how soon (the 200 ms target) is a figure of tools/bench_watchdog.py; here the margin is one a
    # loaded machine cannot break, while the report itself must say it waited out the timeout
    plant, port = start_plant(tmp_path, "--speed-factor", "1")
    ap = start_autopilot(port, tmp_path, "--script", "0:0,0,3")
    try:
        plant.wait_line(r"controller at", 30.0)
        ap.wait_line(r"status t=\S+ s armed pos_enu=\(\S+, \S+, [12]\.", 30.0)  # airborne, climbing
        plant.signal(signal.SIGKILL)
        t_kill = time.monotonic()
        t_line, line = ap.wait_line(r"simulator lost: no message for \d+ ms", 5.0)
        assert t_line - t_kill <= 2.0, f"{line} after {1000 * (t_line - t_kill):.0f} ms"
        silent_ms = int(line.split("no message for ")[1].split(" ms")[0])
        assert silent_ms >= 150  # sim_timeout_s: not reported before the timeout
        assert ap.running  # reported, not crashed
    finally:
        ap.kill()
        plant.kill()


def test_malformed_datagrams_are_dropped_and_counted(tmp_path: Path) -> None:
    plant, port = start_plant(tmp_path, "--speed-factor", "1", "--duration", "7")
    ap = start_autopilot(port, tmp_path, "--script", "0:0,0,4", "--duration", "6")
    try:
        _, line = ap.wait_line(r"simulator link 127\.0\.0\.1:\d+", 30.0)
        ap_port = int(line.split("simulator link 127.0.0.1:")[1].split()[0])
        plant.wait_line(r"controller at", 30.0)
        rng = random.Random(42)
        valid = MavlinkCodec(9, 9)
        frame_bytes = valid.encode(valid.mav.heartbeat_encode(6, 8, 0, 0, 0))
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            for i in range(60):
                junk = (
                    bytes(rng.randrange(256) for _ in range(rng.randrange(1, 200)))
                    if i % 2
                    else frame_bytes[: rng.randrange(1, len(frame_bytes) - 1)]
                )
                sock.sendto(junk, ("127.0.0.1", port))
                sock.sendto(junk, ("127.0.0.1", ap_port))
        finally:
            sock.close()
        assert ap.exit_code(60.0) == 0
        assert plant.exit_code(60.0) == 0
    finally:
        ap.kill()
        plant.kill()
    plant_summary = read_json(tmp_path / "plant.json")
    ap_summary = read_json(tmp_path / "summary.json")
    assert plant_summary["bad_datagrams"] >= 60
    assert ap_summary["codec"]["bad_datagrams"] >= 60
    # and the flight went on: the vehicle reached its altitude, decoding never stopped
    truth = read_csv(tmp_path / "truth.csv")
    t = np.array(truth["time_us"]) / 1e6
    z_at_end_of_flight = np.array(truth["z_enu_m"])[(t > 5.5) & (t <= 6.0)]
    assert np.all(np.abs(z_at_end_of_flight - 4.0) < 0.5)
    assert ap_summary["sim_time_s"] >= 6.0


def test_plant_survives_a_controller_restart(tmp_path: Path) -> None:
    plant, port = start_plant(tmp_path, "--speed-factor", "1", "--duration", "60")
    first = start_autopilot(port, tmp_path / "ap1", "--script", "0:0,0,3")
    second = None
    try:
        plant.wait_line(r"controller at", 30.0)
        first.wait_line(r"status t=\S+ s armed pos_enu=\(\S+, \S+, [12]\.", 30.0)  # airborne
        first.kill()  # SIGKILL: no goodbye
        plant.wait_line(r"no actuator message for 0\.5 s of wall time: rotors stopped", 5.0)
        second = start_autopilot(port, tmp_path / "ap2", "--script", "0:0,0,2", "--duration", "8")
        plant.wait_line(r"controller is back", 30.0)
        assert second.exit_code(60.0) == 0, second.text()
        plant.terminate()
        assert plant.exit_code(30.0) == 0
    finally:
        first.kill()
        if second is not None:
            second.kill()
        plant.kill()
    # the second controller flew it: at its end the true altitude in its own frame (the local origin it
    # took from its first GPS fix) was the commanded 2 m, and the plant saw the vehicle airborne then
    flown = read_csv(tmp_path / "ap2" / "flight.csv")
    assert flown["truth_z_enu_m"][-1] == pytest.approx(2.0, abs=0.4)
    truth = read_csv(tmp_path / "truth.csv")
    end = np.searchsorted(truth["time_us"], flown["time_us"][-1])
    assert truth["z_enu_m"][min(end, len(truth["z_enu_m"]) - 1)] > 1.0
    assert read_json(tmp_path / "plant.json")["controller_losses"] == 1


def test_wall_clock_mode_flies_in_real_time(tmp_path: Path) -> None:
    fly(tmp_path, "0:0,0,3", 8.0, plant_args=("--speed-factor", "1"), autopilot_args=("--clock", "wall"))
    truth = read_csv(tmp_path / "truth.csv")
    assert truth["z_enu_m"][-1] == pytest.approx(3.0, abs=0.3)
    health = read_json(tmp_path / "summary.json")["loop_health"]
    # the loop ran at 250 Hz of wall time; its lateness is tools/bench_sitl.py's figure (a loaded
    # machine makes ticks late, and a tick late by a whole period is skipped, not made up)
    assert health["ticks"] >= 0.5 * 8.0 * 250
    summary = read_json(tmp_path / "summary.json")
    # the early wake-up margin stayed within LOOP_SPIN_US (300) and one period (LOOP_SPIN_MAX_US 4000)
    assert 300 <= summary["spin_margin_us"] <= 4000
    # wall clock: niceness -10 where the process may lower it (root), else the inherited one
    inherited = os.getpriority(os.PRIO_PROCESS, 0)
    assert summary["nice"] == (runtime.WALL_CLOCK_NICE if os.geteuid() == 0 else inherited)


def _children(pid: int) -> list[int]:
    path = Path(f"/proc/{pid}/task/{pid}/children")
    return [int(c) for c in path.read_text().split()] if path.exists() else []


def test_sitl_run_stops_both_on_sigterm(tmp_path: Path) -> None:
    run = spawn(["-m", "sitl.cli", "run", "--log-dir", str(tmp_path), "--script", "0:0,0,2"], "sitl run")
    try:
        _, line = run.wait_line(r"^plant: 127\.0\.0\.1:\d+", 60.0, stream="out")
        port = int(line.split()[1].rsplit(":", 1)[1])
        run.wait_line(r"controller at", 30.0)
        children = _children(run.pid)
        assert len(children) == 2
        run.terminate()
        assert run.exit_code(30.0) == 0, run.text()
    finally:
        run.kill()
    for pid in children:
        assert (
            not Path(f"/proc/{pid}").exists() or "zombie" in Path(f"/proc/{pid}/status").read_text().lower()
        )
    # the plant's port is free again
    probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        probe.bind(("127.0.0.1", port))
    finally:
        probe.close()
    assert (tmp_path / "summary.json").exists()  # the autopilot wrote its logs on the way out


@pytest.mark.skipif(len(runtime.allowed_cpus()) < 2, reason="busy polling needs two CPUs")
def test_sitl_run_busy_poll_flies_on_two_cpus(tmp_path: Path) -> None:
    """`sitl run --busy-poll`: one CPU each, both polling; it flies the script and both exit at the end."""
    run = spawn(
        [
            "-m",
            "sitl.cli",
            "run",
            "--busy-poll",
            "--log-dir",
            str(tmp_path),
            "--script",
            "0:0,0,3",
            "--duration",
            "6",
        ],
        "sitl run",
    )
    try:
        run.wait_line(
            r"lockstep: plant on CPU \d+, autopilot on CPU \d+, both busy-polling", 60.0, stream="out"
        )
        assert run.exit_code(120.0) == 0, run.text()
    finally:
        run.kill()
    truth = read_csv(tmp_path / "truth.csv")
    assert truth["z_enu_m"][-1] == pytest.approx(3.0, abs=0.3)
    summary = read_json(tmp_path / "summary.json")
    assert summary["exit_reason"] == "duration reached"
    assert summary["sim_link"]["sensor_messages"] >= 0.95 * 6.0 * 250


@pytest.mark.skipif(len(runtime.allowed_cpus()) < 2, reason="busy polling needs two CPUs")
def test_auto_placement_does_not_busy_poll_next_to_a_busy_process() -> None:
    """`--cpu auto` busy-polls only on two idle CPUs: with a spinning process on one of them it shares one."""
    pair = placement.busy_pair_cpus()
    assert pair is not None
    spinner = subprocess.Popen(
        [
            sys.executable,
            "-c",
            f"import os; os.sched_setaffinity(0, {{{pair[1]}}}); print(flush=True)\nwhile True: pass",
        ],
        stdout=subprocess.PIPE,
    )
    try:
        assert spinner.stdout is not None
        spinner.stdout.readline()  # pinned and about to spin
        assert placement.idle_busy_pair(sample_s=0.3) is None
    finally:
        spinner.kill()
        spinner.wait(10.0)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["-m", "sitl.cli", "run", "--busy-poll", "--speed-factor", "1"], "--busy-poll is for lockstep"),
        (["-m", "sitl.cli", "run", "--cpu", "999"], "--cpu"),
        (["-m", "sitl.cli", "plant", "--busy-poll-us", "-5"], "--busy-poll-us"),
        (["-m", "autopilot.cli", "--busy-poll-us", "1000000"], "--busy-poll-us"),
        (["-m", "autopilot.cli", "--cpu", "999"], "--cpu"),
        (["-m", "autopilot.cli", "--clock", "wall", "--nice", "25"], "--nice"),
        (["-m", "autopilot.cli", "--sim", "nonsense"], "expected HOST:PORT"),
        (["-m", "autopilot.cli", "--script", "0:1,2"], "expected 3 or 4 numbers"),
        (["-m", "autopilot.cli", "--vehicle", "/nonexistent.toml"], "cannot read vehicle file"),
        (["-m", "sitl.cli", "plant", "--home", "95,0,0"], "--home"),
        (["-m", "sitl.cli", "plant", "--speed-factor", "-1"], "--speed-factor must be >= 0"),
    ],
)
def test_bad_command_lines_exit_2_with_a_message(args: list[str], message: str) -> None:
    proc = spawn(args, " ".join(args[:2]))
    try:
        assert proc.exit_code(60.0) == 2
        proc.wait_line(re.escape(message), 5.0, stream="err")
    finally:
        proc.kill()


def test_a_lossy_duplicating_reordering_link_is_survived(tmp_path: Path) -> None:
    """Safety E3: sensor datagrams lost (1 %), duplicated, and arriving late (time going backwards),
    one phase each in a hover; then E4: NaN/Inf readings. Bad frames are dropped and counted, lost ones
    sent again by the plant; the hover holds; nothing non-finite reaches the estimate or the motors."""
    phases = ("link_loss@15", "link_duplicate@25", "link_late@35", "link_ok@45", "link_nan@50", "link_ok@60")
    plant_proc, _ = fly(
        tmp_path, "0:0,0,10", 65.0, seed=4, plant_args=tuple(a for p in phases for a in ("--fault", p))
    )
    plant, summary = read_json(tmp_path / "plant.json"), read_json(tmp_path / "summary.json")
    link, sim = plant["link_faults"], summary["sim_link"]
    assert link["loss"] > 0 and link["duplicate"] > 2000 and link["late"] > 200 and link["nan"] > 2000, link
    # every lost datagram is sent again, never a lockstep timeout (the rotors would have stopped) until
    # the autopilot's --duration ends at 65 s
    assert plant["sensor_resends"] >= link["loss"], plant
    stops = [float(m) for m in re.findall(r"rotors stopped \(t=([0-9.]+) s\)", plant_proc.text())]
    assert len(stops) == plant["lockstep_timeouts"] and all(t >= 65.0 for t in stops), (stops, plant)
    assert sim["duplicate_sensor_messages"] >= link["duplicate"], sim
    assert sim["late_sensor_messages"] == link["late"], sim
    assert sim["time_restarts"] == 0, sim
    assert sim["invalid_sensor_groups"] == link["nan"], sim
    assert summary["output_faults"] == 0
    flight = read_csv(tmp_path / "flight.csv")
    t = np.array(flight["time_us"]) / 1e6
    t = t - t[0]
    cols = [k for k in flight if k != "time_us"]
    assert all(np.isfinite(flight[k]).all() for k in cols), "a non-finite value in the flight log"
    truth = np.column_stack([flight[k] for k in ("truth_x_enu_m", "truth_y_enu_m", "truth_z_enu_m")])
    error = np.linalg.norm(truth - np.array([0.0, 0.0, 10.0]), axis=1)
    for name, (t0, t1) in {"quiet": (12, 15), "loss": (15, 25), "duplicate": (25, 35), "late": (35, 45),
                           "nan": (50, 60)}.items():  # fmt: skip
        rms = float(np.sqrt(np.mean(error[(t >= t0) & (t < t1)] ** 2)))
        print(f"{name}: hover error RMS {rms:.3f} m")
        assert rms < 0.2, (name, rms)
    print(f"plant: {link}, resends {plant['sensor_resends']}; autopilot: {sim}")
