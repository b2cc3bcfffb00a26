"""The pytest plugin (``sitl.pytest_plugin``, loaded through its ``pytest11`` entry point) and
``sitl.testing``: the README's ten-line flight test, ground truth as it flies, ``wait_until`` on simulated
time, the pymavlink connection, and, in an inner pytest run under pytest-xdist, parallel vehicles that do
not clash and the logs of a failed test kept and named in its report.
"""

from __future__ import annotations

import itertools
import math
import os
import subprocess
import sys
import textwrap
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync

from sitl.testing import SitlVehicle

pytestmark = pytest.mark.sitl


async def test_the_readme_ten_line_flight_test(sitl_vehicle: Callable[..., SitlVehicle]) -> None:
    # --- the README's example, as it is printed there ---
    v = sitl_vehicle(frame="x", params={"MIS_TAKEOFF_ALT": 5.0})
    v.wait_armable()
    async with Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION)) as mavsdk:
        await mavsdk.add_any_connection(v.mavsdk_url)
        action = ActionAsync(await mavsdk.first_autopilot(timeout_s=30.0))
        await action.arm()
        t0 = v.sim_time_s
        await action.takeoff()
        t_up = v.wait_until(lambda: v.truth.pos_enu_m[2] > 4.8, timeout_sim_s=30.0, what="5 m up")
    assert t_up - t0 < 10.0  # simulated seconds from the command to 5 m
    # --- what the example relied on ---
    truth = v.truth
    assert truth is not None and math.hypot(truth.pos_enu_m[0], truth.pos_enu_m[1]) < 0.5, truth


def test_truth_history_and_wait_until_on_simulated_time(sitl_vehicle: Callable[..., SitlVehicle]) -> None:
    """A scripted climb to 2 m: truth samples arrive in order, 4 ms apart; ``wait_until`` returns
    when the condition holds and times out in simulated seconds, not wall seconds."""
    v = sitl_vehicle(frame="+", script="0:0,0,2", seed=4)
    t_up = v.wait_until(lambda: v.truth is not None and v.truth.pos_enu_m[2] > 1.8, timeout_sim_s=20.0)
    history = v.truth_history
    stamps = [s.timestamp_us for s in history]
    assert stamps == sorted(stamps) and len(set(stamps)) == len(stamps)
    steps = {b - a for a, b in itertools.pairwise(stamps)}
    assert steps == {4000}, sorted(steps)[:5]  # every 250 Hz step, none lost on loopback
    assert 0.5 < t_up <= history[-1].timestamp_us / 1e6 + 0.004
    before = v.sim_time_s
    with pytest.raises(AssertionError, match=r"no 10 m up within 1.5 simulated s"):
        v.wait_until(lambda: v.truth.pos_enu_m[2] > 10.0, timeout_sim_s=1.5, what="10 m up")
    assert 1.5 <= v.sim_time_s - before < 1.6


def test_pymavlink_connection_reads_the_vehicle(sitl_vehicle: Callable[..., SitlVehicle]) -> None:
    v = sitl_vehicle(params={"MPC_XY_VEL_MAX": 7.5})
    conn = v.mavlink()
    conn.mav.param_request_read_send(1, 1, b"MPC_XY_VEL_MAX", -1)
    msg = conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=10.0)
    assert msg is not None and msg.param_id == "MPC_XY_VEL_MAX" and msg.param_value == pytest.approx(7.5)
    assert msg.get_srcSystem() == 1


def test_bad_spec_is_refused_before_any_process_starts(
    sitl_vehicle: Callable[..., SitlVehicle], tmp_path: Path
) -> None:
    with pytest.raises(ValueError, match="speed_factor"):
        sitl_vehicle(speed_factor=-1.0)
    with pytest.raises(ValueError, match="MPC_XY_VEL_MAX"):
        sitl_vehicle(params={"MPC_XY_VEL_MAX": float("nan")})
    with pytest.raises(RuntimeError, match="autopilot did not start"):
        sitl_vehicle(params={"NO_SUCH_PARAM": 1.0})  # the autopilot refuses it and says why


INNER = """
import pytest

def _fly(sitl_vehicle):
    v = sitl_vehicle(script="0:0,0,1.5")
    return v.wait_until(lambda: v.truth is not None and v.truth.pos_enu_m[2] > 1.3, timeout_sim_s=20.0)

def test_a(sitl_vehicle):
    assert _fly(sitl_vehicle) > 0

def test_b(sitl_vehicle):
    assert _fly(sitl_vehicle) > 0

def test_c_fails(sitl_vehicle):
    v = sitl_vehicle()
    assert v.truth is not None and v.truth.pos_enu_m[2] > 100.0, "meant to fail"
"""


