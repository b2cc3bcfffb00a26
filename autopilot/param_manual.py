"""Parameters of stick input and the manual modes (PX4 names, meanings and defaults).

Read by :mod:`autopilot.nav.manual_input` (shaping, loss), :mod:`autopilot.nav.modes.manual` (the
three modes), :mod:`autopilot.mavlink.manual` (RC_CHANNELS_OVERRIDE's channel map and calibration) and
the commander's failsafe and arming checks. PX4 sources: ``mc_pos_control_params.c``,
``commander_params.yaml``, ``rc_params.c``.
"""

from __future__ import annotations

from autopilot.param_def import ParamDef
from autopilot.param_def import float_param as _f
from autopilot.param_def import int_param as _i

_MAN = "Manual control (PX4 names, meanings and defaults)"
_RC = "RC channels: RC_CHANNELS_OVERRIDE's map and calibration (PX4's)"

RC_CALIBRATED_CHANNELS = 8
"""Channels with a calibration (RCn_MIN/TRIM/MAX); the map may point at these."""

_CALIBRATION: tuple[ParamDef, ...] = tuple(
    p
    for n in range(1, RC_CALIBRATED_CHANNELS + 1)
    for p in (
        _f(f"RC{n}_MIN", 1000.0, 800.0, 1500.0, "us", _RC, f"Pulse width of channel {n} at one end."),
        _f(f"RC{n}_TRIM", 1500.0, 800.0, 2200.0, "us", _RC, f"Pulse width of channel {n} at the centre."),
        _f(f"RC{n}_MAX", 2000.0, 1500.0, 2200.0, "us", _RC, f"Pulse width of channel {n} at the other end."),
    )
)

MANUAL_PARAMS: tuple[ParamDef, ...] = (
    _f("MPC_MAN_TILT_MAX", 35.0, 1.0, 85.0, "deg", _MAN, "Tilt at full roll or pitch stick."),
    _f("MPC_MAN_Y_MAX", 150.0, 1.0, 400.0, "deg/s", _MAN, "Yaw rate at full yaw stick."),
    _f("MPC_VEL_MANUAL", 10.0, 1.0, 20.0, "m/s", _MAN, "Horizontal speed at full stick in POSCTL."),
    _f(
        "MPC_HOLD_DZ",
        0.1,
        0.0,
        0.9,
        "",
        _MAN,
        "Stick dead zone (fraction of full travel) in which POSCTL and ALTCTL hold position and altitude.",
    ),
    _f("MPC_XY_MAN_EXPO", 0.6, 0.0, 1.0, "", _MAN, "Expo of the POSCTL velocity sticks: (1-e) s + e s^3."),
    _f("MPC_Z_MAN_EXPO", 0.6, 0.0, 1.0, "", _MAN, "Expo of the throttle stick's climb rate."),
    _f("MPC_YAW_EXPO", 0.6, 0.0, 1.0, "", _MAN, "Expo of the yaw stick."),
    _f(
        "MPC_MANTHR_MIN",
        0.08,
        0.0,
        1.0,
        "",
        _MAN,
        "STABILIZED: collective thrust (fraction of full) at zero throttle once in the air; mid stick "
        "is hover thrust.",
    ),
    _f("COM_RC_LOSS_T", 0.5, 0.0, 35.0, "s", _MAN, "No stick input for this long: manual control lost."),
    _i(
        "NAV_RCL_ACT",
        2,
        0,
        6,
        "",
        _MAN,
        "Manual-control loss action: 0 off, 1 Hold, 2 Return, 3 Land, 5 Terminate, 6 Disarm (only once "
        "stick input has been received).",
    ),
    _f(
        "COM_RC_STICK_OV",
        30.0,
        5.0,
        80.0,
        "%",
        _MAN,
        "Stick deflection that takes over (POSCTL) during a failsafe's hold delay.",
    ),
    _i("RC_MAP_ROLL", 1, 1, RC_CALIBRATED_CHANNELS, "", _RC, "RC channel of the roll stick."),
    _i("RC_MAP_PITCH", 2, 1, RC_CALIBRATED_CHANNELS, "", _RC, "RC channel of the pitch stick."),
    _i("RC_MAP_THROTTLE", 3, 1, RC_CALIBRATED_CHANNELS, "", _RC, "RC channel of the throttle stick."),
    _i("RC_MAP_YAW", 4, 1, RC_CALIBRATED_CHANNELS, "", _RC, "RC channel of the yaw stick."),
    *_CALIBRATION,
)
