"""The one parameter table: every gain, limit and rate is declared here exactly once.

Each :class:`ParamDef` carries name, type, default, range, unit and description; validation, the
MAVLink parameter protocol, persistence and the generated docs all read :data:`PARAMS`. Names follow
PX4 where PX4 has a parameter of the same meaning (``MPC_TILTMAX_AIR``, ``MPC_XY_VEL_MAX`` …); laws
that PX4 does not have (the seed's position PID and attitude PD) get their own prefixes so a PX4 name
never carries a different meaning here.

Units are for people (deg, Hz); the laws take SI, converted once in ``autopilot.control.gains``.
"""

from __future__ import annotations

from collections.abc import Mapping

from autopilot.param_def import ParamDef, ParamType
from autopilot.param_def import float_param as _f
from autopilot.param_def import int_param as _i
from autopilot.param_manual import MANUAL_PARAMS

__all__ = ["PARAMS", "PARAMS_BY_NAME", "ParamDef", "ParamType"]

_POS = "Position control (seed eq. 21-22)"
_TILT = "Tilt and thrust (seed eq. 27-28)"
_ATT = "Attitude control (seed eq. 29-31)"
_GEO = "Geometric attitude control (Lee et al. 2010)"
_CA = "Control allocation (seed eq. 32-37, step 22)"
_LOOP = "Loop rates"
_NAV = "Navigation (PX4 names and meanings)"
_SYS = "System"
_FS = "Failsafes and arming checks (PX4 names; defaults PX4's unless the description says otherwise)"