def test_parallel_vehicles_under_xdist_and_the_logs_of_a_failed_test(tmp_path: Path) -> None:
    """Three tests in two xdist workers, each with its own vehicle on free ports: the two that fly
    pass; the failing one's report names its log folder, which is kept; the passing ones' are gone."""
    (tmp_path / "test_inner.py").write_text(textwrap.dedent(INNER), encoding="utf-8")
    base = tmp_path / "base"
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYTEST_")}
    proc = subprocess.run(
        [sys.executable, "-m", "pytest", "-n", "2", "-p", "no:cacheprovider", "-q", "-rf",
         f"--basetemp={base}", "--rootdir", str(tmp_path), "-c", os.devnull, str(tmp_path / "test_inner.py")],
        capture_output=True, text=True, timeout=240, env=env, cwd=tmp_path, check=False,
    )  # fmt: skip
    out = proc.stdout + proc.stderr
    assert proc.returncode == 1, out
    assert "2 passed" in out and "1 failed" in out, out
    assert "sitl logs" in out, out
    logs = [line.strip() for line in out.splitlines() if line.strip().endswith("sitl-0") and "/" in line]
    assert len(logs) == 1 and "test_c_fails" in logs[0], (logs, out)
    kept = Path(logs[0])
    assert (kept / "summary.json").exists() and (kept / "plant.json").exists(), sorted(kept.iterdir())
    left = sorted(str(p) for p in base.rglob("sitl-*"))
    assert left == [str(kept)], left  # the passing tests' folders were removed


def test_a_reference_circle_flown_through_the_processes(sitl_vehicle: Callable[..., SitlVehicle]) -> None:
    """``trajectory=`` reaches ``autopilot --trajectory``: a 1 m circle at 0.2 Hz, 3 m up, after a 4 s
    hover; the truth stays on it (radial and height error, RMS over the two revolutions)."""
    v = sitl_vehicle(trajectory="circle:radius_m=1,freq_hz=0.2,alt_m=3,duration_s=10,hover_s=4", seed=2)
    v.wait_until(lambda: v.sim_time_s > 14.5, timeout_sim_s=30.0, what="the end of the circle")
    on_circle = [s for s in v.truth_history if 5.0 <= s.timestamp_us / 1e6 <= 14.0]  # after 1 s of it
    radial = [math.hypot(s.pos_enu_m[0] + 1.0, s.pos_enu_m[1]) - 1.0 for s in on_circle]
    height = [s.pos_enu_m[2] - 3.0 for s in on_circle]
    rms = math.sqrt(sum(r * r for r in radial) / len(radial))
    rms_z = math.sqrt(sum(h * h for h in height) / len(height))
    quadrants = {(s.pos_enu_m[0] + 1.0 > 0, s.pos_enu_m[1] > 0) for s in on_circle}
    print(f"circle: radial RMS {rms:.3f} m, height RMS {rms_z:.3f} m over {len(on_circle)} samples")
    assert len(on_circle) >= 2200, len(on_circle)
    assert rms < 0.15 and rms_z < 0.15, (rms, rms_z)
    assert len(quadrants) == 4, quadrants  # it went round, not just hovered near the start


def test_wind_reaches_the_plant_and_the_vehicle_leans_into_it(
    sitl_vehicle: Callable[..., SitlVehicle],
) -> None:
    """``wind_enu_m_s`` (sitl plant --wind): hovering at 3 m in a 4 m/s east wind, the vehicle holds
    its place by leaning west into it (drag on the air-relative velocity); in still air it does not lean."""

    def hover(**spec: Any) -> tuple[float, float]:
        v = sitl_vehicle(trajectory="hover:alt_m=3,duration_s=1,hover_s=1", seed=5, **spec)
        v.wait_until(lambda: v.sim_time_s > 16.0, timeout_sim_s=30.0, what="16 s of hover")
        late = [s for s in v.truth_history if s.timestamp_us >= 12_000_000]  # the integral has settled
        drift = max(math.hypot(s.pos_enu_m[0], s.pos_enu_m[1]) for s in late)
        # body x (nose north by default) vs east: the body z axis leans west against an east wind
        lean_east = sum(2 * (s.q_enu_flu[1] * s.q_enu_flu[3] + s.q_enu_flu[0] * s.q_enu_flu[2]) for s in late)
        return drift, lean_east / len(late)

    drift_wind, lean_wind = hover(wind_enu_m_s=(4.0, 0.0, 0.0))
    drift_still, lean_still = hover()
    print(f"wind: drift {drift_wind:.2f} m, body z east {lean_wind:+.4f}; still: {drift_still:.2f} m, "
          f"{lean_still:+.4f}")  # fmt: skip
    # within a metre downwind (measured 0.46 m at 12-16 s: the position integral removes the offset
    # slowly), within half a metre in still air
    assert drift_wind < 1.0 and drift_still < 0.5, (drift_wind, drift_still)
    assert lean_wind < -0.01 and abs(lean_still) < 0.005, (lean_wind, lean_still)
