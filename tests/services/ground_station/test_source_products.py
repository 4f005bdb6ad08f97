"""Source products read back with independent readers: json, xml.etree and plain geometry.

Test data: the simulator's field (`shared.radiation_field`, the world's physics: 1/d² with air
attenuation in the flight plane) of the default demo scenario, sampled along a spiral; gross
counts are Poisson of that rate, the Cs-137 ROI counts independent Poisson draws of a fixed
fraction of the source's part plus a small background. The WGS-84 checks convert back with a
local equirectangular projection on the WGS-84 ellipsoid's radii (not `shared.geo`).
"""

from __future__ import annotations

import json
import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from services.commands.ground import czt_counts_per_photon
from services.ground_station.products import ProductOptions, write_products
from services.ground_station.recording import Recording
from services.ground_station.source_products import REQUIRED_PROPERTIES, SourceOptions
from services.ground_station.sources import EstimateOptions
from shared.geo import Datum
from shared.messages import FusedMeasurement, NuclideId, PeakReport, RoiCounts
from tests.services.ground_station.synthetic import DATUM, T0_NS, WINDOW_NS, mission

REPO = Path(__file__).resolve().parents[3]
SCENARIO = REPO / "services" / "sim" / "scenarios" / "cs137_contour.toml"
ROI_FRACTION = 0.15
ROI_BACKGROUND_CPS = 0.1
WGS84_A_M = 6378137.0
WGS84_E2 = 6.69437999014e-3


def _field():
    from shared.scenario import build_field, load_scenario

    scenario, base = load_scenario(SCENARIO)
    return build_field(scenario, base)


def _recording(duration_s: float = 120.0, identify: bool = True, seed: int = 4) -> Recording:
    """Three drones on a spiral of 6–30 m about the scenario's source, 10 Hz windows."""
    field = _field()
    ((sx, sy),) = field.source_positions(0.0).tolist()
    rng = np.random.default_rng(seed)
    datum = Datum(*DATUM)
    rec = Recording()
    rec.add(mission())
    n = int(duration_s / (WINDOW_NS / 1e9))
    u = np.linspace(0.0, 1.0, n)
    for k in range(3):
        theta = 2 * math.pi * (5 * u + k / 3)
        radius = 6.0 + 24.0 * u
        east, north = sx + radius * np.cos(theta), sy + radius * np.sin(theta)
        lat, lon, alt = datum.from_enu(np.column_stack([east, north, np.full(n, 10.0)]))
        rate = field.rate_cps(east, north)
        gross = rng.poisson(rate * 0.1)
        roi = rng.poisson((ROI_FRACTION * (rate - field.background_cps) + ROI_BACKGROUND_CPS) * 0.1)
        for i in range(n):
            rec.add(
                FusedMeasurement(
                    t_ns=T0_NS + i * WINDOW_NS, seq=i, uas_id=f"uas{k}", sensor_id="czt-A1",
                    batch_seq=i, duration_ns=WINDOW_NS, live_time_s=0.1,
                    gross_counts=int(gross[i]), gross_rate_cps=float(gross[i]) * 10,
                    rois=[RoiCounts(name="cs137_662", lo_keV=640.0, hi_keV=684.0,
                                    counts=int(roi[i]), rate_cps=float(roi[i]) * 10)],
                    lat_deg=float(lat[i]), lon_deg=float(lon[i]), alt_m=float(alt[i]),
                    east_m=float(east[i]), north_m=float(north[i]), up_m=10.0,
                    pos_unc_m=0.02, fix="rtk_fixed",
                )
            )  # fmt: skip
        if identify:
            rec.add(
                PeakReport(
                    t_ns=T0_NS, seq=0, uas_id=f"uas{k}", sensor_id="czt-A1", live_time_s=10.0,
                    real_time_s=10.1, nuclides=[NuclideId(name="Cs137", confidence=0.99)],
                )
            )  # fmt: skip
    return rec


def _options() -> ProductOptions:
    sources = SourceOptions(EstimateOptions(source_plane_up_m=None), czt_counts_per_photon)
    return ProductOptions(SCENARIO, sources=sources)


