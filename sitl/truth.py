"""The plant's true state: as the simulator publishes it, and its log (``sitl plant --truth-log``).

:func:`ground_truth` is HIL_STATE_QUATERNION's content, geodetic about the plant's home. The log has
one CSV row per step, in ENU/FLU. Rows are kept as tuples while the plant steps and formatted only
when written, at exit: the lockstep path never formats a number. ``repr`` keeps every float exact,
so two runs can be compared bit for bit (``tools/check_flights.py``).
"""

from __future__ import annotations

from pathlib import Path

from autopilot.flight_log import STATE_COLUMNS
from autopilot.geodesy import LocalFrame
from autopilot.messages import GroundTruth
from sitl.dynamics import PlantState

HEADER = (
    *STATE_COLUMNS,
    "p_rad_s",
    "q_rad_s",
    "r_rad_s",
)


def ground_truth(state: PlantState, frame: LocalFrame) -> GroundTruth:
    """The true state as the simulator publishes it, geodetic about ``frame`` (the plant's home)."""
    lat, lon, alt = frame.enu_to_geodetic(*state.pos_enu_m)
    return GroundTruth(
        timestamp_us=state.time_us,
        lat_deg=lat,
        lon_deg=lon,
        alt_amsl_m=alt,
        pos_enu_m=state.pos_enu_m,
        vel_enu_m_s=state.vel_enu_m_s,
        q_enu_flu=state.q_enu_flu,
        rate_flu_rad_s=state.rate_flu_rad_s,
        accel_flu_m_s2=state.specific_force_flu_m_s2,
    )


class TruthLog:
    """Rows of (time [µs], position [m, ENU], velocity [m/s, ENU], q body FLU → ENU, rates [rad/s, FLU])."""

    __slots__ = ("_rows",)

    def __init__(self) -> None:
        self._rows: list[tuple[float, ...]] = []

    @property
    def last_time_us(self) -> int | None:
        """Time of the last row (None before the first)."""
        return int(self._rows[-1][0]) if self._rows else None

    def record(self, state: PlantState) -> None:
        """One row of ``state``."""
        self._rows.append(
            (state.time_us, *state.pos_enu_m, *state.vel_enu_m_s, *state.q_enu_flu, *state.rate_flu_rad_s)
        )

    def write(self, path: Path) -> None:
        """The CSV file."""
        rows = "\n".join(",".join(map(repr, row)) for row in self._rows)
        path.write_text(",".join(HEADER) + "\n" + rows + "\n", encoding="utf-8")
