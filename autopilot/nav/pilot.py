"""The navigator's pilot side: stick input, its loss, and the checks the manual modes add (pure).

PX4's rules (``commander/HealthAndArmingChecks/checks/manualControlCheck.cpp``,
``ModeUtil``, ``failsafe/framework.cpp``):

* arming in a climb-rate mode (ALTCTL, POSCTL) with the throttle above 0.6 is refused ("throttle
  above center"), in STABILIZED with the throttle at 0.1 or more ("high throttle"), and STABILIZED
  and ALTCTL need a fresh stick reading to be entered or armed in (POSCTL without one holds, but it
  is not armed in once sticks came and went: "manual control lost");
* the manual-control loss condition holds once input was received and none came for
  ``COM_RC_LOSS_T`` (never received: no loss, whatever the mode);
* a stick deflected beyond ``COM_RC_STICK_OV`` during a failsafe's hold delay is the pilot taking
  over: POSCTL, the delayed action cancelled;
* on the ground a manual mode takes off when the sticks ask to climb: a climb rate above the dead zone
  (ALTCTL, POSCTL) or the throttle above mid stick (STABILIZED, where mid stick is hover thrust).
"""

from __future__ import annotations

from autopilot.nav.manual_input import ManualControl, ManualInput
from autopilot.nav.types import CLIMB_RATE_MODES, FlightMode, Outcome, Result
from autopilot.params import ParamStore

_THROTTLE_CENTRE_MAX = 0.6  # PX4: "throttle above center" in the climb-rate modes
_THROTTLE_HIGH = 0.1  # PX4: "high throttle" in STABILIZED


class Pilot:
    """Stick input of one vehicle and the manual modes' rules (see the module docstring).

    Args:
        params: the parameter table (``COM_RC_LOSS_T``, ``MPC_HOLD_DZ``, ``COM_RC_STICK_OV``).
    """

    __slots__ = ("input", "params")

    def __init__(self, params: ParamStore) -> None:
        self.params = params
        self.input = ManualControl()

    def sticks(self, link_now_us: int) -> ManualInput | None:
        """The reading not older than ``COM_RC_LOSS_T`` at ``link_now_us`` [µs], or None."""
        return self.input.fresh(link_now_us, self.params.get("COM_RC_LOSS_T"))

    def lost(self, link_now_us: int) -> bool:
        """Input came once and stopped for ``COM_RC_LOSS_T``."""
        return self.input.lost(link_now_us, self.params.get("COM_RC_LOSS_T"))

    def mode_refusal(self, mode: FlightMode, link_now_us: int) -> Outcome | None:
        """Why ``mode`` cannot be entered now (a stick mode without sticks), or None."""
        if mode in (FlightMode.ALTCTL, FlightMode.STABILIZED) and self.sticks(link_now_us) is None:
            return Outcome(Result.TEMPORARILY_REJECTED, f"{mode.value} denied: no manual control input")
        return None

    def arming_refusal(self, mode: FlightMode, link_now_us: int) -> Outcome | None:
        """PX4's throttle checks for arming in a manual mode, or None."""
        reading = self.sticks(link_now_us)
        # STABILIZED and ALTCTL fly only on sticks; POSCTL holds without, but not once they were lost
        needs = mode in (FlightMode.STABILIZED, FlightMode.ALTCTL) or (
            mode is FlightMode.POSCTL and self.input.ever
        )
        if needs and reading is None:
            return Outcome(Result.TEMPORARILY_REJECTED, "Arming denied: manual control lost")
        if reading is None:
            return None
        if mode in CLIMB_RATE_MODES and reading.throttle > _THROTTLE_CENTRE_MAX:
            return Outcome(Result.TEMPORARILY_REJECTED, "Arming denied: throttle above center")
        if mode is FlightMode.STABILIZED and reading.throttle >= _THROTTLE_HIGH:
            return Outcome(Result.TEMPORARILY_REJECTED, "Arming denied: high throttle")
        return None

    def takeoff_requested(self, mode: FlightMode, link_now_us: int) -> bool:
        """On the ground in a manual mode, the sticks ask to leave it."""
        reading = self.sticks(link_now_us)
        if reading is None:
            return False
        if mode in CLIMB_RATE_MODES:
            return 2.0 * reading.throttle - 1.0 > self.params.get("MPC_HOLD_DZ")
        return mode is FlightMode.STABILIZED and reading.throttle > 0.5

    def takes_over(self, link_now_us: int) -> bool:
        """A fresh reading with a stick beyond ``COM_RC_STICK_OV`` (the throttle measured from centre)."""
        r = self.sticks(link_now_us)
        if r is None:
            return False
        limit = self.params.get("COM_RC_STICK_OV") / 100.0
        return max(abs(r.pitch), abs(r.roll), abs(r.yaw), abs(2.0 * r.throttle - 1.0)) > limit
