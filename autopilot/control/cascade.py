"""The whole cascade of seed step 10, assembled from the pure stages.

    TrajectorySetpoint ─ position PID (eq. 21–22) ─► AccelerationSetpoint
        ─ tilt and thrust (eq. 27–28, or geometric) ─► AttitudeSetpoint
        ─ attitude law (eq. 29–31, or SO(3)) ─► WrenchSetpoint
        ─ allocation (eq. 32–37, step 22) ─► RotorCommand

The position half (:meth:`Cascade.update_position`) and the attitude half
(:meth:`Cascade.update_attitude`) run at their own rates (``LOOP_POS_HZ``, ``LOOP_ATT_HZ``); the caller
owns timing. No I/O and no clock here: time enters only as ``dt_s`` and message timestamps.
"""

from __future__ import annotations

import math

from autopilot.airframe import Vehicle
from autopilot.control.allocation import Allocator
from autopilot.control.attitude import EulerAttitudePd, GeometricAttitude
from autopilot.control.gains import AttitudeGains, PositionGains
from autopilot.control.position import PositionPid
from autopilot.control.tilt import euler_tilt, geometric_tilt
from autopilot.messages import AttitudeSetpoint, RotorCommand, TrajectorySetpoint, VehicleState
from autopilot.params import ParamStore

_isfinite = math.isfinite


class InvalidSetpointError(ValueError):
    """A setpoint or state with NaN/Inf fields; the cascade refuses it and keeps its previous output."""


def _finite(values: tuple[float, ...] | None) -> bool:
    return values is None or all(math.isfinite(v) for v in values)


def check_setpoint(sp: TrajectorySetpoint) -> None:
    """Raise :class:`InvalidSetpointError` naming the first non-finite field of ``sp``."""
    # fast path first: this runs every position-loop tick
    p, v, a = sp.pos_enu_m, sp.vel_enu_m_s, sp.acc_enu_m_s2
    if (
        (p is None or (_isfinite(p[0]) and _isfinite(p[1]) and _isfinite(p[2])))
        and (v is None or (_isfinite(v[0]) and _isfinite(v[1]) and _isfinite(v[2])))
        and (a is None or (_isfinite(a[0]) and _isfinite(a[1]) and _isfinite(a[2])))
        and _isfinite(sp.yaw_rad)
        and _isfinite(sp.yaw_rate_rad_s)
    ):
        return
    for name in ("pos_enu_m", "vel_enu_m_s", "acc_enu_m_s2"):
        if not _finite(getattr(sp, name)):
            raise InvalidSetpointError(f"setpoint field {name} is not finite: {getattr(sp, name)}")
    for name in ("yaw_rad", "yaw_rate_rad_s"):
        if not math.isfinite(getattr(sp, name)):
            raise InvalidSetpointError(f"setpoint field {name} is not finite: {getattr(sp, name)}")


def check_state(state: VehicleState) -> None:
    """Raise :class:`InvalidSetpointError` if the state estimate holds NaN/Inf."""
    # x − x is 0.0 for every finite x and NaN for NaN or ±Inf: one sum tests all 13 numbers
    p, v, q, w = state.pos_enu_m, state.vel_enu_m_s, state.q_enu_flu, state.rate_flu_rad_s
    total = p[0] + p[1] + p[2] + v[0] + v[1] + v[2] + q[0] + q[1] + q[2] + q[3] + w[0] + w[1] + w[2]
    if total - total == 0.0:
        return
    for name in ("pos_enu_m", "vel_enu_m_s", "q_enu_flu", "rate_flu_rad_s"):
        if not _finite(getattr(state, name)):
            raise InvalidSetpointError(f"state field {name} is not finite")


class Cascade:
    """Position loop, tilt extraction, attitude loop and allocator for one vehicle."""

    __slots__ = (
        "_attitude",
        "_tilt_max_rad",
        "allocator",
        "attitude_gains",
        "position",
        "position_gains",
        "vehicle",
    )

    def __init__(self, vehicle: Vehicle, params: ParamStore) -> None:
        self.vehicle = vehicle
        self.position_gains = PositionGains.from_params(params)
        self.attitude_gains = AttitudeGains.from_params(params)
        self.position = PositionPid(self.position_gains)
        self._attitude: EulerAttitudePd | GeometricAttitude = self._make_attitude_law()
        self._tilt_max_rad = self.position_gains.tilt_max_rad
        self.allocator = Allocator(vehicle, priority=params.get_int("CA_PRIORITY") == 1)

    def _make_attitude_law(self) -> EulerAttitudePd | GeometricAttitude:
        if self.attitude_gains.geometric:
            return GeometricAttitude(self.vehicle, self.attitude_gains)
        return EulerAttitudePd(self.vehicle, self.attitude_gains)

    @property
    def geometric(self) -> bool:
        """True when the SO(3) law is selected."""
        return self.attitude_gains.geometric

    def apply_params(self, params: ParamStore) -> None:
        """Re-read gains and limits (after a PARAM_SET); integrators are kept."""
        self.position_gains = PositionGains.from_params(params)
        self.attitude_gains = AttitudeGains.from_params(params)
        self.position.set_gains(self.position_gains)
        self._tilt_max_rad = self.position_gains.tilt_max_rad
        self._attitude = self._make_attitude_law()
        self.allocator = Allocator(self.vehicle, priority=params.get_int("CA_PRIORITY") == 1)

    def update_position(self, sp: TrajectorySetpoint, state: VehicleState, dt_s: float) -> AttitudeSetpoint:
        """Position PID and tilt extraction (position-loop rate).

        Raises:
            InvalidSetpointError: ``sp`` or ``state`` holds NaN/Inf; nothing is updated.
        """
        check_setpoint(sp)
        check_state(state)
        acc_sp = self.position.update(sp, state, dt_s)
        # the ATT_LAW flag the PID's horizontal limit (so saturated_xy) was computed with picks the law
        if self.position_gains.geometric:
            return geometric_tilt(acc_sp, self._tilt_max_rad)
        return euler_tilt(acc_sp, self._tilt_max_rad)

    def update_attitude(self, att_sp: AttitudeSetpoint, state: VehicleState) -> RotorCommand:
        """Attitude law and allocation (attitude-loop rate)."""
        return self.allocator.allocate(self._attitude.update(att_sp, state))

    def step(self, sp: TrajectorySetpoint, state: VehicleState, dt_s: float) -> RotorCommand:
        """Both halves at once (for tests and benchmarks that run everything at one rate)."""
        return self.update_attitude(self.update_position(sp, state, dt_s), state)
