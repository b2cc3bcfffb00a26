"""A flight's time series for plotting, read from a run folder or from a MAVLink telemetry log (.tlog).

Two sources, one shape (:class:`FlightSeries`, ENU/FLU, SI units, angles in the seed's z-y-x Euler
convention):

* a run folder (``autopilot --log-dir``, ``sitl demo``, a campaign case): ``flight.csv`` has every
  flown control period — estimate, setpoints, rates, rotor outputs, saturation, lateness — and
  ``truth.csv`` (the plant's log), when present, the truth at every step;
* a ``.tlog`` (QGroundControl's and MAVProxy's format: an 8-byte big-endian µs time, then one MAVLink
  frame, per record): ATTITUDE, LOCAL_POSITION_NED, ATTITUDE_TARGET, POSITION_TARGET_LOCAL_NED and
  ACTUATOR_OUTPUT_STATUS at their stream rates, converted from NED/FRD by
  :mod:`autopilot.mavlink.frames`. A telemetry log has no truth and no lateness; its outputs are in
  wire order.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from autopilot.mavlink import frames
from autopilot.mavlink.codec import MavlinkCodec
from autopilot.rotation import quat_to_euler

Array = NDArray[np.float64]


class FlightDataError(ValueError):
    """A run folder or log that has no flight to plot (the message says what is missing)."""


def _empty(width: int = 0) -> Array:
    return np.zeros((0, width)) if width else np.zeros(0)


@dataclass(frozen=True, slots=True)
class Series:
    """Samples of one quantity: times [s] and values (one row per time)."""

    t_s: Array = field(default_factory=_empty)
    values: Array = field(default_factory=lambda: _empty(3))

    def __len__(self) -> int:
        return len(self.t_s)


@dataclass(frozen=True, slots=True)
class FlightSeries:
    """What a flight plot draws (absent quantities are empty series).

    Attributes:
        source: where it was read from.
        position: estimated position [m, ENU]; ``position_sp`` its setpoint.
        velocity: estimated velocity [m/s, ENU].
        euler: estimated roll, pitch, yaw [rad] (z-y-x, body FLU → ENU); ``euler_sp`` the setpoint.
        rates: body rates p, q, r [rad/s, FLU]; ``rates_sp`` the attitude law's rate feed-forward.
        outputs: rotor outputs ω/ω_max in [0, 1] (4 columns: seed rotors 1-4, or wire channels 1-4
            for a telemetry log, see ``outputs_wire_order``).
        saturated: 1.0 in periods the mixer saturated.
        late_us: the control loop's lateness per period [µs].
        truth_position, truth_euler: the plant's true position [m, ENU] and attitude [rad].
    """

    source: Path
    position: Series = field(default_factory=Series)
    position_sp: Series = field(default_factory=Series)
    velocity: Series = field(default_factory=Series)
    euler: Series = field(default_factory=Series)
    euler_sp: Series = field(default_factory=Series)
    rates: Series = field(default_factory=Series)
    rates_sp: Series = field(default_factory=Series)
    outputs: Series = field(default_factory=lambda: Series(_empty(), _empty(4)))
    outputs_wire_order: bool = False
    saturated: Series = field(default_factory=lambda: Series(_empty(), _empty()))
    late_us: Series = field(default_factory=lambda: Series(_empty(), _empty()))
    truth_position: Series = field(default_factory=Series)
    truth_euler: Series = field(default_factory=Series)


def load(path: Path) -> FlightSeries:
    """The flight in run folder or ``.tlog`` ``path``.

    Raises:
        FlightDataError: no such file or folder, no ``flight.csv`` in the folder, or nothing to plot.
    """
    if path.is_dir():
        return _load_run(path)
    if path.is_file():
        return _load_tlog(path)
    raise FlightDataError(f"{path}: no such run folder or .tlog file")


# --- run folders -------------------------------------------------------------------------------------


def _columns(path: Path) -> dict[str, Array]:
    with path.open(newline="", encoding="utf-8") as f:
        reader = csv.reader(f)
        header = next(reader, None)
        if header is None:
            raise FlightDataError(f"{path}: empty")
        rows = [[float(v) for v in row] for row in reader if row]
    data = np.array(rows, dtype=float).reshape(-1, len(header))
    return {name: data[:, i] for i, name in enumerate(header)}


def _euler_of(qw: Array, qx: Array, qy: Array, qz: Array) -> Array:
    out = np.array([quat_to_euler((w, x, y, z)) for w, x, y, z in zip(qw, qx, qy, qz, strict=True)])
    return out.reshape(-1, 3)


def _load_run(folder: Path) -> FlightSeries:
    flight = folder / "flight.csv"
    if not flight.exists():
        raise FlightDataError(f"{folder}: no flight.csv (an autopilot run folder, --log-dir, has one)")
    c = _columns(flight)
    if len(c["time_us"]) == 0:
        raise FlightDataError(f"{flight}: no flown periods (the vehicle never flew)")
    t = c["time_us"] / 1e6
    t0 = t[0]
    t = t - t0

    def vec(*names: str) -> Series:
        if any(n not in c for n in names):
            return Series()
        return Series(t, np.column_stack([c[n] for n in names]))

    def one(name: str) -> Series:
        return Series(t, c[name]) if name in c else Series(_empty(), _empty())

    truth_pos, truth_euler = _truth(folder, c, t0)
    outputs = vec("rotor1_norm", "rotor2_norm", "rotor3_norm", "rotor4_norm")
    return FlightSeries(
        source=folder,
        position=vec("x_enu_m", "y_enu_m", "z_enu_m"),
        position_sp=vec("sp_x_enu_m", "sp_y_enu_m", "sp_z_enu_m"),
        velocity=vec("vx_enu_m_s", "vy_enu_m_s", "vz_enu_m_s"),
        euler=Series(t, _euler_of(c["qw"], c["qx"], c["qy"], c["qz"])),
        euler_sp=Series(t, _euler_of(c["sp_qw"], c["sp_qx"], c["sp_qy"], c["sp_qz"]))
        if "sp_qw" in c
        else Series(),
        rates=vec("p_rad_s", "q_rad_s", "r_rad_s"),
        rates_sp=vec("sp_p_rad_s", "sp_q_rad_s", "sp_r_rad_s"),
        outputs=outputs if len(outputs) else Series(_empty(), _empty(4)),
        saturated=one("saturated"),
        late_us=one("late_us"),
        truth_position=truth_pos,
        truth_euler=truth_euler,
    )


def _truth(folder: Path, flight: dict[str, Array], t0: float) -> tuple[Series, Series]:
    """The plant's truth: its own log at every step when the folder has it, else flight.csv's pairs."""
    path = folder / "truth.csv"
    c = _columns(path) if path.exists() else flight
    prefix = "" if path.exists() else "truth_"
    if f"{prefix}x_enu_m" not in c or len(c["time_us"]) == 0:
        return Series(), Series()
    t = c["time_us"] / 1e6 - t0
    pos = np.column_stack([c[f"{prefix}{k}_enu_m"] for k in "xyz"])
    q = [c[f"{prefix}q{k}"] for k in "wxyz"]
    keep = np.isfinite(pos).all(axis=1) & np.isfinite(q[0])
    euler = _euler_of(*(v[keep] for v in q))
    return Series(t[keep], pos[keep]), Series(t[keep], euler)


# --- telemetry logs ----------------------------------------------------------------------------------


def tlog_frames(data: bytes) -> list[tuple[int, bytes]]:
    """The ``(time [µs], frame)`` records of a .tlog's bytes (a torn last record is dropped)."""
    out = []
    i, n = 0, len(data)
    while i + 8 + 8 <= n:
        t_us = int.from_bytes(data[i : i + 8], "big")
        magic = data[i + 8]
        if magic == 0xFD:
            size = 12 + data[i + 9] + (13 if data[i + 10] & 1 else 0)
        elif magic == 0xFE:
            size = 8 + data[i + 9]
        else:
            raise FlightDataError(f"not a .tlog: no MAVLink frame at byte {i + 8}")
        if i + 8 + size > n:
            break
        out.append((t_us, data[i + 8 : i + 8 + size]))
        i += 8 + size
    return out


