"""flight-plot (sitl.flight_plot, sitl.flight_data): the panels and lines of a figure drawn from a real
run folder, flown here in one process, and the tlog reader's record framing."""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np
import pytest

from autopilot.mavlink.codec import MavlinkCodec
from autopilot.trajectories import ReferenceTrajectory
from sitl.campaign_inprocess import fly
from sitl.flight_data import FlightDataError, load, tlog_frames
from sitl.flight_plot import PANELS, main, render
from sitl.scenario import Scenario


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("run")
    circle = ReferenceTrajectory(
        kind="circle", alt_m=3.0, radius_m=1.0, freq_hz=0.3, duration_s=4.0, hover_s=5.0
    )
    fly(Scenario(name="c", source=Path("c.toml"), trajectory=circle, seed=1), folder, 60.0)
    return folder


def _labels(ax: object) -> list[str]:
    return [line.get_label() for line in ax.get_lines()]  # type: ignore[attr-defined]


def test_the_figure_has_every_panel_with_its_lines(run_dir: Path) -> None:
    data = load(run_dir)
    fig = render(data)
    axes = {ax.get_title(): ax for ax in fig.axes}
    assert list(axes) == list(PANELS)
    assert _labels(axes["Altitude"]) == ["estimate", "setpoint", "truth"]
    for name in ("Roll", "Pitch", "Yaw"):
        assert _labels(axes[name]) == ["estimate", "setpoint", "truth"]
    assert _labels(axes["Body rates"]) == ["p", "p setpoint", "q", "q setpoint", "r", "r setpoint"]
    assert _labels(axes["North and east"]) == ["north", "north setpoint", "north truth", "east",
                                              "east setpoint", "east truth"]  # fmt: skip
    assert _labels(axes["Track from above"]) == ["estimate", "setpoint", "truth"]
    assert _labels(axes["Velocity"]) == ["east", "north", "up"]
    assert _labels(axes["Actuator outputs"]) == ["rotor 1", "rotor 2", "rotor 3", "rotor 4"]
    assert _labels(axes["Loop lateness"]) == ["lateness"]
    # the lines carry the flight: climbed to 3 m, then the 1 m circle seen from above
    alt = axes["Altitude"].get_lines()[0].get_ydata()
    assert 2.8 < float(np.max(alt)) < 3.5
    east, north = (np.asarray(v) for v in axes["Track from above"].get_lines()[1].get_data())
    assert 1.9 < float(np.ptp(east)) < 2.1 and 1.9 < float(np.ptp(north)) < 2.1  # the setpoint circle
    # the truth comes from the plant's log at every 4 ms step
    assert len(data.truth_position) >= len(data.position)


def test_saturated_periods_are_shaded(run_dir: Path) -> None:
    data = load(run_dir)
    assert data.saturated.values.max() == 1.0  # the take-off saturates the mixer for a moment
    ax = {a.get_title(): a for a in render(data).axes}["Actuator outputs"]
    assert "saturated" in [c.get_label() for c in ax.collections]


def test_the_command_writes_a_png_and_refuses_what_has_no_flight(
    run_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "f.png"
    assert main([str(run_dir), "-o", str(out)]) == 0
    assert out.read_bytes()[:4] == b"\x89PNG"
    assert "truth overlaid" in capsys.readouterr().out
    assert main([str(tmp_path / "nothing"), "-o", str(out)]) == 2
    assert "no such run folder or .tlog file" in capsys.readouterr().err
    assert main([str(tmp_path), "-o", str(out)]) == 2  # a folder without flight.csv
    assert "no flight.csv" in capsys.readouterr().err


def test_tlog_records_are_framed_by_their_own_lengths(tmp_path: Path) -> None:
    codec = MavlinkCodec(1, 1)
    msgs = [codec.mav.attitude_encode(1000 * k, 0.1, -0.2, 1.0, 0.01, 0.02, 0.03) for k in range(3)]
    data = b"".join(struct.pack(">Q", 5_000_000 + k) + codec.encode(m) for k, m in enumerate(msgs))
    records = tlog_frames(data + b"\x00" * 9)  # a torn last record is dropped
    assert [t for t, _ in records] == [5_000_000, 5_000_001, 5_000_002]
    path = tmp_path / "a.tlog"
    path.write_bytes(data)
    f = load(path)
    assert len(f.euler) == 3 and f.outputs_wire_order
    np.testing.assert_allclose(f.euler.t_s, [0.0, 1.0, 2.0])
    with pytest.raises(FlightDataError, match="no MAVLink frame"):
        tlog_frames(b"\x00" * 8 + b"\x11" * 20)