_CONTROL: tuple[ParamDef, ...] = (
    # --- position PID, one gain per world axis (ENU x East, y North, z Up) -----------------------
    _f("PC_X_P", 1.2, 0.0, 20.0, "1/s^2", _POS, "Position gain k_p on the east axis: m/s^2 per m of error."),
    _f("PC_Y_P", 1.2, 0.0, 20.0, "1/s^2", _POS, "Position gain k_p on the north axis."),
    _f("PC_Z_P", 2.5, 0.0, 20.0, "1/s^2", _POS, "Position gain k_p on the up axis."),
    _f("PC_X_D", 2.2, 0.0, 20.0, "1/s", _POS, "Velocity gain k_d on the east axis: m/s^2 per m/s of error."),
    _f("PC_Y_D", 2.2, 0.0, 20.0, "1/s", _POS, "Velocity gain k_d on the north axis."),
    _f("PC_Z_D", 3.2, 0.0, 20.0, "1/s", _POS, "Velocity gain k_d on the up axis."),
    _f("PC_X_I", 0.05, 0.0, 5.0, "1/s^3", _POS, "Integral gain k_i on the east axis."),
    _f("PC_Y_I", 0.05, 0.0, 5.0, "1/s^3", _POS, "Integral gain k_i on the north axis."),
    _f(
        "PC_Z_I",
        0.4,
        0.0,
        5.0,
        "1/s^3",
        _POS,
        "Integral gain k_i on the up axis (absorbs mass and kf errors).",
    ),
    _f(
        "PC_I_BAND",
        0.5,
        0.0,
        100.0,
        "m",
        _POS,
        "Integrators accumulate only while that axis' position error is within this band (no step windup).",
    ),
    _f(
        "PC_XY_I_LIM",
        2.0,
        0.0,
        10.0,
        "m/s^2",
        _POS,
        "Largest horizontal acceleration the integrators may add.",
    ),
    _f("PC_Z_I_LIM", 4.0, 0.0, 10.0, "m/s^2", _POS, "Largest vertical acceleration the integrator may add."),
    _f(
        "MPC_XY_VEL_MAX",
        12.0,
        0.5,
        20.0,
        "m/s",
        _POS,
        "Horizontal speed the position term may ask for: k_p e is limited to k_d v_max.",
    ),
    _f("MPC_Z_VEL_MAX_UP", 3.0, 0.5, 8.0, "m/s", _POS, "Climb speed the position term may ask for."),
    _f("MPC_Z_VEL_MAX_DN", 1.5, 0.5, 4.0, "m/s", _POS, "Descent speed the position term may ask for."),
    _f("MPC_ACC_UP_MAX", 4.0, 1.0, 15.0, "m/s^2", _POS, "Largest commanded upward acceleration."),
    _f(
        "MPC_ACC_DOWN_MAX",
        3.0,
        1.0,
        9.0,
        "m/s^2",
        _POS,
        "Largest commanded downward acceleration (keeps the specific thrust z''_c + g positive).",
    ),
    # --- tilt and thrust ---------------------------------------------------------------------------
    _f("MPC_TILTMAX_AIR", 35.0, 5.0, 70.0, "deg", _TILT, "Largest tilt of the body z axis from vertical."),
    _i("MPC_TILT_COMP", 1, 0, 1, "", _TILT, "1: divide total thrust by cos(roll)cos(pitch) (seed step 13)."),
    # --- attitude PD, output angular acceleration ----------------------------------------------------
    _f(
        "ATT_ROLL_P",
        120.0,
        0.0,
        1000.0,
        "1/s^2",
        _ATT,
        "Roll gain: rad/s^2 of angular acceleration per rad of error.",
    ),
    _f("ATT_PITCH_P", 120.0, 0.0, 1000.0, "1/s^2", _ATT, "Pitch gain: rad/s^2 per rad of error."),
    _f("ATT_YAW_P", 16.0, 0.0, 400.0, "1/s^2", _ATT, "Yaw gain: rad/s^2 per rad of (wrapped) error."),
    _f("ATT_ROLL_D", 18.0, 0.0, 100.0, "1/s", _ATT, "Roll-rate damping: rad/s^2 per rad/s of rate error."),
    _f("ATT_PITCH_D", 18.0, 0.0, 100.0, "1/s", _ATT, "Pitch-rate damping: rad/s^2 per rad/s of rate error."),
    _f("ATT_YAW_D", 7.0, 0.0, 100.0, "1/s", _ATT, "Yaw-rate damping: rad/s^2 per rad/s of rate error."),
    _f(
        "MC_YAWRATE_MAX",
        90.0,
        5.0,
        720.0,
        "deg/s",
        _ATT,
        "Largest yaw rate the yaw angle error may ask for: k_p e_psi is limited to k_d * this rate.",
    ),
    _i("ATT_GYRO_FF", 1, 0, 1, "", _ATT, "1: add the gyroscopic term w x I w to the torque (seed step 15)."),
    _i(
        "ATT_LAW",
        0,
        0,
        1,
        "",
        _ATT,
        "Attitude law: 0 Euler PD (seed eq. 29), 1 geometric SO(3) (Lee et al.).",
    ),
    # --- geometric SO(3) law ------------------------------------------------------------------------
    _f(
        "GEO_KR_RP",
        120.0,
        0.0,
        1000.0,
        "1/s^2",
        _GEO,
        "Rotation-error gain k_R on roll and pitch (per unit inertia).",
    ),
    _f("GEO_KR_Y", 16.0, 0.0, 400.0, "1/s^2", _GEO, "Rotation-error gain k_R on yaw (per unit inertia)."),
    _f("GEO_KW_RP", 18.0, 0.0, 100.0, "1/s", _GEO, "Angular-velocity-error gain k_Omega on roll and pitch."),
    _f("GEO_KW_Y", 7.0, 0.0, 100.0, "1/s", _GEO, "Angular-velocity-error gain k_Omega on yaw."),
    # --- allocation ----------------------------------------------------------------------------------
    _i(
        "CA_PRIORITY",
        1,
        0,
        1,
        "",
        _CA,
        "Saturation handling: 1 channel priority (roll/pitch, then yaw, then thrust; seed step 22), "
        "0 clip each motor.",
    ),
    # --- navigation: PX4 names, PX4 meanings (clients such as MAVSDK and QGC read and write these) -----
    _f("MIS_TAKEOFF_ALT", 2.5, 0.5, 100.0, "m", _NAV, "Altitude above home that AUTO.TAKEOFF climbs to."),
    _f("RTL_RETURN_ALT", 30.0, 2.0, 150.0, "m", _NAV, "Altitude above home at which AUTO.RTL flies back."),
    _f("MPC_XY_CRUISE", 5.0, 0.5, 20.0, "m/s", _NAV, "Horizontal cruise speed in the AUTO modes."),
    _f("MPC_Z_V_AUTO_UP", 3.0, 0.5, 8.0, "m/s", _NAV, "Climb speed in the AUTO modes."),
    _f("MPC_Z_V_AUTO_DN", 1.5, 0.5, 4.0, "m/s", _NAV, "Descent speed in the AUTO modes."),
    _f("MPC_LAND_SPEED", 0.7, 0.2, 2.0, "m/s", _NAV, "Descent speed of the final landing phase."),
    _f(
        "MPC_ACC_HOR",
        3.0,
        0.5,
        10.0,
        "m/s^2",
        _NAV,
        "Horizontal acceleration limit of the setpoint smoother.",
    ),
    _f("MPC_ACC_VERT", 2.0, 0.5, 8.0, "m/s^2", _NAV, "Vertical acceleration limit of the setpoint smoother."),
    _f("MPC_JERK_AUTO", 4.0, 1.0, 80.0, "m/s^3", _NAV, "Jerk limit of the setpoint smoother."),
    _f("MPC_YAWRAUTO_MAX", 45.0, 5.0, 360.0, "deg/s", _NAV, "Yaw rate limit of the setpoint smoother."),
    _f("NAV_ACC_RAD", 2.0, 0.05, 200.0, "m", _NAV, "Horizontal acceptance radius of a waypoint."),
    _f("NAV_MC_ALT_RAD", 0.8, 0.05, 200.0, "m", _NAV, "Vertical acceptance radius of a waypoint."),
    _f(
        "LNDMC_Z_VEL_MAX",
        0.25,
        0.05,
        2.0,
        "m/s",
        _NAV,
        "Land detector: vertical speed below which the vehicle may be landed.",
    ),
    _f("COM_OF_LOSS_T", 1.0, 0.2, 60.0, "s", _NAV, "Offboard setpoints older than this count as lost."),
    _f(
        "COM_DISARM_PRFLT",
        10.0,
        -1.0,
        300.0,
        "s",
        _NAV,
        "Armed on the ground without taking off for this long: auto-disarm (0 or less: never).",
    ),
    # --- failsafes -----------------------------------------------------------------------------------
    _f("COM_FAIL_ACT_T", 5.0, 0.0, 25.0, "s", _FS, "Hold this long before a deferrable failsafe action."),
    _f("COM_DL_LOSS_T", 10.0, 5.0, 300.0, "s", _FS, "No ground-station HEARTBEAT for this long: link lost."),
    _i(
        "NAV_DLL_ACT",
        2,
        0,
        6,
        "",
        _FS,
        "Link-loss action: 0 off, 1 Hold, 2 Return, 3 Land, 5 Terminate, 6 Disarm (PX4 ships 0; a vehicle "
        "without RC needs one, so 2 here).",
    ),
    _i(
        "COM_DLL_EXCEPT",
        0,
        0,
        7,
        "",
        _FS,
        "Modes without link-loss action: bit 0 Mission, 1 Hold, 2 Offboard.",
    ),
    _i(
        "COM_OBL_RC_ACT",
        0,
        0,
        7,
        "",
        _FS,
        "Offboard-loss action: 0 Position, 1 Altitude, 2 Manual, 5 Hold (all Hold: no RC), 3 Return, "
        "4 Land, 6 Terminate, 7 Disarm.",
    ),
    _i(
        "EKF2_NOAID_TOUT", 5000000, 500000, 10000000, "us", _FS, "No GNSS fused for this long: position lost."
    ),
    _f("SIM_BAT_DRAIN", 60.0, 1.0, 86400.0, "s", _FS, "Simulated pack: armed time from full to empty."),
    _f("SIM_BAT_MIN_PCT", 50.0, 0.0, 100.0, "%", _FS, "Simulated pack: the charge never drops below this."),
    _f(
        "BAT_LOW_THR",
        0.15,
        0.12,
        0.5,
        "",
        _FS,
        "Charge fraction of the low-battery warning; arming refused below.",
    ),
    _f("BAT_CRIT_THR", 0.07, 0.05, 0.5, "", _FS, "Charge fraction of the critical level."),
    _f("BAT_EMERGEN_THR", 0.05, 0.03, 0.5, "", _FS, "Charge fraction of the emergency level."),
    _i(
        "COM_LOW_BAT_ACT",
        3,
        0,
        3,
        "",
        _FS,
        "Battery action: 0 warn, 2 Land at critical, 3 Return at critical and Land at emergency (PX4 ships "
        "0: 3 here).",
    ),
    _i(
        "GF_ACTION",
        2,
        0,
        5,
        "",
        _FS,
        "Geofence action: 0 none, 1 warn, 2 Hold, 3 Return, 4 Terminate, 5 Land.",
    ),
    _f("GF_MAX_HOR_DIST", 0.0, 0.0, 10000.0, "m", _FS, "Largest horizontal distance from home (0: off)."),
    _f("GF_MAX_VER_DIST", 0.0, 0.0, 10000.0, "m", _FS, "Largest height above home (0: off)."),
    _i("GF_PREDICT", 1, 0, 1, "", _FS, "1: act when braking now would stop outside the fence (PX4's)."),
    # --- system ---------------------------------------------------------------------------------------
    _i(
        "SYS_FAILURE_EN",
        0,
        0,
        1,
        "",
        _SYS,
        "1: MAV_CMD_INJECT_FAILURE is accepted (PX4's failure injection).",
    ),
    _i("MAV_SYS_ID", 1, 1, 250, "", _SYS, "MAVLink system id (instance N uses 1+N unless set)."),
    _i("SYS_AUTOSTART", 4001, 0, 9999999, "", _SYS, "Airframe id, as PX4 numbers them (4001: generic quad)."),
    # --- loop rates -----------------------------------------------------------------------------------
    _i("LOOP_ATT_HZ", 250, 100, 1000, "Hz", _LOOP, "Rate of the attitude loop, mixer and actuator output."),
    _i("LOOP_POS_HZ", 50, 10, 250, "Hz", _LOOP, "Rate of the position loop."),
    _i(
        "LOOP_SPIN_US",
        300,
        0,
        10000,
        "us",
        _LOOP,
        "Wall-clock mode: wake at least this long before each tick and wait the rest actively (0: never).",
    ),
    _i(
        "LOOP_SPIN_MAX_US",
        4000,
        0,
        10000,
        "us",
        _LOOP,
        "Wall-clock mode: the early wake-up may grow to this (at most one period) to cover the timer "
        "delays seen (at most LOOP_SPIN_US: fixed).",
    ),
)

PARAMS: tuple[ParamDef, ...] = (*_CONTROL, *MANUAL_PARAMS)
"""Every parameter, in the order of the generated docs."""

PARAMS_BY_NAME: Mapping[str, ParamDef] = {p.name: p for p in PARAMS}


def _check_table() -> None:
    """Refuse, at import, a table with a name given twice, a name longer than MAVLink's 16 characters
    or a default outside its own range: every reader of the table relies on all three."""
    names = [p.name for p in PARAMS]
    if len(set(names)) != len(names):
        raise RuntimeError("duplicate parameter name in PARAMS")
    for p in PARAMS:
        if len(p.name) > 16 or not p.min <= p.default <= p.max:
            raise RuntimeError(f"bad parameter declaration {p.name}")


_check_table()