def _load_tlog(path: Path) -> FlightSeries:
    codec = MavlinkCodec(255, 190)
    rows: dict[str, list[tuple[float, ...]]] = {k: [] for k in ("att", "pos", "att_sp", "pos_sp", "out")}
    for _, frame in tlog_frames(path.read_bytes()):
        for msg in codec.decode_datagram(frame):
            if msg.get_srcComponent() != 1:
                continue
            kind = msg.get_type()
            if kind == "ATTITUDE":
                e = frames.euler_ned_to_enu(msg.roll, msg.pitch, msg.yaw)
                p, q, r = frames.frd_to_flu((msg.rollspeed, msg.pitchspeed, msg.yawspeed))
                rows["att"].append((msg.time_boot_ms / 1e3, *e, p, q, r))
            elif kind == "LOCAL_POSITION_NED":
                pos = frames.ned_to_enu((msg.x, msg.y, msg.z))
                vel = frames.ned_to_enu((msg.vx, msg.vy, msg.vz))
                rows["pos"].append((msg.time_boot_ms / 1e3, *pos, *vel))
            elif kind == "ATTITUDE_TARGET":
                q_d = frames.q_ned_frd_to_enu_flu(tuple(msg.q))
                rate = frames.frd_to_flu((msg.body_roll_rate, msg.body_pitch_rate, msg.body_yaw_rate))
                rows["att_sp"].append((msg.time_boot_ms / 1e3, *quat_to_euler(q_d), *rate))
            elif kind == "POSITION_TARGET_LOCAL_NED":
                sp = frames.ned_to_enu((msg.x, msg.y, msg.z))
                rows["pos_sp"].append((msg.time_boot_ms / 1e3, *sp))
            elif kind == "ACTUATOR_OUTPUT_STATUS":
                rows["out"].append((msg.time_usec / 1e6, *msg.actuator[:4]))
    if not rows["att"] and not rows["pos"]:
        raise FlightDataError(f"{path}: no ATTITUDE or LOCAL_POSITION_NED from an autopilot (component 1)")
    starts = [r[0][0] for r in rows.values() if r]
    t0 = min(starts)

    def series(key: str, lo: int, hi: int) -> Series:
        r = rows[key]
        if not r:
            return Series(_empty(), _empty(hi - lo))
        a = np.array(r, dtype=float)
        return Series(a[:, 0] - t0, a[:, lo:hi])

    return FlightSeries(
        source=path,
        position=series("pos", 1, 4),
        position_sp=series("pos_sp", 1, 4),
        velocity=series("pos", 4, 7),
        euler=series("att", 1, 4),
        euler_sp=series("att_sp", 1, 4),
        rates=series("att", 4, 7),
        rates_sp=series("att_sp", 4, 7),
        outputs=series("out", 1, 5),
        outputs_wire_order=True,
    )


__all__ = ["FlightDataError", "FlightSeries", "Series", "load", "tlog_frames"]
