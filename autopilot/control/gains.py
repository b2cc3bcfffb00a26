"""Typed, SI gain sets built once from the parameter table (degrees and Hz become rad and s here)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from autopilot.params import ParamStore
from autopilot.rotation import Vec3


@dataclass(frozen=True, slots=True)
class PositionGains:
    """Gains and limits of the position PID (seed eq. 21–22), per ENU axis.

    Attributes:
        kp: position gains ``(k_px, k_py, k_pz)`` [1/s²].
        kd: velocity gains [1/s].
        ki: integral gains [1/s³].
        int_band_m: an axis integrates only while its |error| is within this band [m].
        int_lim_xy_m_s2: bound on the horizontal integral contribution [m/s²].
        int_lim_z_m_s2: bound on the vertical integral contribution [m/s²].
        vel_max_xy_m_s: horizontal speed the position term may request [m/s].
        vel_max_up_m_s: climb speed the position term may request [m/s].
        vel_max_down_m_s: descent speed the position term may request [m/s].
        acc_up_max_m_s2: largest commanded z̈_c [m/s²].
        acc_down_max_m_s2: largest commanded −z̈_c [m/s²].
        tilt_max_rad: tilt clamp [rad].
        geometric: the tilt is extracted by the geometric law (``ATT_LAW = 1``), whose clamp lets
            through ``tan(tilt_max)`` times the specific thrust, not eq. (27)'s ``tilt_max`` times it.
    """

    kp: Vec3
    kd: Vec3
    ki: Vec3
    int_band_m: float
    int_lim_xy_m_s2: float
    int_lim_z_m_s2: float
    vel_max_xy_m_s: float
    vel_max_up_m_s: float
    vel_max_down_m_s: float
    acc_up_max_m_s2: float
    acc_down_max_m_s2: float
    tilt_max_rad: float
    geometric: bool

    @classmethod
    def from_params(cls, p: ParamStore) -> PositionGains:
        """Read the ``PC_*`` and ``MPC_*`` parameters, and ``ATT_LAW`` for the tilt law's clamp."""
        return cls(
            kp=(p.get("PC_X_P"), p.get("PC_Y_P"), p.get("PC_Z_P")),
            kd=(p.get("PC_X_D"), p.get("PC_Y_D"), p.get("PC_Z_D")),
            ki=(p.get("PC_X_I"), p.get("PC_Y_I"), p.get("PC_Z_I")),
            int_band_m=p.get("PC_I_BAND"),
            int_lim_xy_m_s2=p.get("PC_XY_I_LIM"),
            int_lim_z_m_s2=p.get("PC_Z_I_LIM"),
            vel_max_xy_m_s=p.get("MPC_XY_VEL_MAX"),
            vel_max_up_m_s=p.get("MPC_Z_VEL_MAX_UP"),
            vel_max_down_m_s=p.get("MPC_Z_VEL_MAX_DN"),
            acc_up_max_m_s2=p.get("MPC_ACC_UP_MAX"),
            acc_down_max_m_s2=p.get("MPC_ACC_DOWN_MAX"),
            tilt_max_rad=math.radians(p.get("MPC_TILTMAX_AIR")),
            geometric=p.get_int("ATT_LAW") == 1,
        )


@dataclass(frozen=True, slots=True)
class AttitudeGains:
    """Gains of the attitude laws.

    Attributes:
        kp: Euler PD angle gains ``(φ, θ, ψ)`` [1/s²] (seed eq. 29).
        kd: Euler PD rate gains [1/s].
        geo_kr: geometric law rotation-error gains per body axis [1/s²].
        geo_kw: geometric law angular-velocity-error gains [1/s].
        yaw_rate_max_rad_s: yaw rate the yaw error may request [rad/s]; bounds the yaw torque a large
            heading change asks for, so yaw cannot starve lift in the allocator.
        gyro_feedforward: add ω × Iω (seed step 15).
        tilt_compensation: divide thrust by cφ cθ (seed step 13).
        geometric: use the SO(3) law instead of the Euler PD.
    """

    kp: Vec3
    kd: Vec3
    geo_kr: Vec3
    geo_kw: Vec3
    yaw_rate_max_rad_s: float
    gyro_feedforward: bool
    tilt_compensation: bool
    geometric: bool

    @classmethod
    def from_params(cls, p: ParamStore) -> AttitudeGains:
        """Read the ``ATT_*``, ``GEO_*`` and ``MPC_TILT_COMP`` parameters."""
        return cls(
            kp=(p.get("ATT_ROLL_P"), p.get("ATT_PITCH_P"), p.get("ATT_YAW_P")),
            kd=(p.get("ATT_ROLL_D"), p.get("ATT_PITCH_D"), p.get("ATT_YAW_D")),
            geo_kr=(p.get("GEO_KR_RP"), p.get("GEO_KR_RP"), p.get("GEO_KR_Y")),
            geo_kw=(p.get("GEO_KW_RP"), p.get("GEO_KW_RP"), p.get("GEO_KW_Y")),
            yaw_rate_max_rad_s=math.radians(p.get("MC_YAWRATE_MAX")),
            gyro_feedforward=p.get_int("ATT_GYRO_FF") == 1,
            tilt_compensation=p.get_int("MPC_TILT_COMP") == 1,
            geometric=p.get_int("ATT_LAW") == 1,
        )