@pytest.fixture(scope="module")
def written(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    out = tmp_path_factory.mktemp("sources")
    return out, write_products(_recording(), out, _options(), lost=0)


def _to_local_m(lon: np.ndarray, lat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Equirectangular metres about the datum on the ellipsoid's radii of curvature."""
    phi = math.radians(DATUM[0])
    w = math.sqrt(1 - WGS84_E2 * math.sin(phi) ** 2)
    meridian = WGS84_A_M * (1 - WGS84_E2) / w**3
    normal = WGS84_A_M / w
    east = np.radians(lon - DATUM[1]) * normal * math.cos(phi)
    north = np.radians(lat - DATUM[0]) * meridian
    return east, north


def test_metrics_list_the_source_from_its_nuclide_channel(written: tuple[Path, dict]) -> None:
    out, metrics = written
    (entry,) = metrics["sources_estimated"]
    assert set(entry) >= {"east_m", "north_m", "strength_cps_at_1m", "ellipse_95", "nuclide",
                          "channel"}  # fmt: skip
    assert set(entry["ellipse_95"]) == {"major_m", "minor_m", "angle_deg"}
    assert entry["nuclide"] == "Cs137" and entry["channel"] == "Cs137"
    assert math.hypot(entry["east_m"] - 25.0, entry["north_m"] - 25.0) < 0.5
    # the channel's own strength is the ROI's share of the source
    assert entry["channel_strength_cps_at_1m"] == pytest.approx(ROI_FRACTION * 2e5, rel=0.1)
    assert metrics["source_estimate_m"] == [entry["east_m"], entry["north_m"]]
    assert metrics["source_estimate_error_m"] < 0.5
    assert metrics["sources_estimate_status"]["gross"] == "ok"
    # H*(10) per MBq of Cs-137 at 1 m: 0.093 µSv/h (published gamma constant, ±5 %)
    assert entry["dose_uSv_h_at_1m"] / entry["activity_MBq"] == pytest.approx(0.093, rel=0.05)
    saved = json.loads((out / "metrics.json").read_text())
    assert saved["sources_estimated"] == metrics["sources_estimated"]


def test_geojson_points_and_ellipses_read_back(written: tuple[Path, dict]) -> None:
    out, metrics = written
    doc = json.loads((out / "sources.geojson").read_text())
    assert doc["type"] == "FeatureCollection"
    points = [f for f in doc["features"] if f["geometry"]["type"] == "Point"]
    polygons = [f for f in doc["features"] if f["geometry"]["type"] == "Polygon"]
    assert len(points) == len(polygons) == len(metrics["sources_estimated"]) == 1
    for feature in doc["features"]:
        assert set(REQUIRED_PROPERTIES) <= set(feature["properties"])
    (entry,) = metrics["sources_estimated"]
    lon, lat = points[0]["geometry"]["coordinates"]
    assert -180 <= lon <= 180 and -90 <= lat <= 90
    assert lat == pytest.approx(DATUM[0], abs=0.01) and lon == pytest.approx(DATUM[1], abs=0.01)
    e, n = _to_local_m(np.array([lon]), np.array([lat]))
    assert e[0] == pytest.approx(entry["east_m"], abs=0.01)
    assert n[0] == pytest.approx(entry["north_m"], abs=0.01)
    (ring,) = polygons[0]["geometry"]["coordinates"]
    ring = np.array(ring)
    assert ring.shape[1] == 2 and (ring[0] == ring[-1]).all()  # closed, lon/lat pairs
    x, y = _to_local_m(ring[:, 0], ring[:, 1])
    area = 0.5 * float(np.sum(x[:-1] * y[1:] - x[1:] * y[:-1]))  # > 0: counter-clockwise
    ellipse = entry["ellipse_95"]
    assert area == pytest.approx(math.pi * ellipse["major_m"] * ellipse["minor_m"], rel=0.01)
    props = points[0]["properties"]
    assert props["nuclide"] == "Cs137" and props["channel"] == "Cs137"
    assert props["strength_cps_at_1m"] == entry["strength_cps_at_1m"]
    assert props["activity_MBq"] > 0 and props["dose_uSv_h_at_1m"] > 0


def test_kml_has_a_placemark_per_source(written: tuple[Path, dict]) -> None:
    out, metrics = written
    root = ET.parse(out / "sources.kml").getroot()
    ns = {"k": "http://www.opengis.net/kml/2.2"}
    marks = root.findall(".//k:Placemark", ns)
    assert len(marks) == len(metrics["sources_estimated"])
    data = {d.get("name"): d.findtext("k:value", namespaces=ns) for d in marks[0].iter(
        "{http://www.opengis.net/kml/2.2}Data")}  # fmt: skip
    assert set(REQUIRED_PROPERTIES) <= set(data) and data["nuclide"] == "Cs137"
    point = marks[0].findtext(".//k:Point/k:coordinates", namespaces=ns)
    lon, lat, _ = (float(v) for v in point.split(","))
    assert lat == pytest.approx(DATUM[0], abs=0.01) and lon == pytest.approx(DATUM[1], abs=0.01)
    ring = marks[0].findtext(".//k:Polygon//k:coordinates", namespaces=ns).split()
    assert ring[0] == ring[-1] and len(ring) > 10


def test_report_table_and_nuclide_map(written: tuple[Path, dict]) -> None:
    out, _ = written
    page = (out / "report.html").read_text()
    assert 'id="sources"' in page and "strength (cps at 1 m)" in page and "Cs137" in page
    assert '<img src="maps/Cs137.png"' in page
    assert (out / "maps" / "Cs137.png").stat().st_size > 0
    assert json.loads((out / "products.json").read_text()).count("sources.geojson") == 1


def test_unidentified_source_comes_from_the_gross_channel(tmp_path: Path) -> None:
    metrics = write_products(_recording(60.0, identify=False), tmp_path, _options(), lost=0)
    (entry,) = metrics["sources_estimated"]
    assert entry["nuclide"] is None and entry["channel"] == "gross"
    assert entry["activity_MBq"] is None and entry["dose_uSv_h_at_1m"] is None
    assert entry["strength_cps_at_1m"] == pytest.approx(2e5, rel=0.1)
    doc = json.loads((tmp_path / "sources.geojson").read_text())
    assert doc["features"][0]["properties"]["nuclide"] is None


def test_no_data_gives_an_empty_list_and_a_reason(tmp_path: Path) -> None:
    empty = Recording()
    empty.add(mission())
    metrics = write_products(empty, tmp_path, _options(), lost=0)
    assert metrics["sources_estimated"] == []
    assert "source_estimate_m" not in metrics
    doc = json.loads((tmp_path / "sources.geojson").read_text())
    assert doc == {"type": "FeatureCollection", "features": []}
