"""The battery the telemetry reports: a nominal pack that drains with armed time.

The simulator sends no battery reading (PX4's SITL reports a simulated one too), so the vehicle
reports a 4-cell LiPo that drains linearly over ``ENDURANCE_S`` of armed time. The plant's own
battery-sag model (``[model] battery_sag`` of a vehicle file) is separate and unseen by the autopilot.
"""

from __future__ import annotations

FULL_V = 16.8
EMPTY_V = 13.2
ENDURANCE_S = 20.0 * 60.0


class NominalBattery:
    """Charge used by armed time [s]; voltage linear in the charge used."""

    __slots__ = ("armed_time_s",)

    def __init__(self) -> None:
        self.armed_time_s = 0.0

    def update(self, dt_s: float, *, armed: bool) -> None:
        """``dt_s`` [s] more of flight software time, armed or not."""
        if armed:
            self.armed_time_s += dt_s

    @property
    def used(self) -> float:
        """Charge used, in [0, 1]."""
        return min(1.0, self.armed_time_s / ENDURANCE_S)

    @property
    def remaining(self) -> float:
        """Remaining charge in [0, 1]."""
        return 1.0 - self.used

    @property
    def voltage_v(self) -> float:
        """Pack voltage [V]."""
        return FULL_V - (FULL_V - EMPTY_V) * self.used
