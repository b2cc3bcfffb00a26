"""The autopilot's flight log: ``flight.csv`` (state, paired truth, setpoints, outputs) and ``summary.json``.

Rows are kept in memory while flying (one per flown control period, from the flight core's row sink)
and written at exit, so the control loop never touches a file. The ground truth arrives in its own
datagram after the step's sensors, so it is not paired with a row when the row is made: every truth
message is kept (as its raw frame, decoded only at exit) with its *timeline* (the simulator restarts
seen so far), and each row is paired at exit with the latest truth of its own timeline whose time is
not after the row's.

Rows and timelines are kept in flat ``array`` buffers, not as a tuple per row: the cyclic garbage
collector traverses every tracked object it has not seen yet, and 250 tuples a second made its
occasional full pass take ~30 ms, a stall of the control loop (measured with a ``gc.callbacks``
probe in a wall-clock run).
"""

from __future__ import annotations

import bisect
import csv
import json
import math
from array import array
from pathlib import Path

import numpy as np

from autopilot.geodesy import LocalFrame
from autopilot.mavlink.codec import MavlinkCodec
from autopilot.mavlink.hil import HIL_STATE_QUATERNION, HilDecodeError, hil_state_quaternion_truth
from autopilot.messages import AttitudeSetpoint, GroundTruth, VehicleState
from autopilot.rotation import Vec3

STATE_COLUMNS = (
    "time_us",
    "x_enu_m",
    "y_enu_m",
    "z_enu_m",
    "vx_enu_m_s",
    "vy_enu_m_s",
    "vz_enu_m_s",
    "qw",
    "qx",
    "qy",
    "qz",
)
"""The state columns every CSV log of a run starts with (``sitl.truth`` writes the same ones)."""

HEADER = (
    *STATE_COLUMNS,
    "truth_x_enu_m",
    "truth_y_enu_m",
    "truth_z_enu_m",
    "truth_qw",
    "truth_qx",
    "truth_qy",
    "truth_qz",
    "sp_x_enu_m",
    "sp_y_enu_m",
    "sp_z_enu_m",
    "p_rad_s",
    "q_rad_s",
    "r_rad_s",
    "sp_qw",
    "sp_qx",
    "sp_qy",
    "sp_qz",
    "sp_p_rad_s",
    "sp_q_rad_s",
    "sp_r_rad_s",
    "thrust_acc_sp_m_s2",
    "rotor1_norm",
    "rotor2_norm",
    "rotor3_norm",
    "rotor4_norm",
    "saturated",
    "late_us",
)
"""flight.csv's columns: the state flown on (estimate, or truth in ground-truth mode), the plant's
truth paired with it, the position setpoint, body rates [rad/s, FLU], the attitude setpoint (body →
ENU quaternion, rate feed-forward [rad/s, FLU], specific thrust |ẍ_c + g ẑ| [m/s²]), the rotor
outputs ω/ω_max (seed numbering), the mixer's saturation flag and the loop's lateness [µs]."""

# time, position ×3, velocity ×3, quaternion ×4, position setpoint ×3, rates ×3, attitude setpoint ×4,
# rate setpoint ×3, thrust ×1, rotors ×4, saturated, lateness
_ROW_WIDTH = 31
_SP_END = 14  # the row's columns up to the position setpoint (before them the truth is written)


