"""POSCTL, ALTCTL and STABILIZED: the pilot's sticks enter the seed's cascade at three stages.

Sticks are :class:`~autopilot.nav.manual_input.ManualInput` values (pitch forward +, roll right +,
yaw right +, throttle 0…1); a mode without a fresh reading flies them centred (the loss failsafe acts
after ``COM_RC_LOSS_T``). PX4's ``FlightTaskManualPosition``, ``FlightTaskManualAltitude`` and
``mc_att_control``'s manual attitude are the models; the stages are the seed's:

* **POSCTL** enters at the position PID (seed eq. 21): the roll and pitch sticks (dead zone
  ``MPC_HOLD_DZ``, expo ``MPC_XY_MAN_EXPO``) ask for a horizontal velocity in the heading frame, up to
  ``MPC_VEL_MANUAL`` at full stick; the throttle asks for a climb rate (below). The jerk-limited
  smoother ramps to that velocity and integrates its own position, and the setpoint carries both:
  the PID follows the ramp's path, so drag leaves no speed deficit, centred sticks brake along the
  ramp and the position where it stops is held. Without any stick input since boot POSCTL holds the
  point it was entered at (:class:`~autopilot.nav.modes.hold.HoldMode`), as before.
* **ALTCTL** enters at the tilt stage (eq. 26–27) horizontally and at the PID vertically: the roll and
  pitch sticks set a horizontal acceleration ``s · r(MPC_MAN_TILT_MAX) · g`` in the heading frame
  (``r`` = the attitude law's tilt ratio, ``tan`` for the geometric law: PX4's stick-to-acceleration
  mapping), which eq. (27) turns into the tilt; the setpoint marks x and y open-loop
  (:attr:`~autopilot.messages.TrajectorySetpoint.xy_open_loop`). The throttle's climb rate goes
  through the smoother's vertical axis, which holds the altitude where it stops.
* **STABILIZED** enters at the attitude PD (eq. 29–31): roll and pitch angle up to
  ``MPC_MAN_TILT_MAX`` (a tilt vector, as PX4: its length is limited, so a diagonal stick does not
  tilt further than a straight one), heading integrated from the yaw stick, collective thrust from
  the throttle: ``MPC_MANTHR_MIN`` at the bottom, hover thrust at mid stick, full thrust at the top.

Throttle to climb rate (ALTCTL, POSCTL): ``c = expo_deadzone(2 t − 1, MPC_Z_MAN_EXPO, MPC_HOLD_DZ)``,
``c · MPC_Z_VEL_MAX_UP`` up, ``c · MPC_Z_VEL_MAX_DN`` down. Yaw: ``expo_deadzone(yaw, MPC_YAW_EXPO,
MPC_HOLD_DZ) · MPC_MAN_Y_MAX``, clockwise for a right stick (ENU yaw decreases).

The heading frame is the vehicle's yaw ψ (ENU): forward ``(cos ψ, sin ψ)``, right ``(sin ψ, −cos ψ)``.
"""

from __future__ import annotations

import math
from dataclasses import replace

from autopilot.airframe import STANDARD_GRAVITY_M_S2 as _G
from autopilot.control.tilt import horizontal_limit_ratio
from autopilot.messages import TrajectorySetpoint, VehicleState
from autopilot.nav.commander import yaw_of
from autopilot.nav.manual_input import CENTRED, expo_deadzone
from autopilot.nav.modes.base import Mode
from autopilot.nav.trajectory import SmootherLimits
from autopilot.rotation import Quat, quat_multiply, wrap_pi


def _sticks(mode: Mode, now_us: int) -> tuple[float, float, float, float]:
    """(pitch, roll, yaw, throttle) of the fresh reading, centred without one."""
    reading = mode.nav.sticks(now_us)
    if reading is None:
        return CENTRED
    return reading.pitch, reading.roll, reading.yaw, reading.throttle


