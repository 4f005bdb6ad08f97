"""GIS formats: GeoJSON and KML parse back in lon,lat order; the GeoTIFF's georeference."""

from __future__ import annotations

import json
import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from services.ground_station.geo_out import (
    KML_NS,
    contour_geojson,
    contour_kml,
    geotiff_transform,
    lines_lonlat,
    write_geotiff,
)
from shared.geo import Datum
from shared.mapping.rate_map import RateMap
from tests.services.ground_station.synthetic import DATUM

PROPS = {"level_cps": 500.0, "roi": "gross", "mission_id": "m1", "n_measurements": 12}


def _circle(radius_m: float = 20.0) -> list[np.ndarray]:
    a = np.linspace(0, 2 * math.pi, 73)
    return [np.column_stack([25 + radius_m * np.cos(a), 25 + radius_m * np.sin(a)])]


def test_geojson_is_lon_lat_and_maps_back_to_enu() -> None:
    datum = Datum(*DATUM)
    lines = _circle()
    doc = json.loads(json.dumps(contour_geojson(lines_lonlat(datum, lines), PROPS)))
    assert doc["type"] == "FeatureCollection"
    (feature,) = doc["features"]
    assert feature["geometry"]["type"] == "MultiLineString"
    assert feature["properties"] == PROPS
    coords = np.array(feature["geometry"]["coordinates"][0])
    lon, lat = coords[:, 0], coords[:, 1]
    assert np.all((lon > -116) & (lon < -114)) and np.all((lat > 35) & (lat < 37))  # not swapped
    enu = datum.to_enu(lat, lon, np.full(len(lat), DATUM[2]))
    assert np.abs(enu[:, :2] - lines[0]).max() < 0.01  # 8 decimals: mm, plus the plane's sag
    empty = contour_geojson([], PROPS)
    assert empty["features"][0]["geometry"]["coordinates"] == []


def test_kml_parses_with_lon_lat_alt() -> None:
    datum = Datum(*DATUM)
    lines = [*_circle(20.0), *_circle(5.0)]
    root = ET.fromstring(contour_kml(lines_lonlat(datum, lines), PROPS, "test contour"))
    ns = {"k": KML_NS}
    assert root.tag == f"{{{KML_NS}}}kml"
    strings = root.findall(".//k:Placemark/k:MultiGeometry/k:LineString/k:coordinates", ns)
    assert len(strings) == 2
    triples = [tuple(map(float, t.split(","))) for t in strings[0].text.split()]
    assert len(triples) == 73
    lon, lat, alt = np.array(triples).T
    assert np.all((lon > -116) & (lon < -114)) and np.all((lat > 35) & (lat < 37))
    assert np.allclose(alt, DATUM[2], atol=0.1)
    data = {d.get("name"): d.find("k:value", ns).text for d in root.iter(f"{{{KML_NS}}}Data")}
    assert data["mission_id"] == "m1" and data["level_cps"] == "500.0"


def _ramp_map(cell_m: float = 0.5, n: int = 400) -> RateMap:
    x = -50 + cell_m * np.arange(n)
    y = 10 + cell_m * np.arange(n // 2)
    rate = np.add.outer(y, x) + 100.0  # row k is north y[k]
    rate[0, 0] = np.nan
    return RateMap(x, y, rate, cell_m, "gross", 10)


def test_geotiff_affine_is_a_small_area_approximation_to_cm() -> None:
    (a, b, _, d, e, _), err = geotiff_transform(Datum(*DATUM), _ramp_map())
    assert b == d == 0.0 and a > 0 and e < 0
    assert err < 0.005  # over 200 m × 100 m


def test_geotiff_round_trip(tmp_path: Path) -> None:
    pytest.importorskip("rasterio")
    import rasterio

    path = tmp_path / "map.tif"
    datum = Datum(*DATUM)
    m = _ramp_map()
    err = write_geotiff(path, datum, m, {"roi": "gross"})
    with rasterio.open(path) as src:
        assert src.crs.to_epsg() == 4326
        band = src.read(1)
        assert band.shape == m.rate_cps.shape
        np.testing.assert_allclose(band[-1, 1:], m.rate_cps[0, 1:], rtol=1e-6)  # flipped north-up
        assert np.isnan(band[-1, 0])
        assert src.tags()["roi"] == "gross" and float(
            src.tags()["affine_error_m"]
        ) == pytest.approx(err, abs=1e-4)
        lon, lat = src.xy(0, 5)  # centre of the north-west row, column 5
        enu = datum.to_enu(lat, lon, DATUM[2])
        assert abs(enu[0] - m.east_m[5]) < 0.02 and abs(enu[1] - m.north_m[-1]) < 0.02
