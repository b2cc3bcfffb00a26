"""Local ENU ↔ WGS-84 geodetic around an origin, on top of pymap3d.

``pymap3d.geodetic2enu`` is exact and takes ~20 µs; its inverse ``enu2geodetic`` goes through
``ecef2geodetic`` and takes ~270 µs, too slow for a 250 Hz ground-truth stream. :class:`LocalFrame`
inverts ``geodetic2enu`` by Newton iteration instead: the Jacobian of the map at the origin (measured
with pymap3d itself by finite differences, no hand-written ellipsoid formulas) gives a first guess
whose error is of order d²/R (~2 mm at 100 m), and each correction through pymap3d's exact forward
map shrinks the error by another factor ~d/R. Iteration stops below ``tolerance_m``.
"""

from __future__ import annotations

import math

import pymap3d

from autopilot.rotation import Vec3


class LocalFrame:
    """The ENU tangent frame at a geodetic origin.

    Args:
        lat_deg: origin latitude [deg, WGS-84].
        lon_deg: origin longitude [deg].
        alt_m: origin altitude [m] (treated as ellipsoidal by pymap3d; AMSL here, see sensors).
        tolerance_m: residual at which :meth:`enu_to_geodetic` stops iterating [m]; the default 0.1 mm is
            ten times finer than the altitude resolution of HIL messages (1 mm) and 100 times finer than
            their latitude resolution (1e-7 deg ≈ 11 mm).
    """

    __slots__ = ("_de_dlon", "_dn_dlat", "alt_m", "lat_deg", "lon_deg", "tolerance_m")

    def __init__(self, lat_deg: float, lon_deg: float, alt_m: float, *, tolerance_m: float = 1e-4) -> None:
        if not (-90.0 < lat_deg < 90.0 and -180.0 <= lon_deg <= 180.0 and math.isfinite(alt_m)):
            raise ValueError(f"bad origin {lat_deg}, {lon_deg}, {alt_m}")
        self.lat_deg, self.lon_deg, self.alt_m = lat_deg, lon_deg, alt_m
        self.tolerance_m = tolerance_m
        step = 1e-6
        self._dn_dlat = self.geodetic_to_enu(lat_deg + step, lon_deg, alt_m)[1] / step
        self._de_dlon = self.geodetic_to_enu(lat_deg, lon_deg + step, alt_m)[0] / step

    def geodetic_to_enu(self, lat_deg: float, lon_deg: float, alt_m: float) -> Vec3:
        """ENU coordinates [m] of a geodetic point (pymap3d, exact)."""
        e, n, u = pymap3d.geodetic2enu(lat_deg, lon_deg, alt_m, self.lat_deg, self.lon_deg, self.alt_m)
        return (float(e), float(n), float(u))

    def enu_to_geodetic(self, e_m: float, n_m: float, u_m: float) -> Vec3:
        """Geodetic (lat [deg], lon [deg], alt [m]) of an ENU point, by Newton iteration on pymap3d."""
        lat = self.lat_deg + n_m / self._dn_dlat
        lon = self.lon_deg + e_m / self._de_dlon
        alt = self.alt_m + u_m
        for _ in range(6):
            e, n, u = self.geodetic_to_enu(lat, lon, alt)
            re, rn, ru = e_m - e, n_m - n, u_m - u
            lat += rn / self._dn_dlat
            lon += re / self._de_dlon
            alt += ru
            if abs(re) + abs(rn) + abs(ru) < self.tolerance_m:
                break
        return (lat, lon, alt)