class FlightLog:
    """Rows and truth messages of one run, written by :meth:`write`."""

    def __init__(self) -> None:
        self._rows = array("d")  # _ROW_WIDTH floats a row (time [µs] exact as a double)
        self._row_epoch = array("q")
        self._truth_epoch = array("q")
        self._truth_items: list[bytes | GroundTruth] = []
        self.epoch = 0  # the simulator timeline: restarts seen so far
        self.late_us = 0.0
        """The lateness of the period being flown [µs] (set by the loop before it runs the period)."""

    def record(
        self,
        now_us: int,
        state: VehicleState,
        sp_pos_enu_m: Vec3,
        att_sp: AttitudeSetpoint,
        rotor_norm: tuple[float, float, float, float],
        saturated: bool,
    ) -> None:
        """One flown period: time [µs], the state flown on, the position setpoint [m, ENU], the
        attitude setpoint, the rotor outputs ω/ω_max and the mixer's saturation (the core's row sink)."""
        a = att_sp.thrust_acc_enu_m_s2
        self._rows.extend(
            (now_us, *state.pos_enu_m, *state.vel_enu_m_s, *state.q_enu_flu, *sp_pos_enu_m,
             *state.rate_flu_rad_s, *att_sp.q_enu_flu_d, *att_sp.rate_flu_rad_s_d,
             math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]), *rotor_norm, float(saturated), self.late_us)
        )  # fmt: skip
        self._row_epoch.append(self.epoch)

    def truth(self, item: bytes | GroundTruth) -> None:
        """A ground-truth message: a raw HIL_STATE_QUATERNION frame, or already decoded."""
        self._truth_epoch.append(self.epoch)
        self._truth_items.append(item)

    def new_timeline(self) -> None:
        """The simulator restarted its time."""
        self.epoch += 1

    def _logged(self) -> np.ndarray:
        """The rows as an (n, _ROW_WIDTH) array."""
        return np.frombuffer(self._rows, dtype=float).reshape(-1, _ROW_WIDTH)

    def _paired_truth(self) -> list[tuple[float, ...]]:
        """(lat, lon, alt, qw, qx, qy, qz) of each row's truth (NaN where there is none)."""
        codec = MavlinkCodec(255, 0)
        none = (math.nan,) * 7
        by_epoch: dict[int, list[tuple[int, tuple[float, ...]]]] = {}
        for epoch, item in zip(self._truth_epoch, self._truth_items, strict=True):
            truth: GroundTruth | None
            if isinstance(item, GroundTruth):
                truth = item
            else:
                values = codec.unpack(HIL_STATE_QUATERNION, item)
                try:
                    truth = None if values is None else hil_state_quaternion_truth(values)
                except HilDecodeError:
                    truth = None
            if truth is not None:
                by_epoch.setdefault(epoch, []).append(
                    (truth.timestamp_us, (truth.lat_deg, truth.lon_deg, truth.alt_amsl_m, *truth.q_enu_flu))
                )
        times: dict[int, list[int]] = {}
        for epoch, entries in by_epoch.items():
            entries.sort(key=lambda e: e[0])
            times[epoch] = [t for t, _ in entries]
        out: list[tuple[float, ...]] = []
        for t_us, epoch in zip(self._logged()[:, 0].tolist(), self._row_epoch, strict=True):
            i = bisect.bisect_right(times.get(epoch, []), t_us) - 1
            out.append(by_epoch[epoch][i][1] if i >= 0 else none)
        return out

    def write(
        self, log_dir: Path, summary: dict[str, object], origin: tuple[float, float, float] | None
    ) -> None:
        """``summary.json`` and ``flight.csv`` into ``log_dir``; the truth positions are taken to ENU
        about ``origin`` (lat, lon [deg], alt [m]; NaN columns without one)."""
        log_dir.mkdir(parents=True, exist_ok=True)
        (log_dir / "summary.json").write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
        logged = self._logged()
        truth_cols = np.array(self._paired_truth(), dtype=float).reshape(-1, 7)
        truth_enu = np.full((len(logged), 3), math.nan)
        if origin is not None and len(logged):
            truth_enu = LocalFrame(*origin).geodetic_to_enu_array(
                truth_cols[:, 0], truth_cols[:, 1], truth_cols[:, 2]
            )
        with (log_dir / "flight.csv").open("w", newline="", encoding="utf-8") as f:
            writer = csv.writer(f)
            writer.writerow(HEADER)
            for row, tru, tq in zip(logged, truth_enu, truth_cols[:, 3:], strict=True):
                rest = row[_SP_END:].tolist()
                rest[-2] = int(rest[-2])  # saturated: 0 or 1
                writer.writerow([int(row[0]), *row[1:11], *tru, *tq, *row[11:_SP_END], *rest])
