"""Land detector: is the vehicle on the ground or in the air? (pure, clock-injected)

The idea is PX4's multicopter land detector (``MulticopterLandDetector``): a vehicle that is landed
does not move and needs far less thrust than hover, because the ground carries part of its weight
once the position controller keeps pushing the setpoint below the ground. Three stages, each of
which must hold continuously for a third of the trigger time (``trigger_time_s``, PX4
``LNDMC_TRIG_TIME``, 1 s), so "landed" needs about one second of uninterrupted evidence and any
interruption starts the chain again:

1. **ground contact** — no vertical movement (``|v_z| < LNDMC_Z_VEL_MAX``), no horizontal movement
   (``|v_xy| < xy_vel_max_m_s``) and low thrust (below ``low_thrust_fraction`` × hover);
2. **maybe landed** — ground contact and a thrust further below hover (``min_thrust_fraction``);
3. **landed** — maybe landed for the last stage time.

Hovering (thrust ≈ hover) never passes stage 1, and a descent at ``MPC_LAND_SPEED`` (0.7 m/s) moves
far faster than ``LNDMC_Z_VEL_MAX``; the short thrust dip at the start of a descent lasts well under a
second. Once landed the vehicle counts as on the ground until a takeoff is seen: thrust at least
``takeoff_thrust_fraction`` × hover while climbing faster than ``takeoff_climb_m_s`` (0.3 m/s), or a
height above ground above ``takeoff_alt_m`` (0.5 m) when the caller knows it. Disarmed is always on
the ground.

The detector only tells ground from air (MAVLink ``MAV_LANDED_STATE_ON_GROUND`` / ``_IN_AIR``);
``TAKEOFF`` and ``LANDING`` are phases the navigator knows from its mode.

The code is our own; only the staged structure and the parameter meanings follow PX4.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

from autopilot.params import ParamStore
from autopilot.rotation import Vec3


class LandState(enum.IntEnum):
    """``MAV_LANDED_STATE`` numbering. The detector returns ``ON_GROUND`` or ``IN_AIR``.

    Truthiness means "landed": ``bool(state)`` is True exactly for ``ON_GROUND``, so
    ``if detector.update(...):`` reads "if landed" (an IntEnum would otherwise be truthy for every
    state but ``UNDEFINED``).
    """

    UNDEFINED = 0
    ON_GROUND = 1
    IN_AIR = 2
    TAKEOFF = 3
    LANDING = 4

    def __bool__(self) -> bool:
        return self is LandState.ON_GROUND


@dataclass(frozen=True, slots=True)
class LandDetectorConfig:
    """Thresholds of the land detector.

    Attributes:
        z_vel_max_m_s: vertical speed below which the vehicle may be landed [m/s]
            (``LNDMC_Z_VEL_MAX``).
        xy_vel_max_m_s: horizontal speed below which the vehicle may be landed [m/s] (PX4's
            ``LNDMC_XY_VEL_MAX`` default).
        trigger_time_s: total time the evidence must hold, split evenly over the three stages [s]
            (PX4's ``LNDMC_TRIG_TIME`` default).
        low_thrust_fraction: ground contact needs a thrust below this fraction of hover thrust.
        min_thrust_fraction: "maybe landed" needs a thrust below this fraction of hover thrust.
        takeoff_thrust_fraction: a takeoff needs at least this fraction of hover thrust.
        takeoff_climb_m_s: ... and a climb faster than this [m/s].
        takeoff_alt_m: or a height above ground above this [m] (when the caller knows it).
    """

    z_vel_max_m_s: float = 0.25
    xy_vel_max_m_s: float = 1.5
    trigger_time_s: float = 1.0
    low_thrust_fraction: float = 0.9
    min_thrust_fraction: float = 0.85
    takeoff_thrust_fraction: float = 0.9
    takeoff_climb_m_s: float = 0.3
    takeoff_alt_m: float = 0.5

    def __post_init__(self) -> None:
        for name in self.__slots__:
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be finite and > 0, got {value!r}")
        if self.min_thrust_fraction > self.low_thrust_fraction:
            raise ValueError("min_thrust_fraction must not exceed low_thrust_fraction")

    @classmethod
    def from_params(cls, params: ParamStore) -> LandDetectorConfig:
        """Defaults with ``LNDMC_Z_VEL_MAX`` from the parameter table."""
        return cls(z_vel_max_m_s=params.get("LNDMC_Z_VEL_MAX"))


class LandDetector:
    """Staged ground-contact → maybe-landed → landed detector (see the module docstring).

    Starts landed (a vehicle is armed on the ground). Feed it every position-loop tick.
    """

    __slots__ = ("_cfg", "_gc_since", "_landed", "_landed_since", "_last_us", "_maybe_since", "_stage_us")

    def __init__(self, config: LandDetectorConfig | ParamStore | None = None) -> None:
        if config is None:
            config = LandDetectorConfig()
        elif isinstance(config, ParamStore):
            config = LandDetectorConfig.from_params(config)
        self._cfg = config
        self._stage_us = config.trigger_time_s * 1e6 / 3.0
        self._landed = True
        self._gc_since: int | None = None
        self._maybe_since: int | None = None
        self._landed_since: int | None = None
        self._last_us: int | None = None

    @property
    def config(self) -> LandDetectorConfig:
        """The thresholds in use."""
        return self._cfg

    @property
    def landed(self) -> bool:
        """The last verdict: on the ground."""
        return self._landed

    @property
    def state(self) -> LandState:
        """The last verdict as ``ON_GROUND`` / ``IN_AIR``."""
        return LandState.ON_GROUND if self._landed else LandState.IN_AIR

    @property
    def ground_contact(self) -> bool:
        """Stage 1 holds (only meaningful in the air)."""
        return self._stage_done(self._gc_since)

    @property
    def maybe_landed(self) -> bool:
        """Stage 2 holds (only meaningful in the air)."""
        return self._stage_done(self._maybe_since)

    def _stage_done(self, since: int | None) -> bool:
        return since is not None and self._last_us is not None and self._last_us - since >= self._stage_us

    def reset(self, now_us: int | None = None, *, landed: bool = True) -> None:
        """Forget the evidence and start ``landed`` (default) or in the air, at ``now_us`` [µs]."""
        self._landed = landed
        self._gc_since = self._maybe_since = self._landed_since = None
        self._last_us = now_us

    def update(
        self,
        now_us: int,
        vel_enu_m_s: Vec3,
        thrust_fraction_of_hover: float,
        armed: bool = True,
        *,
        alt_agl_m: float | None = None,
    ) -> LandState:
        """One detection step.

        Args:
            now_us: time [µs], non-decreasing.
            vel_enu_m_s: velocity estimate [m/s, ENU].
            thrust_fraction_of_hover: commanded collective thrust (or specific thrust) divided by
                its hover value (1.0 in hover).
            armed: disarmed means on the ground (and resets the evidence).
            alt_agl_m: height above ground [m], if known (distance sensor, or above home).

        Returns:
            ``LandState.ON_GROUND`` or ``LandState.IN_AIR`` (truthy exactly when on the ground).

        Raises:
            ValueError: a non-finite input or time going backwards (nothing is updated).
        """
        vx, vy, vz = vel_enu_m_s
        total = vx + vy + vz + thrust_fraction_of_hover + (0.0 if alt_agl_m is None else alt_agl_m)
        if total - total != 0.0:
            raise ValueError("LandDetector.update: non-finite input")
        if self._last_us is not None and now_us < self._last_us:
            raise ValueError(f"LandDetector.update: time went backwards ({now_us} < {self._last_us} µs)")
        self._last_us = now_us
        cfg = self._cfg
        if not armed:
            self.reset(now_us)
            return LandState.ON_GROUND

        if self._landed:
            climbing = vz > cfg.takeoff_climb_m_s and thrust_fraction_of_hover >= cfg.takeoff_thrust_fraction
            high = alt_agl_m is not None and alt_agl_m > cfg.takeoff_alt_m
            if climbing or high:
                self.reset(now_us, landed=False)
                return LandState.IN_AIR
            return LandState.ON_GROUND

        still = abs(vz) < cfg.z_vel_max_m_s and math.hypot(vx, vy) < cfg.xy_vel_max_m_s
        if alt_agl_m is not None and alt_agl_m > cfg.takeoff_alt_m:
            still = False  # clearly above the ground: whatever the thrust says, not landed
        stage = self._stage_us
        # stage 1: ground contact
        if still and thrust_fraction_of_hover < cfg.low_thrust_fraction:
            if self._gc_since is None:
                self._gc_since = now_us
        else:
            self._gc_since = None
        ground_contact = self._gc_since is not None and now_us - self._gc_since >= stage
        # stage 2: maybe landed
        if ground_contact and thrust_fraction_of_hover < cfg.min_thrust_fraction:
            if self._maybe_since is None:
                self._maybe_since = now_us
        else:
            self._maybe_since = None
        maybe = self._maybe_since is not None and now_us - self._maybe_since >= stage
        # stage 3: landed
        if maybe:
            if self._landed_since is None:
                self._landed_since = now_us
        else:
            self._landed_since = None
        if self._landed_since is not None and now_us - self._landed_since >= stage:
            self._landed = True
            self._gc_since = self._maybe_since = self._landed_since = None
            return LandState.ON_GROUND
        return LandState.IN_AIR
