"""WGS-84 conversions against closed-form known values."""

from __future__ import annotations

import numpy as np
import pytest

from shared.geo import (
    WGS84_A_M,
    WGS84_B_M,
    WGS84_E2,
    Datum,
    ecef_to_geodetic,
    geodetic_to_ecef,
)


def test_known_ecef_points() -> None:
    np.testing.assert_allclose(geodetic_to_ecef(0, 0, 0), [WGS84_A_M, 0, 0], atol=1e-9)
    np.testing.assert_allclose(geodetic_to_ecef(0, 90, 10), [0, WGS84_A_M + 10, 0], atol=1e-9)
    np.testing.assert_allclose(geodetic_to_ecef(90, 0, 0), [0, 0, WGS84_B_M], atol=1e-9)
    np.testing.assert_allclose(geodetic_to_ecef(-90, 0, 5), [0, 0, -WGS84_B_M - 5], atol=1e-9)


def test_inverse_at_poles_and_equator() -> None:
    lat, lon, h = ecef_to_geodetic([[0, 0, WGS84_B_M + 10], [WGS84_A_M, 0, 0]])
    np.testing.assert_allclose(lat, [90, 0], atol=1e-12)
    assert lon[1] == 0.0
    np.testing.assert_allclose(h, [10, 0], atol=1e-6)


def test_round_trip_below_a_millimetre_worldwide() -> None:
    rng = np.random.default_rng(7)
    lat = rng.uniform(-89.9, 89.9, 10_000)
    lon = rng.uniform(-180, 180, 10_000)
    h = rng.uniform(-500, 20_000, 10_000)
    lat2, lon2, h2 = ecef_to_geodetic(geodetic_to_ecef(lat, lon, h))
    back = geodetic_to_ecef(lat2, lon2, h2)
    err = np.linalg.norm(back - geodetic_to_ecef(lat, lon, h), axis=-1)
    assert err.max() < 1e-3
    assert np.abs(h2 - h).max() < 1e-3


def test_hundred_metres_east_at_45_degrees() -> None:
    """100 m along the east axis stays in the parallel's plane: Δlon = atan2(100, (N+h)cosφ)."""
    d = Datum(45.0, 7.0, 300.0)
    lat, lon, h = d.from_enu([100.0, 0.0, 0.0])
    n = WGS84_A_M / np.sqrt(1 - WGS84_E2 * np.sin(np.radians(45.0)) ** 2)
    dlon = np.degrees(np.arctan2(100.0, (n + 300.0) * np.cos(np.radians(45.0))))
    assert lon - 7.0 == pytest.approx(dlon, abs=1e-12)
    assert dlon == pytest.approx(0.0012682, abs=1e-7)
    # the tangent plane rises above the ellipsoid by ≈ d²/(2R): 0.78 mm at 100 m
    assert h - 300.0 == pytest.approx(100.0**2 / (2 * 6.38e6), rel=0.01)
    np.testing.assert_allclose(d.to_enu(lat, lon, h), [100.0, 0.0, 0.0], atol=1e-6)


def test_enu_round_trip_vectorized() -> None:
    d = Datum(-33.9, 151.2, 40.0)
    rng = np.random.default_rng(3)
    enu = rng.uniform(-2000, 2000, (500, 3))
    lat, lon, h = d.from_enu(enu)
    assert lat.shape == (500,)
    np.testing.assert_allclose(d.to_enu(lat, lon, h), enu, atol=1e-3)
    np.testing.assert_allclose(d.to_enu(d.lat_deg, d.lon_deg, d.alt_m), [0, 0, 0], atol=1e-9)


def test_north_and_up_axes() -> None:
    d = Datum(45.0, 7.0, 0.0)
    lat, lon, _ = d.from_enu([0.0, 1000.0, 0.0])
    assert lat > 45.0 and lon == pytest.approx(7.0, abs=1e-12)
    lat, lon, h = d.from_enu([0.0, 0.0, 50.0])
    assert (lat, lon) == (pytest.approx(45.0, abs=1e-12), pytest.approx(7.0, abs=1e-12))
    assert h == pytest.approx(50.0, abs=1e-6)