class _Sticks(Mode):
    """What the three modes share: climb rate, yaw and the heading frame from the sticks."""

    def climb_rate(self, throttle: float) -> float:
        """Climb rate [m/s, + up] the throttle stick asks for."""
        p = self.nav.params
        c = expo_deadzone(2.0 * throttle - 1.0, p.get("MPC_Z_MAN_EXPO"), p.get("MPC_HOLD_DZ"))
        return c * (p.get("MPC_Z_VEL_MAX_UP") if c > 0.0 else p.get("MPC_Z_VEL_MAX_DN"))

    def steer_yaw(self, yaw_stick: float, dt_s: float) -> float:
        """Advance the held heading by the yaw stick's rate; returns the rate [rad/s, ENU]."""
        p = self.nav.params
        s = expo_deadzone(yaw_stick, p.get("MPC_YAW_EXPO"), p.get("MPC_HOLD_DZ"))
        rate = -s * math.radians(p.get("MPC_MAN_Y_MAX"))  # right stick: clockwise, ENU yaw decreases
        g = self.nav.guidance
        g.hold_yaw = wrap_pi(g.hold_yaw + rate * dt_s)
        return rate

    def limits(self, limits: SmootherLimits) -> SmootherLimits:
        """The smoother's limits with the manual speeds and yaw rate."""
        p = self.nav.params
        return replace(
            limits,
            vel_xy_m_s=p.get("MPC_VEL_MANUAL"),
            vel_up_m_s=p.get("MPC_Z_VEL_MAX_UP"),
            vel_down_m_s=p.get("MPC_Z_VEL_MAX_DN"),
            yaw_rate_rad_s=math.radians(p.get("MPC_MAN_Y_MAX")),
        )


def heading_to_enu(state: VehicleState, forward: float, right: float) -> tuple[float, float]:
    """A horizontal vector given (forward, right) in the vehicle's heading frame, as its (east, north)
    components in ENU (same unit)."""
    psi = yaw_of(state)
    c, s = math.cos(psi), math.sin(psi)
    return forward * c + right * s, forward * s - right * c


def _unit_disc(a: float, b: float) -> tuple[float, float]:
    """(a, b) scaled into the unit disc (PX4 normalises a diagonal stick)."""
    n = math.hypot(a, b)
    return (a / n, b / n) if n > 1.0 else (a, b)


class PositionStickMode(_Sticks):
    """POSCTL: sticks → velocity ramp with its path → position PID."""

    def setpoint(
        self, now_us: int, state: VehicleState, dt_s: float, limits: SmootherLimits
    ) -> TrajectorySetpoint:
        """The smoothed stick velocity, with the ramp's position (hold when the sticks centre)."""
        nav = self.nav
        if not nav.manual.ever:
            return nav.hold_mode.setpoint(now_us, state, dt_s, limits)
        pitch, roll, yaw, throttle = _sticks(self, now_us)
        p = nav.params
        e, dz, v_max = p.get("MPC_XY_MAN_EXPO"), p.get("MPC_HOLD_DZ"), p.get("MPC_VEL_MANUAL")
        fwd, right = _unit_disc(expo_deadzone(pitch, e, dz), expo_deadzone(roll, e, dz))
        ve, vn = heading_to_enu(state, fwd * v_max, right * v_max)
        self.steer_yaw(yaw, dt_s)
        g = nav.guidance
        sp = g.steer((ve, vn, self.climb_rate(throttle)), g.hold_yaw, dt_s, self.limits(limits))
        g.hold = sp.pos_enu_m  # where a hold (failsafe, sticks gone) takes over from
        return sp


