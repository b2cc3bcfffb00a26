"""What ground-truth mode flies on: the simulator's true state, in the flight core's local frame.

``autopilot --ground-truth`` (and ``sitl.inprocess``) fly on HIL_STATE_QUATERNION instead of the
estimate, as PX4 SITL's groundtruth modes do. The truth arrives geodetic; its local frame is the
configured origin (``--home``, as ``commander set_ekf_origin`` sets it) or, without one, the first
truth sample's position. An in-process plant that shares the origin may hand the ENU position directly.
"""

from __future__ import annotations

from autopilot.geodesy import LocalFrame
from autopilot.messages import GroundTruth, VehicleState


class TruthSource:
    """The latest true state and the local frame it is expressed in.

    Args:
        fixed_origin: the configured geodetic origin (lat [deg], lon [deg], alt [m AMSL]), or None
            to take the first sample's.
    """

    __slots__ = ("_fixed_origin", "_frame", "_local", "origin_lla", "truth")

    def __init__(self, fixed_origin: tuple[float, float, float] | None) -> None:
        self._fixed_origin = fixed_origin
        self.truth: GroundTruth | None = None
        """The latest sample, as received."""
        self.origin_lla: tuple[float, float, float] | None = None
        """The origin of the local frame, once the first sample has come (or the fixed one)."""
        self._frame: LocalFrame | None = None
        self._local = False

    def on_truth(self, truth: GroundTruth, *, local: bool = False) -> None:
        """A sample; ``local``: its ``pos_enu_m`` is in this frame already (same origin)."""
        self.truth = truth
        self._local = local

    def new_timeline(self) -> None:
        """The simulator restarted: the next sample sets the origin again (unless it is fixed)."""
        self.origin_lla = None
        self._frame = None

    def state(self) -> VehicleState | None:
        """The true state in the local frame [m, ENU; body FLU], None before the first sample."""
        truth = self.truth
        if truth is None:
            return None
        frame = self._frame
        if frame is None:
            self.origin_lla = self._fixed_origin or (truth.lat_deg, truth.lon_deg, truth.alt_amsl_m)
            frame = self._frame = LocalFrame(*self.origin_lla)
        if self._local:
            pos = truth.pos_enu_m
        else:
            pos = frame.geodetic_to_enu(truth.lat_deg, truth.lon_deg, truth.alt_amsl_m)
        return VehicleState(truth.timestamp_us, pos, truth.vel_enu_m_s, truth.q_enu_flu, truth.rate_flu_rad_s)
