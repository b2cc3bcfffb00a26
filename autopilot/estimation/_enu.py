"""Geodetic → local ENU about a fixed origin, in scalar arithmetic.

The same two steps as ``pymap3d.geodetic2enu`` (WGS-84 geodetic → ECEF with pymap3d's formulation and
ellipsoid, then the ECEF difference rotated into the origin's tangent frame), with the origin's ECEF
position and its sines and cosines computed once instead of for every fix, and plain floats instead
of pymap3d's array-friendly calls. The unit tests hold it to ``pymap3d.geodetic2enu``
(sub-micrometre over tens of kilometres).
"""

from __future__ import annotations

import math

import pymap3d

from autopilot.rotation import Vec3

_WGS84 = pymap3d.Ellipsoid.from_name("wgs84")
_A_M = float(_WGS84.semimajor_axis)
_B_M = float(_WGS84.semiminor_axis)
_B2_A2 = (_B_M / _A_M) ** 2


def _ecef(lat_rad: float, lon_rad: float, alt_m: float) -> Vec3:
    """WGS-84 geodetic → ECEF [m], written as ``pymap3d.geodetic2ecef`` writes it."""
    cos_lat, sin_lat = math.cos(lat_rad), math.sin(lat_rad)
    n = _A_M * _A_M / math.hypot(_A_M * cos_lat, _B_M * sin_lat)  # prime-vertical radius of curvature
    return (
        (n + alt_m) * cos_lat * math.cos(lon_rad),
        (n + alt_m) * cos_lat * math.sin(lon_rad),
        (n * _B2_A2 + alt_m) * sin_lat,
    )


class LocalEnu:
    """The ENU tangent frame at a geodetic origin (WGS-84; altitudes as given, AMSL here).

    Args:
        lat_deg: origin latitude [deg].
        lon_deg: origin longitude [deg].
        alt_m: origin altitude [m].
    """

    __slots__ = ("_cl", "_cp", "_sl", "_sp", "_x0", "_y0", "_z0")

    def __init__(self, lat_deg: float, lon_deg: float, alt_m: float) -> None:
        phi, lam = math.radians(lat_deg), math.radians(lon_deg)
        self._x0, self._y0, self._z0 = _ecef(phi, lam, alt_m)
        self._sp, self._cp = math.sin(phi), math.cos(phi)
        self._sl, self._cl = math.sin(lam), math.cos(lam)

    def enu(self, lat_deg: float, lon_deg: float, alt_m: float) -> Vec3:
        """ENU coordinates [m] of a geodetic point (lat, lon [deg], alt [m]) relative to the origin."""
        x, y, z = _ecef(math.radians(lat_deg), math.radians(lon_deg), alt_m)
        u, v, w = x - self._x0, y - self._y0, z - self._z0
        sp, cp, sl, cl = self._sp, self._cp, self._sl, self._cl
        t = cl * u + sl * v
        return (-sl * u + cl * v, -sp * t + cp * w, cp * t + sp * w)