def test_bad_datum_is_rejected() -> None:
    with pytest.raises(ValueError, match="datum"):
        Datum(91.0, 0.0, 0.0)


def test_float_conversions_agree_with_the_array_ones() -> None:
    """`*_xyz` are the same formulas for one point: equal to rounding (≪ 1 µm)."""
    from shared.geo import ecef_to_geodetic_xyz, geodetic_to_ecef_xyz

    rng = np.random.default_rng(11)
    datum = Datum(47.3977, 8.5456, 488.0)
    points = np.column_stack(
        [rng.uniform(-89.0, 89.0, 300), rng.uniform(-180, 180, 300), rng.uniform(-500, 9000, 300)]
    )
    for lat, lon, h in points.tolist():
        xyz = geodetic_to_ecef_xyz(lat, lon, h)
        np.testing.assert_allclose(xyz, geodetic_to_ecef(lat, lon, h), rtol=0, atol=1e-8)
        back = ecef_to_geodetic_xyz(*xyz)
        expected = ecef_to_geodetic(np.array(xyz))
        np.testing.assert_allclose(back[:2], [float(v) for v in expected[:2]], atol=1e-12)
        assert back[2] == pytest.approx(float(expected[2]), abs=1e-8)
    for e, n, u in rng.uniform(-3000, 3000, (300, 3)):
        lat, lon, h = datum.from_enu_xyz(e, n, u)
        ref = datum.from_enu([e, n, u])
        assert (lat, lon) == pytest.approx((float(ref[0]), float(ref[1])), abs=1e-12)
        assert h == pytest.approx(float(ref[2]), abs=1e-8)
        np.testing.assert_allclose(datum.to_enu_xyz(lat, lon, h), [e, n, u], atol=1e-8)
        np.testing.assert_allclose(
            datum.to_enu_xyz(lat, lon, h), datum.to_enu(lat, lon, h), rtol=0, atol=1e-9
        )


def test_rigid_enu_map_is_the_geodetic_round_trip() -> None:
    """Between datums 2 km apart the map is exact, where a plain translation is off by ~0.3 m."""
    from shared.geo import RigidEnuMap

    a = Datum(47.3977, 8.5456, 488.0)
    lat, lon, h = (float(v) for v in a.from_enu([1500.0, -1300.0, 40.0]))
    b = Datum(lat, lon, h)
    to_b = RigidEnuMap(a, b)
    rng = np.random.default_rng(3)
    for p in rng.uniform(-2000, 2000, (200, 3)):
        expected = b.ecef_to_enu(a.enu_to_ecef(p))
        np.testing.assert_allclose(to_b.apply(*p), expected, rtol=0, atol=1e-8)
        # through geodetic coordinates (Heikkinen is exact to ~1 µm)
        np.testing.assert_allclose(to_b.apply(*p), b.to_enu(*a.from_enu(p)), rtol=0, atol=1e-5)
        v = rng.normal(size=3)
        moved = b.ecef_to_enu(a.enu_to_ecef(p + v)) - expected
        np.testing.assert_allclose(to_b.rotate(*v), moved, rtol=0, atol=1e-8)
    translated = np.subtract([0.0, 0.0, 0.0], [1500.0, -1300.0, 40.0])
    p = np.array([0.0, 0.0, 0.0])
    exact = b.to_enu(*a.from_enu(p))
    assert np.linalg.norm(exact - translated) > 0.1  # the planes are tilted: not a translation
    back = RigidEnuMap(b, a)
    np.testing.assert_allclose(back.apply(*to_b.apply(10.0, 20.0, 30.0)), (10, 20, 30), atol=1e-9)
