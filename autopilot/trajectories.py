"""Reference trajectories as setpoint sources: hover, step, circle, figure-eight (campaigns, benchmarks).

Each is a :class:`~autopilot.setpoint_script.SetpointSource` (armed from t = 0, a setpoint for every
t): first ``hover_s`` seconds at ``(0, 0, alt_m)`` of the local ENU frame (the climb and the settling),
then the manoeuvre for ``duration_s``, then a hover where it ended. Positions come with their velocity
and acceleration feed-forward (the seed's ẋ_d and ẍ_d of eq. 21), so the position law is judged on
tracking, not on a staircase of waypoints. The manoeuvres start where the hover is, so the setpoint is
continuous in position:

* ``step``: the point ``step_enu_m`` (E, N, U) away, at once (the 1 m step response: rise, overshoot,
  settling);
* ``circle``: radius ``radius_m`` at ``freq_hz`` revolutions per second, counter-clockwise seen from
  above, centred ``radius_m`` west of the hover point (so it passes through it);
* ``figure8``: the lemniscate of Gerono ``E = r sin(ωτ)``, ``N = (r/2) sin(2ωτ)``, ω = 2π·``freq_hz``.

Yaw stays at ``yaw_rad`` (ENU: 0 = nose east; default π/2 = nose north, PX4's default heading).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from autopilot.messages import TrajectorySetpoint
from autopilot.rotation import Vec3

KINDS = ("hover", "step", "circle", "figure8")


class TrajectoryError(ValueError):
    """A trajectory that cannot be flown; the message names the field."""


@dataclass(frozen=True, slots=True)
class ReferenceTrajectory:
    """A reference trajectory (see the module docstring); all times in simulated seconds."""

    kind: str
    alt_m: float = 5.0
    duration_s: float = 20.0
    radius_m: float = 1.0
    freq_hz: float = 0.2
    step_enu_m: tuple[float, float, float] = (1.0, 0.0, 0.0)
    hover_s: float = 5.0
    yaw_rad: float = math.pi / 2

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise TrajectoryError(f"kind: expected one of {', '.join(KINDS)}, got {self.kind!r}")
        values = {
            "alt_m": self.alt_m, "duration_s": self.duration_s, "radius_m": self.radius_m,
            "freq_hz": self.freq_hz, "hover_s": self.hover_s, "yaw_rad": self.yaw_rad,
        }  # fmt: skip
        for name, value in {
            **values,
            **{f"step_enu_m[{i}]": v for i, v in enumerate(self.step_enu_m)},
        }.items():
            if not math.isfinite(value):
                raise TrajectoryError(f"{name}: expected a finite number, got {value!r}")
        for name in ("alt_m", "duration_s", "radius_m", "freq_hz", "hover_s"):
            if values[name] < 0.0:
                raise TrajectoryError(f"{name}: expected >= 0, got {values[name]!r}")
        if self.alt_m < 0.5:
            raise TrajectoryError(f"alt_m: expected >= 0.5 m above home, got {self.alt_m!r}")
        if self.alt_m + self.step_enu_m[2] < 0.5 and self.kind == "step":
            raise TrajectoryError("step_enu_m: expected a step that ends at least 0.5 m above home")

    @property
    def end_s(self) -> float:
        """When the manoeuvre ends (the final hover starts) [s]."""
        return self.hover_s + self.duration_s

    def armed(self, t_s: float) -> bool:  # noqa: ARG002 - the SetpointSource interface
        """Armed from the start."""
        return True

    def setpoint(self, t_s: float, timestamp_us: int) -> TrajectorySetpoint:
        """The reference at ``t_s`` [s], stamped ``timestamp_us``."""
        pos, vel, acc = self.reference(t_s)
        return TrajectorySetpoint(
            timestamp_us, pos_enu_m=pos, vel_enu_m_s=vel, acc_enu_m_s2=acc, yaw_rad=self.yaw_rad
        )

    def reference(self, t_s: float) -> tuple[Vec3, Vec3, Vec3]:
        """Position [m], velocity [m/s] and acceleration [m/s²] (ENU about home) at ``t_s`` [s]."""
        zero = (0.0, 0.0, 0.0)
        alt = self.alt_m
        tau = min(max(t_s - self.hover_s, 0.0), self.duration_s)
        moving = self.hover_s < t_s < self.end_s
        if self.kind == "hover" or t_s < self.hover_s:
            return (0.0, 0.0, alt), zero, zero
        if self.kind == "step":
            e, n, u = self.step_enu_m
            return (e, n, alt + u), zero, zero
        w = 2.0 * math.pi * self.freq_hz
        r = self.radius_m
        s, c = math.sin(w * tau), math.cos(w * tau)
        if self.kind == "circle":
            pos = (-r + r * c, r * s, alt)
            vel = (-r * w * s, r * w * c, 0.0)
            acc = (-r * w * w * c, -r * w * w * s, 0.0)
        else:  # figure8
            s2, c2 = math.sin(2.0 * w * tau), math.cos(2.0 * w * tau)
            pos = (r * s, 0.5 * r * s2, alt)
            vel = (r * w * c, r * w * c2, 0.0)
            acc = (-r * w * w * s, -2.0 * r * w * w * s2, 0.0)
        return (pos, vel, acc) if moving else (pos, zero, zero)


def parse_trajectory(text: str) -> ReferenceTrajectory:
    """``KIND[:NAME=VALUE,...]`` (``autopilot --trajectory``), e.g. ``circle:radius_m=1,freq_hz=0.2``;
    ``step_enu_m`` takes ``E/N/U``. Raises :class:`TrajectoryError` naming the part that is wrong."""
    kind, _, rest = text.partition(":")
    fields: dict[str, object] = {}
    for part in filter(None, (p.strip() for p in rest.split(","))):
        name, sep, value = part.partition("=")
        if not sep or name not in _FIELDS:
            raise TrajectoryError(f"{part!r}: expected NAME=VALUE with NAME one of {', '.join(_FIELDS)}")
        try:
            fields[name] = tuple(float(v) for v in value.split("/")) if name == "step_enu_m" else float(value)
        except ValueError:
            raise TrajectoryError(
                f"{name}: expected a number{' E/N/U' if name == 'step_enu_m' else ''}, got {value!r}"
            ) from None
        if name == "step_enu_m" and len(fields[name]) != 3:  # type: ignore[arg-type]
            raise TrajectoryError(f"step_enu_m: expected E/N/U, got {value!r}")
    return ReferenceTrajectory(kind.strip(), **fields)  # type: ignore[arg-type]


_FIELDS = ("alt_m", "duration_s", "radius_m", "freq_hz", "step_enu_m", "hover_s", "yaw_rad")
