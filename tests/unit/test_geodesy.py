"""LocalFrame: its scalar conversions agree with pymap3d (the reference) both ways."""

from __future__ import annotations

import numpy as np
import pymap3d
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from autopilot.geodesy import LocalFrame

ORIGINS = [(47.397742, 8.545594, 488.0), (-33.9, 151.2, 20.0), (64.1, -21.9, 0.0)]
coord = st.floats(min_value=-5000.0, max_value=5000.0)


@settings(max_examples=60, deadline=None, derandomize=True)
@given(st.sampled_from(ORIGINS), coord, coord, st.floats(min_value=-100.0, max_value=1000.0))
def test_enu_to_geodetic_matches_pymap3d(
    origin: tuple[float, float, float], e: float, n: float, u: float
) -> None:
    frame = LocalFrame(*origin)
    lat, lon, alt = frame.enu_to_geodetic(e, n, u)
    ref_lat, ref_lon, ref_alt = pymap3d.enu2geodetic(e, n, u, *origin)
    # 1e-9 deg is 0.1 mm; the iteration stops at a residual of 0.1 mm
    assert lat == pytest.approx(float(ref_lat), abs=1e-9)
    assert lon == pytest.approx(float(ref_lon), abs=1e-9)
    assert alt == pytest.approx(float(ref_alt), abs=1e-4)
    assert frame.geodetic_to_enu(lat, lon, alt) == pytest.approx((e, n, u), abs=1e-4)


def test_north_is_north_and_up_is_up() -> None:
    frame = LocalFrame(47.0, 8.0, 400.0)
    lat, lon, alt = frame.enu_to_geodetic(0.0, 100.0, 10.0)
    assert lat > 47.0
    assert lon == pytest.approx(8.0, abs=1e-12)
    assert alt == pytest.approx(410.0, abs=1e-3)


def test_bad_origin_is_refused() -> None:
    with pytest.raises(ValueError, match="bad origin"):
        LocalFrame(95.0, 0.0, 0.0)


@pytest.mark.parametrize("origin", [(90.0, 0.0, 0.0), (-90.0, 151.21, 2800.0), (89.9999, -70.0, 5.0)])
@pytest.mark.parametrize("enu", [(0.0, 0.0, 0.0), (8.0, 6.0, 3.0), (-300.0, 120.0, -2.0)])
def test_a_home_at_or_beside_a_pole_works(origin: tuple[float, float, float], enu: tuple[float, ...]) -> None:
    """At a pole ``p / cos φ`` is 0 / 0: the height comes from the formula without the division."""
    frame = LocalFrame(*origin)
    lat, lon, alt = frame.enu_to_geodetic(*enu)
    ref_lat, _, ref_alt = pymap3d.enu2geodetic(*enu, *origin)
    assert lat == pytest.approx(float(ref_lat), abs=1e-9)
    assert alt == pytest.approx(float(ref_alt), abs=1e-4)
    assert frame.geodetic_to_enu(lat, lon, alt) == pytest.approx(enu, abs=1e-4)


def test_geodetic_to_enu_matches_pymap3d() -> None:
    """The scalar geodetic → ENU (the estimator's GPS fusion, the ground-truth mode, every MAVLink
    global position) is pymap3d's ``geodetic2enu`` to far below a millimetre, across latitudes and up
    to ~40 km from the origin; the array form is pymap3d itself."""
    rng = np.random.default_rng(12)
    for _ in range(300):
        lat0, lon0, h0 = rng.uniform(-80.0, 80.0), rng.uniform(-180.0, 180.0), rng.uniform(-100.0, 3000.0)
        frame = LocalFrame(lat0, lon0, h0)
        lat, lon = lat0 + rng.uniform(-0.4, 0.4), lon0 + rng.uniform(-0.4, 0.4)
        h = h0 + rng.uniform(-500.0, 500.0)
        expected = [float(c) for c in pymap3d.geodetic2enu(lat, lon, h, lat0, lon0, h0)]
        assert frame.geodetic_to_enu(lat, lon, h) == pytest.approx(expected, abs=1e-6)
        assert frame.geodetic_to_enu_array([lat], [lon], [h])[0] == pytest.approx(expected, abs=1e-9)


def test_origin_ecef_is_pymap3d_s() -> None:
    """The origin's ECEF position is pymap3d's ``geodetic2ecef`` (to the bit at PX4's default home,
    where the flights of tools/check_flights.py are pinned; to the micrometre elsewhere)."""
    assert LocalFrame(47.397742, 8.545594, 488.0)._ecef0 == tuple(
        float(c) for c in pymap3d.geodetic2ecef(47.397742, 8.545594, 488.0)
    )
    rng = np.random.default_rng(5)
    for _ in range(200):
        lat, lon, h = rng.uniform(-90.0, 90.0), rng.uniform(-180.0, 180.0), rng.uniform(-100.0, 3000.0)
        reference = [float(c) for c in pymap3d.geodetic2ecef(lat, lon, h)]
        assert LocalFrame(lat, lon, h)._ecef0 == pytest.approx(reference, abs=1e-6)
