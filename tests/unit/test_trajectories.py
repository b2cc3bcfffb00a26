"""Reference trajectories (autopilot.trajectories): continuous in position, velocity and acceleration
the derivatives of the position (checked by finite differences), the shapes they promise."""

from __future__ import annotations

import math
import re

import pytest

from autopilot.cli import CliError, build_parser, config_from_args
from autopilot.trajectories import ReferenceTrajectory, TrajectoryError, parse_trajectory


def _diff(traj: ReferenceTrajectory, t: float, which: int, h: float = 1e-5) -> tuple[float, ...]:
    a, b = traj.reference(t - h)[which], traj.reference(t + h)[which]
    return tuple((y - x) / (2 * h) for x, y in zip(a, b, strict=True))


@pytest.mark.parametrize("kind", ["circle", "figure8"])
def test_velocity_and_acceleration_are_the_derivatives(kind: str) -> None:
    traj = ReferenceTrajectory(kind, radius_m=1.5, freq_hz=0.3, duration_s=20.0)
    for t in (5.5, 7.25, 11.0, 18.3):
        pos, vel, acc = traj.reference(t)
        assert _diff(traj, t, 0) == pytest.approx(vel, abs=1e-6)
        assert _diff(traj, t, 1) == pytest.approx(acc, abs=1e-5)
        assert pos[2] == 5.0


@pytest.mark.parametrize("kind", ["hover", "step", "circle", "figure8"])
def test_it_starts_at_the_hover_point_and_holds_after_the_end(kind: str) -> None:
    traj = ReferenceTrajectory(kind, duration_s=10.0)
    assert traj.reference(0.0) == ((0.0, 0.0, 5.0), (0.0,) * 3, (0.0,) * 3)
    if kind in ("circle", "figure8"):  # continuous into the manoeuvre
        assert traj.reference(5.0 + 1e-9)[0] == pytest.approx((0.0, 0.0, 5.0), abs=1e-6)
    end = traj.reference(traj.end_s)[0]
    assert traj.reference(100.0) == (end, (0.0,) * 3, (0.0,) * 3)
    sp = traj.setpoint(7.0, 123)
    assert (sp.timestamp_us, sp.pos_enu_m, sp.yaw_rad) == (123, traj.reference(7.0)[0], math.pi / 2)
    assert traj.armed(0.0)


def test_circle_radius_centre_and_period() -> None:
    traj = ReferenceTrajectory("circle", radius_m=2.0, freq_hz=0.25, duration_s=8.0)
    for t in (5.3, 6.0, 9.9):
        e, n, _ = traj.reference(t)[0]
        assert math.hypot(e + 2.0, n) == pytest.approx(2.0)  # centred 2 m west of the hover point
    assert traj.reference(5.0 + 1.0)[0][:2] == pytest.approx((-2.0, 2.0))  # a quarter turn, counter-clockwise
    assert traj.reference(5.0 + 4.0)[0][:2] == pytest.approx((0.0, 0.0), abs=1e-9)  # one revolution
    speed = math.hypot(*traj.reference(6.0)[1][:2])
    assert speed == pytest.approx(2.0 * 2.0 * math.pi * 0.25)


def test_step_goes_at_once() -> None:
    traj = ReferenceTrajectory("step", step_enu_m=(1.0, -2.0, 0.5), hover_s=3.0)
    assert traj.reference(2.999)[0] == (0.0, 0.0, 5.0)
    assert traj.reference(3.001)[0] == (1.0, -2.0, 5.5)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"kind": "spiral"}, "kind"),
        ({"kind": "hover", "alt_m": 0.2}, "alt_m"),
        ({"kind": "circle", "radius_m": -1.0}, "radius_m"),
        ({"kind": "circle", "freq_hz": math.nan}, "freq_hz"),
        ({"kind": "step", "step_enu_m": (0.0, 0.0, -5.0)}, "step_enu_m"),
        ({"kind": "step", "step_enu_m": (math.inf, 0.0, 0.0)}, "step_enu_m[0]"),
    ],
)
def test_bad_trajectories_are_refused_by_field(kwargs: dict[str, object], field: str) -> None:
    with pytest.raises(TrajectoryError) as err:
        ReferenceTrajectory(**kwargs)  # type: ignore[arg-type]
    assert str(err.value).startswith(f"{field}:"), str(err.value)


def test_parse_trajectory_and_the_autopilot_option() -> None:
    traj = parse_trajectory("circle:radius_m=1.5, freq_hz=0.25,alt_m=4,duration_s=30")
    assert traj == ReferenceTrajectory("circle", alt_m=4.0, duration_s=30.0, radius_m=1.5, freq_hz=0.25)
    assert parse_trajectory("step:step_enu_m=1/0/-0.5").step_enu_m == (1.0, 0.0, -0.5)
    assert parse_trajectory("hover") == ReferenceTrajectory("hover")
    config = config_from_args(build_parser().parse_args(["--trajectory", "figure8:radius_m=2"]), environ={})
    assert config.trajectory == ReferenceTrajectory("figure8", radius_m=2.0) and config.script is None


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("circle:speed=3", "'speed=3': expected NAME=VALUE with NAME one of"),
        ("circle:radius_m", "'radius_m': expected NAME=VALUE"),
        ("circle:radius_m=big", "radius_m: expected a number, got 'big'"),
        ("step:step_enu_m=1/2", "step_enu_m: expected E/N/U"),
        ("spiral", "kind: expected one of hover, step, circle, figure8"),
    ],
)
def test_parse_trajectory_refusals(text: str, message: str) -> None:
    with pytest.raises(TrajectoryError, match=re.escape(message)):
        parse_trajectory(text)
    with pytest.raises(CliError, match=r"^--trajectory: " + re.escape(message)):
        config_from_args(build_parser().parse_args(["--trajectory", text]), environ={})


def test_script_and_trajectory_together_are_refused() -> None:
    args = build_parser().parse_args(["--trajectory", "hover", "--script", "0:0,0,2"])
    with pytest.raises(CliError, match="give one of them"):
        config_from_args(args, environ={})