class AltitudeStickMode(_Sticks):
    """ALTCTL: roll/pitch sticks → horizontal acceleration (the tilt); throttle → climb-rate ramp."""

    def setpoint(
        self, now_us: int, state: VehicleState, dt_s: float, limits: SmootherLimits
    ) -> TrajectorySetpoint:
        """Open-loop horizontal acceleration from the sticks, the vertical ramp closed-loop."""
        nav = self.nav
        pitch, roll, yaw, throttle = _sticks(self, now_us)
        p = nav.params
        tilt_max = math.radians(p.get("MPC_MAN_TILT_MAX"))
        ratio = horizontal_limit_ratio(tilt_max, geometric=p.get_int("ATT_LAW") == 1)
        fwd, right = _unit_disc(pitch, roll)
        ae, an = heading_to_enu(state, fwd * ratio * _G, right * ratio * _G)
        self.steer_yaw(yaw, dt_s)
        g = nav.guidance
        (x, y, _), (vx, vy, _) = state.pos_enu_m, state.vel_enu_m_s
        vertical = g.steer((vx, vy, self.climb_rate(throttle)), g.hold_yaw, dt_s, self.limits(limits))
        assert vertical.pos_enu_m is not None
        assert vertical.vel_enu_m_s is not None
        assert vertical.acc_enu_m_s2 is not None
        if g.smoother is not None:  # the horizontal trajectory rides with the vehicle
            g.smoother.place_xy((x, y), (vx, vy))
        g.hold = (x, y, vertical.pos_enu_m[2])
        return TrajectorySetpoint(
            timestamp_us=vertical.timestamp_us,
            pos_enu_m=(x, y, vertical.pos_enu_m[2]),
            vel_enu_m_s=(vx, vy, vertical.vel_enu_m_s[2]),
            acc_enu_m_s2=(ae, an, vertical.acc_enu_m_s2[2]),
            yaw_rad=vertical.yaw_rad,
            yaw_rate_rad_s=vertical.yaw_rate_rad_s,
            xy_open_loop=True,
        )


class AttitudeStickMode(_Sticks):
    """STABILIZED: sticks → attitude and collective thrust (the attitude PD's input)."""

    def setpoint(
        self, now_us: int, state: VehicleState, dt_s: float, limits: SmootherLimits
    ) -> TrajectorySetpoint | None:
        """No trajectory: STABILIZED flies :meth:`attitude` (the navigator asks for that instead)."""
        return None

    def attitude(self, now_us: int, state: VehicleState, dt_s: float) -> tuple[Quat, float]:
        """Desired attitude (body FLU → ENU) and collective thrust (fraction of full thrust)."""
        nav = self.nav
        pitch, roll, yaw, throttle = _sticks(self, now_us)
        p = nav.params
        tilt_max = math.radians(p.get("MPC_MAN_TILT_MAX"))
        # tilt vector about the body axes (FLU): roll right is +x, pitch forward (nose down) is +y
        tx, ty = _unit_disc(roll, pitch)
        tx, ty = tx * tilt_max, ty * tilt_max
        self.steer_yaw(yaw, dt_s)
        nav.guidance.follow(state, state.vel_enu_m_s)  # the trajectory stays on the vehicle
        return _yaw_then_tilt(nav.guidance.hold_yaw, tx, ty), self.thrust(throttle)

    def thrust(self, throttle: float) -> float:
        """Collective thrust [fraction of full] of the throttle stick: piecewise linear through
        ``MPC_MANTHR_MIN`` (0), hover (0.5) and full (1)."""
        t = min(1.0, max(0.0, throttle))
        low, hover = self.nav.params.get("MPC_MANTHR_MIN"), self.nav.hover_thrust_norm
        if t <= 0.5:
            return low + (hover - low) * (t / 0.5)
        return hover + (1.0 - hover) * ((t - 0.5) / 0.5)


def _yaw_then_tilt(yaw_rad: float, tx: float, ty: float) -> Quat:
    """``q_yaw ⊗ q_tilt``: the heading about world z, then the tilt vector (an axis-angle about the body's
    x and y) — PX4's ``Quatf(Eulerf(0, 0, yaw)) * AxisAnglef(v)``, Hamilton, w first."""
    angle = math.hypot(tx, ty)
    if angle > 0.0:
        s = math.sin(0.5 * angle) / angle
        q_tilt = (math.cos(0.5 * angle), tx * s, ty * s, 0.0)
    else:
        q_tilt = (1.0, 0.0, 0.0, 0.0)
    q_yaw = (math.cos(0.5 * yaw_rad), 0.0, 0.0, math.sin(0.5 * yaw_rad))
    return quat_multiply(q_yaw, q_tilt)
