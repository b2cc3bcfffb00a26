"""Several vehicles in one SITL (``sitl run --count K``), with PX4's multi-instance layout.

Instance ``i`` (counted from ``--instance``, 0 by default) is what PX4's ``sitl_multiple_run.sh``
makes of it: system id ``i + 1``, simulator port ``4560 + i``, API link ``14580 + i`` sending to
``14540 + i`` (MAVSDK connects to each), ground link ``18570 + i`` sending to ``14550`` (one
QGroundControl or MAVProxy sees every vehicle). Homes are on a grid :data:`GRID_SPACING_M` apart
about the given home (east first, then north), or one a line from ``--homes FILE``; seeds are
``seed + i``, so the vehicles' noise differs. Each pair logs into ``LOG_DIR/vehicle-i``; Ctrl-C or
SIGTERM stops them all.
"""

from __future__ import annotations

import math
from pathlib import Path

from autopilot.geodesy import LocalFrame
from autopilot.home import HomeError, Lla, parse_home

GRID_SPACING_M = 5.0
"""Distance between neighbouring homes of a fleet [m] (PX4's Gazebo script spaces them about 3 m)."""
MAX_COUNT = 200


def grid_homes(center: Lla, count: int, spacing_m: float = GRID_SPACING_M) -> list[Lla]:
    """``count`` homes on a square grid about ``center`` (lat, lon [deg], alt [m AMSL]): columns
    ``spacing_m`` apart to the east, rows to the north; instance 0 at ``center``."""
    cols = max(1, math.ceil(math.sqrt(count)))
    frame = LocalFrame(*center)
    out: list[Lla] = []
    for i in range(count):
        east_m, north_m = (i % cols) * spacing_m, (i // cols) * spacing_m
        lat, lon, alt = frame.enu_to_geodetic(east_m, north_m, 0.0)
        out.append((lat, lon, alt))
    return out


def read_homes(path: Path, count: int) -> list[Lla]:
    """The first ``count`` homes of ``path``: one ``LAT,LON,ALT`` a line (``#`` comments, blank lines
    skipped).

    Raises:
        HomeError: the file is unreadable, a line is not a home (the message names file and line), or
            it has fewer than ``count`` homes.
    """
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise HomeError(f"--homes {path}: cannot read it ({exc})") from None
    homes: list[Lla] = []
    for number, raw in enumerate(text.splitlines(), start=1):
        line = raw.split("#", 1)[0].strip()
        if line:
            homes.append(parse_home(line, option=f"--homes {path} line {number}:"))
    if len(homes) < count:
        raise HomeError(f"--homes {path}: {len(homes)} homes for --count {count}")
    return homes[:count]


def fleet_dirs(log_dir: Path, count: int) -> list[Path]:
    """Where each vehicle logs: ``log_dir`` itself for one vehicle, ``log_dir/vehicle-i`` for more."""
    return [log_dir] if count == 1 else [log_dir / f"vehicle-{i}" for i in range(count)]


FLEET_PARAMS = {"LOOP_SPIN_MAX_US": 300}
"""Parameters every autopilot of a fleet (K > 1) starts with, before the user's own ``--params``.

A wall-clock autopilot widens its early wake-up when timer wake-ups come late, up to polling a whole
period; in a fleet the lateness comes from the other vehicles, so one that polls takes a core from them
and they all end up polling. Measured on 2 cores, K = 3, 250 Hz: worst p99 5 200 µs and 630 overruns
with the adaptive margin; K = 4 with it fixed at LOOP_SPIN_US (300 µs): worst p99 811 µs, 1 overrun.
"""


def fleet_params_file(log_dir: Path) -> Path:
    """Write :data:`FLEET_PARAMS` as a parameter file in ``log_dir`` and return its path."""
    log_dir.mkdir(parents=True, exist_ok=True)
    path = log_dir / "fleet-params.toml"
    path.write_text("".join(f"{k} = {v}\n" for k, v in FLEET_PARAMS.items()), encoding="utf-8")
    return path
