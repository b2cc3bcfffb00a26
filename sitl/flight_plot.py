"""``flight-plot RUN_DIR_OR_TLOG -o flight.png``: the panels PX4's Flight Review shows first.

Altitude estimate against setpoint; roll, pitch and yaw against their setpoints; body rates against
the rate feed-forward; north and east against setpoint and the track seen from above; velocity; the
rotor outputs with the mixer's saturated periods shaded; the control loop's lateness; the plant's
truth overlaid (dashed) where the run folder has it. Headless: a bare :class:`matplotlib.figure.Figure`
on the Agg canvas, no pyplot, no display.

Every panel is an Axes with a title from :data:`PANELS`, and every line has a label, so tests read a
figure's content (:func:`render`) rather than its pixels.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from sitl.flight_data import FlightDataError, FlightSeries, Series, load

PANELS = (
    "Altitude",
    "Roll",
    "Pitch",
    "Yaw",
    "Body rates",
    "North and east",
    "Track from above",
    "Velocity",
    "Actuator outputs",
    "Loop lateness",
)
"""The panels' titles, in drawing order."""

_SP = {"linestyle": "--", "linewidth": 1.0}
_TRUTH = {"linestyle": ":", "linewidth": 1.2, "color": "black"}


def _line(ax: Axes, s: Series, col: int | None, label: str, **style: object) -> None:
    if len(s) == 0:
        return
    y = s.values if col is None else s.values[:, col]
    ax.plot(s.t_s, y, label=label, **style)  # type: ignore[arg-type]


def _deg(s: Series) -> Series:
    return Series(s.t_s, np.degrees(s.values)) if len(s) else s


def _unwrap_deg(s: Series) -> Series:
    if not len(s):
        return s
    v = s.values.copy()
    v[:, 2] = np.unwrap(v[:, 2])
    return _deg(Series(s.t_s, v))


def render(f: FlightSeries) -> Figure:
    """The figure of flight ``f`` (see the module docstring)."""
    fig = Figure(figsize=(14, 16), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(5, 2).ravel()
    by = dict(zip(PANELS, axes, strict=True))
    fig.suptitle(f"flight: {f.source}")

    ax = by["Altitude"]
    _line(ax, f.position, 2, "estimate")
    _line(ax, f.position_sp, 2, "setpoint", **_SP)
    _line(ax, f.truth_position, 2, "truth", **_TRUTH)
    ax.set_ylabel("up [m]")

    euler, euler_sp, truth = _unwrap_deg(f.euler), _unwrap_deg(f.euler_sp), _unwrap_deg(f.truth_euler)
    for i, name in enumerate(("Roll", "Pitch", "Yaw")):
        ax = by[name]
        _line(ax, euler, i, "estimate")
        _line(ax, euler_sp, i, "setpoint", **_SP)
        _line(ax, truth, i, "truth", **_TRUTH)
        ax.set_ylabel(f"{name.lower()} [deg]")

    ax = by["Body rates"]
    rates, rates_sp = _deg(f.rates), _deg(f.rates_sp)
    for i, axis in enumerate("pqr"):
        _line(ax, rates, i, axis)
        _line(ax, rates_sp, i, f"{axis} setpoint", **_SP)
    ax.set_ylabel("rate [deg/s, FLU]")

    ax = by["North and east"]
    for i, axis in ((1, "north"), (0, "east")):
        _line(ax, f.position, i, axis)
        _line(ax, f.position_sp, i, f"{axis} setpoint", **_SP)
        _line(ax, f.truth_position, i, f"{axis} truth", **_TRUTH)
    ax.set_ylabel("position [m]")

    ax = by["Track from above"]
    for s, label, style in ((f.position, "estimate", {}), (f.position_sp, "setpoint", _SP),
                            (f.truth_position, "truth", _TRUTH)):  # fmt: skip
        if len(s):
            ax.plot(s.values[:, 0], s.values[:, 1], label=label, **style)
    ax.set_xlabel("east [m]")
    ax.set_ylabel("north [m]")
    ax.set_aspect("equal", adjustable="datalim")

    ax = by["Velocity"]
    for i, axis in enumerate(("east", "north", "up")):
        _line(ax, f.velocity, i, axis)
    ax.set_ylabel("velocity [m/s, ENU]")

    ax = by["Actuator outputs"]
    name = "channel" if f.outputs_wire_order else "rotor"
    for i in range(4):
        _line(ax, f.outputs, i, f"{name} {i + 1}")
    sat = f.saturated
    if len(sat) and np.any(sat.values > 0.5):
        ax.fill_between(sat.t_s, 0.0, 1.0, where=sat.values > 0.5, step="mid", alpha=0.25, color="red",
                        label="saturated", transform=ax.get_xaxis_transform())  # fmt: skip
    ax.set_ylim(-0.05, 1.05)
    ax.set_ylabel("ω / ω_max")

    ax = by["Loop lateness"]
    if len(f.late_us):
        ax.plot(f.late_us.t_s, f.late_us.values, label="lateness", linewidth=0.8)
    else:
        ax.text(0.5, 0.5, "not in this log", ha="center", va="center", transform=ax.transAxes)
    ax.set_ylabel("late [µs]")

    for title, ax in by.items():
        ax.set_title(title)
        ax.grid(True, alpha=0.3)
        if title != "Track from above":
            ax.set_xlabel("time [s]")
        if ax.get_legend_handles_labels()[0]:
            ax.legend(loc="best", fontsize="small")
    return fig


def plot(source: Path, out: Path) -> Path:
    """Render ``source`` (run folder or .tlog) to the PNG ``out``; returns ``out``.

    Raises:
        FlightDataError: nothing to plot in ``source``.
    """
    fig = render(load(source))
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=80)
    return out


def summary(f: FlightSeries) -> str:
    """One line of what was plotted."""
    n = max(len(f.position), len(f.euler))
    span = f.position.t_s[-1] if len(f.position) else math.nan
    return f"{n} samples over {span:.1f} s" + (", truth overlaid" if len(f.truth_position) else "")


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``flight-plot`` console script."""
    ap = argparse.ArgumentParser(prog="flight-plot", description=__doc__.splitlines()[0])
    ap.add_argument("source", type=Path, metavar="RUN_DIR_OR_TLOG")
    ap.add_argument("-o", "--output", type=Path, default=Path("flight.png"), help="PNG to write")
    args = ap.parse_args(argv)
    try:
        data = load(args.source)
        fig = render(data)
        args.output.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(args.output, dpi=80)
    except (FlightDataError, OSError, ValueError) as exc:
        print(f"flight-plot: error: {exc}", file=sys.stderr)
        return 2
    print(f"{args.output}: {summary(data)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
