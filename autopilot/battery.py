"""The simulated battery the autopilot reports and acts on, as PX4's SITL ``BatterySimulator`` does.

The simulator sends no battery reading, so the autopilot simulates its pack: the charge falls
linearly with armed time, from full to empty in ``SIM_BAT_DRAIN`` seconds, and never below
``SIM_BAT_MIN_PCT`` (PX4's defaults, 60 s and 50 %, keep a default flight above every failsafe level;
set the floor lower to test them). Unlike PX4's simulator the charge is not refilled at disarm (only
by a reboot), so that arming with a low pack can be refused as on a real vehicle. The voltage is a
4-cell LiPo's, linear in the charge. The plant's own battery-sag model (``[model] battery_sag`` of a
vehicle file) is separate and unseen by the autopilot.
"""

from __future__ import annotations

from autopilot.params import ParamStore

FULL_V = 16.8
EMPTY_V = 13.2


class SimBattery:
    """Charge used by armed time, floored at ``SIM_BAT_MIN_PCT``; voltage linear in the charge.

    Args:
        params: the parameter table (``SIM_BAT_DRAIN``, ``SIM_BAT_MIN_PCT``, read at every update).
    """

    __slots__ = ("_params", "failed", "used")

    def __init__(self, params: ParamStore) -> None:
        self._params = params
        self.used = 0.0  # charge used, in [0, 1]
        self.failed = False  # an injected battery failure: the pack reads empty

    def update(self, dt_s: float, *, armed: bool) -> None:
        """``dt_s`` [s] more of flight software time, armed or not."""
        if armed:
            floor = self._params.get("SIM_BAT_MIN_PCT") / 100.0
            drained = self.used + dt_s / self._params.get("SIM_BAT_DRAIN")
            self.used = max(self.used, min(drained, 1.0 - floor))

    def reset(self) -> None:
        """A full pack (reboot)."""
        self.used = 0.0
        self.failed = False

    @property
    def remaining(self) -> float:
        """Remaining charge in [0, 1] (0 while a battery failure is injected)."""
        return 0.0 if self.failed else 1.0 - self.used

    @property
    def voltage_v(self) -> float:
        """Pack voltage [V]."""
        return FULL_V - (FULL_V - EMPTY_V) * (1.0 - self.remaining)
