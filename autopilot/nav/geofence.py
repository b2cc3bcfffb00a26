"""The geofence: the fence plan of the mission protocol and PX4's distance limits, checked in ENU.

What counts as a breach (PX4 ``navigator/geofence``):

* outside every inclusion zone, when there is at least one (a point inside any inclusion polygon or
  circle is inside the fence), or inside any exclusion polygon or circle;
* farther than ``GF_MAX_HOR_DIST`` from home horizontally, or higher than ``GF_MAX_VER_DIST`` above
  home (0 disables either, PX4's default).

A polygon is a run of consecutive vertex items of one kind whose ``param1`` gives its vertex count
(the MAVLink fence protocol); a circle's radius is its ``param1``. A circle of radius 0 is the
placeholder MAVSDK's geofence example uploads: ignored, as PX4 ignores it. The zones are converted to
the local frame once, when the fence plan changes (:meth:`Geofence.load`); each check is then a few
point-in-polygon tests of the current position.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from autopilot.messages import VehicleState
from autopilot.nav.mission import MissionStore
from autopilot.nav.mission_model import Command, MissionItem, MissionType
from autopilot.rotation import Vec3

ToLocal = Callable[[float, float, float], Vec3 | None]
"""Geodetic (lat, lon [deg], alt [m AMSL]) → local ENU [m], None until the origin is known."""


@dataclass(frozen=True, slots=True)
class Zone:
    """One fence zone in the local frame.

    Attributes:
        inclusion: the vehicle must be inside (else: must stay outside).
        vertices_en_m: polygon vertices (east, north) [m]; empty for a circle.
        center_en_m: circle centre (east, north) [m] (unused for a polygon).
        radius_m: circle radius [m] (0 for a polygon).
    """

    inclusion: bool
    vertices_en_m: tuple[tuple[float, float], ...] = ()
    center_en_m: tuple[float, float] = (0.0, 0.0)
    radius_m: float = 0.0

    def contains(self, east_m: float, north_m: float) -> bool:
        """Whether the point (east, north) [m] is inside the zone (even-odd rule for polygons)."""
        if not self.vertices_en_m:
            return math.hypot(east_m - self.center_en_m[0], north_m - self.center_en_m[1]) <= self.radius_m
        inside = False
        v = self.vertices_en_m
        j = len(v) - 1
        for i in range(len(v)):
            (xi, yi), (xj, yj) = v[i], v[j]
            if (yi > north_m) != (yj > north_m) and east_m < (xj - xi) * (north_m - yi) / (yj - yi) + xi:
                inside = not inside
            j = i
        return inside


def zones_of(items: Sequence[MissionItem], to_local: ToLocal) -> tuple[Zone, ...] | None:
    """The zones of a fence plan in the local frame; None while the origin is unknown."""
    zones: list[Zone] = []
    k = 0
    while k < len(items):
        item = items[k]
        cmd = item.command
        if cmd in (Command.NAV_FENCE_CIRCLE_INCLUSION, Command.NAV_FENCE_CIRCLE_EXCLUSION):
            k += 1
            if item.param1 <= 0.0:
                continue  # the radius-0 placeholder
            c = to_local(item.latitude_deg, item.longitude_deg, 0.0)
            if c is None:
                return None
            inclusion = cmd == Command.NAV_FENCE_CIRCLE_INCLUSION
            zones.append(Zone(inclusion, center_en_m=(c[0], c[1]), radius_m=float(item.param1)))
        elif cmd in (Command.NAV_FENCE_POLYGON_VERTEX_INCLUSION, Command.NAV_FENCE_POLYGON_VERTEX_EXCLUSION):
            n = max(1, int(item.param1))
            run = items[k : k + n]
            k += n
            vertices: list[tuple[float, float]] = []
            for v in run:
                p = to_local(v.latitude_deg, v.longitude_deg, 0.0)
                if p is None:
                    return None
                vertices.append((p[0], p[1]))
            if len(vertices) >= 3:
                zones.append(Zone(cmd == Command.NAV_FENCE_POLYGON_VERTEX_INCLUSION, tuple(vertices)))
        else:
            k += 1  # the return point, or anything else: not a zone
    return tuple(zones)


def braking_distance_m(speed_m_s: float, acc_m_s2: float, jerk_m_s3: float) -> float:
    """Distance to stop from ``speed_m_s`` with deceleration ``acc_m_s2`` reached at ``jerk_m_s3``:
    v²/2a, plus v·a/2j for the ramp of the deceleration (the smoother's profile)."""
    v = abs(speed_m_s)
    return v * v / (2.0 * acc_m_s2) + v * acc_m_s2 / (2.0 * jerk_m_s3)


def stopping_point(state: VehicleState, acc_hor_m_s2: float, acc_ver_m_s2: float, jerk_m_s3: float) -> Vec3:
    """Where the vehicle would stop if it braked now [m, ENU] (PX4's ``GF_PREDICT``)."""
    (x, y, z), (vx, vy, vz) = state.pos_enu_m, state.vel_enu_m_s
    speed = math.hypot(vx, vy)
    k = braking_distance_m(speed, acc_hor_m_s2, jerk_m_s3) / speed if speed > 1e-6 else 0.0
    up = braking_distance_m(vz, acc_ver_m_s2, jerk_m_s3) if vz > 0.0 else 0.0
    return (x + vx * k, y + vy * k, z + up)


class Geofence:
    """The fence zones and the distance limits of one vehicle."""

    def __init__(self) -> None:
        self.zones: tuple[Zone, ...] = ()
        self._loaded: tuple[int, bool] | None = None  # (plan generation, origin known) loaded

    def load(self, store: MissionStore, to_local: ToLocal) -> None:
        """Take the fence plan of ``store`` (a no-op when that plan is loaded already)."""
        generation = store.generation(MissionType.FENCE)
        key = (generation, True)
        if self._loaded == key:
            return
        zones = zones_of(store.items(MissionType.FENCE), to_local)
        self.zones = zones or ()
        self._loaded = key if zones is not None else (generation, False)

    def breach(
        self, pos_enu_m: Vec3, home_enu_m: Vec3 | None, max_hor_m: float, max_ver_m: float
    ) -> str | None:
        """Why ``pos_enu_m`` [m, ENU] is outside the fence, or None when it is inside.

        Args:
            pos_enu_m: the vehicle's position [m, ENU].
            home_enu_m: home [m, ENU] (None: the distance limits do not apply yet).
            max_hor_m: ``GF_MAX_HOR_DIST`` [m] (0: off).
            max_ver_m: ``GF_MAX_VER_DIST`` [m] (0: off).
        """
        e, n, u = pos_enu_m
        if home_enu_m is not None:
            if max_hor_m > 0.0 and math.hypot(e - home_enu_m[0], n - home_enu_m[1]) > max_hor_m:
                return f"more than {max_hor_m:g} m from home"
            if max_ver_m > 0.0 and u - home_enu_m[2] > max_ver_m:
                return f"more than {max_ver_m:g} m above home"
        inclusions = [z for z in self.zones if z.inclusion]
        if inclusions and not any(z.contains(e, n) for z in inclusions):
            return "outside the fence"
        if any(z.contains(e, n) for z in self.zones if not z.inclusion):
            return "inside an exclusion zone"
        return None
