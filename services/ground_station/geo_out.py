"""GIS formats of the estimated map: contour as GeoJSON and KML, the rate map as GeoTIFF.

Local ENU metres become WGS-84 with the mission datum (`shared.geo.Datum.from_enu`, exact).
Contours are placed on the datum's tangent plane (up = 0): they are lines on the ground map,
the height the drones flew at is in the properties.

- GeoJSON (RFC 7946): a FeatureCollection of one Feature, a MultiLineString in [lon, lat]
  order (8 decimals, ~1 mm), properties level_cps, roi, mission_id, n_measurements. A contour
  that the map never crosses is an empty MultiLineString (RFC 7946 §3.1), so the properties
  still say what was looked for.
- KML 2.2 (OGC 07-147r2) with `xml.etree`: a Placemark with a MultiGeometry of LineStrings,
  coordinates "lon,lat,alt" (ellipsoidal height of the tangent plane), clampToGround.
- GeoTIFF (rasterio, optional extra `geo`): float32 rate in cps, NaN = not mapped, in
  EPSG:4326 with an affine pixel grid. The ENU grid is rectilinear in metres; over a survey
  area the map from east/north to lon/lat is affine to far below a cell (the meridians
  converge away from the datum's), so the transform is the affine through the grid's
  west/north edges and its mean cell size in degrees. Measured worst pixel-centre error at
  36° N: 1.4 mm for a 200 m × 100 m map, 5 cm for 1 km × 500 m (11 cm at 60° N).
  `affine_error_m` measures the worst pixel-centre error of that approximation; it is written
  into the file's tags.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import numpy as np

from shared.geo import Datum
from shared.mapping.rate_map import RateMap

KML_NS = "http://www.opengis.net/kml/2.2"
COORD_DECIMALS = 8


def lines_lonlat(datum: Datum, lines: list[np.ndarray]) -> list[np.ndarray]:
    """ENU polylines (k, 2) → (k, 3) arrays of lon, lat (degrees) and ellipsoidal height (m)."""
    out = []
    for line in lines:
        enu = np.column_stack([line[:, 0], line[:, 1], np.zeros(len(line))])
        lat, lon, alt = datum.from_enu(enu)
        out.append(np.column_stack([lon, lat, alt]))
    return out


def contour_geojson(lonlat: list[np.ndarray], properties: dict[str, Any]) -> dict[str, Any]:
    """The contour as an RFC 7946 FeatureCollection (one MultiLineString Feature)."""
    coords = [
        [[round(float(p[0]), COORD_DECIMALS), round(float(p[1]), COORD_DECIMALS)] for p in line]
        for line in lonlat
    ]
    feature = {
        "type": "Feature",
        "geometry": {"type": "MultiLineString", "coordinates": coords},
        "properties": dict(properties),
    }
    return {"type": "FeatureCollection", "features": [feature]}


def contour_kml(lonlat: list[np.ndarray], properties: dict[str, Any], name: str) -> bytes:
    """The contour as a KML 2.2 document (UTF-8 bytes)."""
    ET.register_namespace("", KML_NS)
    q = lambda tag: f"{{{KML_NS}}}{tag}"  # noqa: E731
    root = ET.Element(q("kml"))
    doc = ET.SubElement(root, q("Document"))
    ET.SubElement(doc, q("name")).text = name
    style = ET.SubElement(doc, q("Style"), {"id": "contour"})
    line_style = ET.SubElement(style, q("LineStyle"))
    ET.SubElement(line_style, q("color")).text = "ff0000ff"  # aabbggrr: opaque red
    ET.SubElement(line_style, q("width")).text = "3"
    mark = ET.SubElement(doc, q("Placemark"))
    ET.SubElement(mark, q("name")).text = f"{properties.get('level_cps')} cps contour"
    ET.SubElement(mark, q("styleUrl")).text = "#contour"
    data = ET.SubElement(mark, q("ExtendedData"))
    for key, value in properties.items():
        item = ET.SubElement(data, q("Data"), {"name": key})
        ET.SubElement(item, q("value")).text = str(value)
    multi = ET.SubElement(mark, q("MultiGeometry"))
    for line in lonlat:
        ls = ET.SubElement(multi, q("LineString"))
        ET.SubElement(ls, q("altitudeMode")).text = "clampToGround"
        ET.SubElement(ls, q("coordinates")).text = " ".join(
            f"{p[0]:.{COORD_DECIMALS}f},{p[1]:.{COORD_DECIMALS}f},{p[2]:.3f}" for p in line
        )
    ET.indent(root)
    return ET.tostring(root, encoding="utf-8", xml_declaration=True)


def geotiff_transform(datum: Datum, rate: RateMap) -> tuple[tuple[float, ...], float]:
    """GDAL geotransform-order affine (a, b, c, d, e, f) in degrees, and its worst error (m).

    Pixel (col, row) with row 0 the northernmost: lon = c + a·col, lat = f + e·row (b = d = 0).
    """
    x, y = rate.east_m, rate.north_m
    half = rate.cell_m / 2
    west, east = x[0] - half, x[-1] + half
    south, north = y[0] - half, y[-1] + half
    mid_e, mid_n = (west + east) / 2, (south + north) / 2
    _, lon_w, _ = datum.from_enu([west, mid_n, 0.0])
    _, lon_e, _ = datum.from_enu([east, mid_n, 0.0])
    lat_n, _, _ = datum.from_enu([mid_e, north, 0.0])
    lat_s, _, _ = datum.from_enu([mid_e, south, 0.0])
    a = float(lon_e - lon_w) / len(x)
    e = -float(lat_n - lat_s) / len(y)
    c, f = float(lon_w), float(lat_n)
    # worst error at the pixel centres of the corners and edges, in metres
    cols = np.array([0, len(x) // 2, len(x) - 1])
    rows = np.array([0, len(y) // 2, len(y) - 1])
    cc, rr = np.meshgrid(cols, rows)
    lon_a = c + a * (cc + 0.5)
    lat_a = f + e * (rr + 0.5)
    enu = datum.to_enu(lat_a, lon_a, np.full_like(lat_a, datum.alt_m))
    true_e = x[cc]
    true_n = y[::-1][rr]
    err = float(np.max(np.hypot(enu[..., 0] - true_e, enu[..., 1] - true_n)))
    return (a, 0.0, c, 0.0, e, f), err


def rasterio_available() -> bool:
    """Whether the optional `geo` extra (rasterio) is installed."""
    import importlib.util

    return importlib.util.find_spec("rasterio") is not None


def write_geotiff(path: Path, datum: Datum, rate: RateMap, tags: dict[str, Any]) -> float:
    """Write the map as a GeoTIFF (needs rasterio); returns the affine approximation's error."""
    import rasterio
    from rasterio.transform import Affine

    (a, b, c, d, e, f), err = geotiff_transform(datum, rate)
    data = np.flipud(rate.rate_cps).astype(np.float32)  # row 0 = north
    profile = {
        "driver": "GTiff",
        "width": data.shape[1],
        "height": data.shape[0],
        "count": 1,
        "dtype": "float32",
        "crs": "EPSG:4326",
        "transform": Affine(a, b, c, d, e, f),
        "nodata": math.nan,
        "compress": "deflate",
    }
    with rasterio.open(path, "w", **profile) as dst:
        dst.write(data, 1)
        dst.set_band_description(1, f"{rate.roi} rate (cps)")
        dst.update_tags(
            **{k: str(v) for k, v in tags.items()},
            units="counts per second",
            affine_error_m=f"{err:.4f}",
            cell_m=f"{rate.cell_m:.4f}",
        )
    return err
