"""Local ENU ↔ WGS-84 geodetic around an origin: the one place for both directions, on pymap3d.

Everything that turns a latitude/longitude/altitude into a local position or back goes through a
:class:`LocalFrame`: the plant's GNSS and ground truth, the estimator's GPS fusion, the ground-truth
mode, the MAVLink global positions, the telemetry and the flight log. pymap3d is the reference; the
per-sample directions run at 250 Hz, and pymap3d's array-friendly calls cost more than the rest of a
step there, so they are written out in scalar arithmetic with the origin's part computed once, and
the unit tests hold them to pymap3d (``tests/unit/test_geodesy.py``):

* the origin's ECEF position in pymap3d's formulation of ``geodetic2ecef`` (the same bits as
  pymap3d's at PX4's default home);
* :meth:`LocalFrame.geodetic_to_enu`: geodetic → ECEF as pymap3d writes it, then the ECEF difference
  rotated into the origin's tangent frame (``pymap3d.geodetic2enu``, sub-micrometre);
* :meth:`LocalFrame.enu_to_geodetic`: the tangent-frame rotation back to ECEF, then ECEF → geodetic by
  the classic fixed-point iteration on latitude with the ellipsoid of ``pymap3d.Ellipsoid("wgs84")``,
  far below a millimetre in a few steps near the surface (``pymap3d.enu2geodetic``: 1e-9 deg, 0.1 mm);
* :meth:`LocalFrame.geodetic_to_enu_array`: many points at once, pymap3d itself (the flight log).
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt
import pymap3d

from autopilot.rotation import Vec3

_WGS84 = pymap3d.Ellipsoid.from_name("wgs84")
_A_M = float(_WGS84.semimajor_axis)
_B_M = float(_WGS84.semiminor_axis)
_B2_A2 = (_B_M / _A_M) ** 2
_E2 = float(_WGS84.eccentricity) ** 2
_LAT_TOL_RAD = 1e-13  # 0.6 µm on the ground
_MAX_ITERATIONS = 10
_POLE_COS = 1e-3  # |cos φ| below this (within 0.06° of a pole): the height formula without p / cos φ


def _ecef(lat_rad: float, lon_rad: float, alt_m: float) -> Vec3:
    """WGS-84 geodetic → ECEF [m], written as ``pymap3d.geodetic2ecef`` writes it."""
    cos_lat, sin_lat = math.cos(lat_rad), math.sin(lat_rad)
    n = _A_M * _A_M / math.hypot(_A_M * cos_lat, _B_M * sin_lat)  # prime-vertical radius of curvature
    return (
        (n + alt_m) * cos_lat * math.cos(lon_rad),
        (n + alt_m) * cos_lat * math.sin(lon_rad),
        (n * _B2_A2 + alt_m) * sin_lat,
    )


class LocalFrame:
    """The ENU tangent frame at a geodetic origin.

    Args:
        lat_deg: origin latitude [deg, WGS-84].
        lon_deg: origin longitude [deg].
        alt_m: origin altitude [m] (treated as ellipsoidal by pymap3d; AMSL here, see sensors).
    """

    __slots__ = ("_cl", "_cp", "_ecef0", "_sl", "_sp", "alt_m", "lat_deg", "lon_deg")

    def __init__(self, lat_deg: float, lon_deg: float, alt_m: float) -> None:
        if not (-90.0 <= lat_deg <= 90.0 and -180.0 <= lon_deg <= 180.0 and math.isfinite(alt_m)):
            raise ValueError(f"bad origin {lat_deg}, {lon_deg}, {alt_m}")
        self.lat_deg, self.lon_deg, self.alt_m = lat_deg, lon_deg, alt_m
        phi, lam = math.radians(lat_deg), math.radians(lon_deg)
        self._ecef0 = _ecef(phi, lam, alt_m)
        self._sp, self._cp, self._sl, self._cl = math.sin(phi), math.cos(phi), math.sin(lam), math.cos(lam)

    def geodetic_to_enu(self, lat_deg: float, lon_deg: float, alt_m: float) -> Vec3:
        """ENU coordinates [m] of a geodetic point (lat, lon [deg], alt [m])."""
        x, y, z = _ecef(math.radians(lat_deg), math.radians(lon_deg), alt_m)
        x0, y0, z0 = self._ecef0
        u, v, w = x - x0, y - y0, z - z0
        sp, cp, sl, cl = self._sp, self._cp, self._sl, self._cl
        t = cl * u + sl * v
        return (-sl * u + cl * v, -sp * t + cp * w, cp * t + sp * w)

    def geodetic_to_enu_array(
        self, lat_deg: npt.ArrayLike, lon_deg: npt.ArrayLike, alt_m: npt.ArrayLike
    ) -> npt.NDArray[np.float64]:
        """ENU coordinates [m] of many geodetic points at once, as an (N, 3) array (pymap3d, exact)."""
        e, n, u = pymap3d.geodetic2enu(lat_deg, lon_deg, alt_m, self.lat_deg, self.lon_deg, self.alt_m)
        return np.column_stack([e, n, u])

    def enu_to_geodetic(self, e_m: float, n_m: float, u_m: float) -> Vec3:
        """Geodetic (lat [deg], lon [deg], alt [m]) of an ENU point [m]."""
        sp, cp, sl, cl = self._sp, self._cp, self._sl, self._cl
        # ENU → ECEF: the columns of the tangent-frame rotation are east, north and up in ECEF
        t = cp * u_m - sp * n_m
        x = self._ecef0[0] - sl * e_m + cl * t
        y = self._ecef0[1] + cl * e_m + sl * t
        z = self._ecef0[2] + cp * n_m + sp * u_m
        # ECEF → geodetic: fixed point of  tan φ = z / (p (1 − e² N/(N + h)))
        p = math.hypot(x, y)
        lat = math.atan2(z, p * (1.0 - _E2))
        h = 0.0
        for _ in range(_MAX_ITERATIONS):
            s = math.sin(lat)
            big_n = _A_M / math.sqrt(1.0 - _E2 * s * s)
            h = _height(p, z, lat, s, big_n)
            new = math.atan2(z, p * (1.0 - _E2 * big_n / (big_n + h)))
            done = abs(new - lat) < _LAT_TOL_RAD
            lat = new
            if done:
                break
        s = math.sin(lat)
        big_n = _A_M / math.sqrt(1.0 - _E2 * s * s)
        h = _height(p, z, lat, s, big_n)
        return (math.degrees(lat), math.degrees(math.atan2(y, x)), h)


def _height(p: float, z: float, lat: float, sin_lat: float, big_n: float) -> float:
    """Ellipsoidal height of the ECEF point (p = √(x² + y²), z) at geodetic latitude ``lat`` [rad].

    ``p / cos φ − N`` everywhere but within :data:`_POLE_COS` of a pole, where it divides 0 by 0; there
    ``p cos φ + z sin φ − N (1 − e² sin² φ)``, the same height without the division.
    """
    c = math.cos(lat)
    if abs(c) > _POLE_COS:
        return p / c - big_n
    return p * c + z * sin_lat - big_n * (1.0 - _E2 * sin_lat * sin_lat)
