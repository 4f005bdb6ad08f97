"""The mission products written from a synthetic recording (no mesh): every file, skips."""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET
from html.parser import HTMLParser
from pathlib import Path
from typing import ClassVar

import numpy as np
import pytest

from services.ground_station.geo_out import rasterio_available
from services.ground_station.mcap_log import McapLog
from services.ground_station.products import ProductOptions, map_survey, write_products
from services.ground_station.recording import Recording
from services.ground_station.source_products import SourceOptions
from services.ground_station.sources import EstimateOptions
from shared.geo import Datum
from shared.mapping.rate_map import MapOptions
from shared.messages import SourceEstimate, SwarmState
from shared.spectra import read_spectrum
from tests.services.ground_station.synthetic import (
    DATUM,
    LEVEL_CPS,
    N_CHANNELS,
    SOURCE_M,
    mission,
    spiral_recording,
    true_radius_m,
)


class _Tags(HTMLParser):
    """Section ids and the stack of open elements (void elements never open)."""

    VOID: ClassVar[set[str]] = {"meta", "img", "br", "hr", "link", "input"}

    def __init__(self) -> None:
        super().__init__()
        self.ids: set[str] = set()
        self.open: list[str] = []

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        self.ids |= {v for k, v in attrs if k == "id" and v}
        if tag not in self.VOID:
            self.open.append(tag)

    def handle_endtag(self, tag: str) -> None:
        assert self.open and self.open[-1] == tag, (tag, self.open[-3:])
        self.open.pop()


@pytest.fixture(scope="module")
def full(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict, Recording]:
    rec = spiral_recording()
    out = tmp_path_factory.mktemp("products")
    metrics = write_products(rec, out, ProductOptions(), lost=0)
    return out, metrics, rec


def test_every_product_is_written(full: tuple[Path, dict, Recording]) -> None:
    out, metrics, _ = full
    for name in (
        "track.csv",
        "measurements.csv",
        "metrics.json",
        "contour.geojson",
        "contour.kml",
        "map.png",
        "report.html",
        "products.json",
    ):
        assert (out / name).stat().st_size > 0, name
    assert (out / "map.tif").exists() == rasterio_available()
    assert set(metrics["products_skipped"]) <= {"map.tif"}
    listed = json.loads((out / "products.json").read_text())
    assert "spectra/uas0_czt-A1.n42" in listed and "report.html" in listed
    saved = json.loads((out / "metrics.json").read_text())
    assert saved["map"]["n_measurements"] == 3 * 1500
    # the strongest estimated source (Cs-137 is identified: its ROI channel)
    assert saved["source_estimate_from"] == "source estimate (Cs137 channel)"
    assert saved["sources_estimated"][0]["nuclide"] == "Cs137"


def test_contour_files_follow_the_true_contour(full: tuple[Path, dict, Recording]) -> None:
    out, _, _ = full
    doc = json.loads((out / "contour.geojson").read_text())
    (feature,) = doc["features"]
    props = feature["properties"]
    assert props["level_cps"] == LEVEL_CPS and props["roi"] == "gross"
    assert props["mission_id"] == "spiral-1" and props["n_measurements"] == 4500
    lonlat = np.concatenate([np.array(c) for c in feature["geometry"]["coordinates"]])
    datum = Datum(*DATUM)
    enu = datum.to_enu(lonlat[:, 1], lonlat[:, 0], np.full(len(lonlat), DATUM[2]))
    radius = np.hypot(enu[:, 0] - SOURCE_M[0], enu[:, 1] - SOURCE_M[1])
    assert np.sqrt(np.mean((radius / true_radius_m() - 1) ** 2)) < 0.03
    kml = ET.parse(out / "contour.kml").getroot()
    coords = [e for e in kml.iter() if e.tag.endswith("coordinates")]
    first = coords[0].text.split()[0].split(",")
    assert len(first) == 3 and float(first[0]) == pytest.approx(lonlat[0, 0], abs=1e-7)


def test_n42_files_read_back(full: tuple[Path, dict, Recording]) -> None:
    out, metrics, rec = full
    files = sorted((out / "spectra").glob("*.n42"))
    assert [f.name for f in files] == [
        f"uas{k}_{s}.n42" for k in range(3) for s in ("clyc-B2", "czt-A1")
    ]
    czt = read_spectrum(out / "spectra" / "uas1_czt-A1.n42")
    total = rec.spectrum_sums[("uas1", "czt-A1")]
    np.testing.assert_array_equal(czt.counts, total.counts())
    assert total.accumulations == 15
    assert czt.real_time_s == pytest.approx(150.0, abs=1e-3)
    assert czt.live_time_s == pytest.approx(150.0 * 0.99, abs=1e-3)
    # wire E(ch) = 3·ch at the channel centre → edge coordinates: E(x) = 3·(x − ½)
    assert czt.calibration is not None
    assert czt.calibration.energy(10.5) == pytest.approx(30.0)
    assert czt.resolution is not None
    clyc = read_spectrum(out / "spectra" / "uas0_clyc-B2.n42")
    np.testing.assert_array_equal(clyc.counts, np.full(N_CHANNELS, 15))  # cumulative: latest
    assert clyc.real_time_s == pytest.approx(150.0, abs=1e-3)
    text = (out / "spectra" / "uas0_czt-A1.n42").read_text()
    lat = float(text.split("<LatitudeValue>")[1].split("<")[0])
    lon = float(text.split("<LongitudeValue>")[1].split("<")[0])
    fused = [m for m in rec.fused["uas0"].values() if m.sensor_id == "czt-A1"]
    assert lat == pytest.approx(np.mean([m.lat_deg for m in fused]), abs=1e-8)
    assert lon == pytest.approx(np.mean([m.lon_deg for m in fused]), abs=1e-8)
    assert metrics["spectra"]["uas0_czt-A1.n42"]["accumulations"] == 15


def test_report_has_its_sections(full: tuple[Path, dict, Recording]) -> None:
    out, _, _ = full
    page = (out / "report.html").read_text()
    for section in ('id="mission"', 'id="map"', 'id="peaks"', 'id="neutrons"', 'id="metrics"'):
        assert section in page
    assert '<img src="map.png"' in page and "http" not in page  # self-contained, no CDN
    assert "Cs-137" in page and "661.7" in page  # peaks and nuclides
    assert "clyc-B2" in page and "1.8" in page  # neutron rates and PSD FOM
    assert "spiral-1" in page and "fused_measurements" in page
    tags = _Tags()
    tags.feed(page)
    assert tags.ids >= {"mission", "map", "peaks", "neutrons", "metrics", "files"}
    assert tags.open == []  # every non-void element closed


def test_missing_data_skips_only_those_products(tmp_path: Path) -> None:
    rec = spiral_recording(duration_s=20.0, clyc=False, spectra=False)
    rec.fixes.clear()  # no nav fixes: no track
    metrics = write_products(rec, tmp_path, ProductOptions(), lost=3)
    skipped = metrics["products_skipped"]
    assert "track.csv" in skipped and "spectra" in skipped
    assert (tmp_path / "contour.geojson").exists() and (tmp_path / "report.html").exists()
    assert "No CLYC data" in (tmp_path / "report.html").read_text()
    assert not (tmp_path / "spectra").exists()
    empty = Recording()
    empty.add(mission())
    metrics = write_products(empty, tmp_path / "empty", ProductOptions(), lost=0)
    assert {"track.csv", "map", "spectra"} <= set(metrics["products_skipped"])
    assert (tmp_path / "empty" / "report.html").exists()
    assert (tmp_path / "empty" / "metrics.json").exists()


def test_seek_mission_maps_without_contour(tmp_path: Path) -> None:
    rec = spiral_recording(duration_s=30.0, clyc=False, spectra=False)
    rec.add(mission(contour_cps=0.0))
    metrics = write_products(rec, tmp_path, ProductOptions(), lost=0)
    assert "contour" in metrics["products_skipped"]
    assert not (tmp_path / "contour.geojson").exists()
    assert (tmp_path / "map.png").exists()


def test_contour_is_logged_in_the_mcap(tmp_path: Path) -> None:
    from mcap.reader import make_reader

    survey = map_survey(spiral_recording(duration_s=60.0, clyc=False), MapOptions())
    assert survey is not None and survey.geojson is not None
    log = McapLog(tmp_path / "mission.mcap")
    log.geojson("/contour", 123, survey.geojson)
    log.close()
    with (tmp_path / "mission.mcap").open("rb") as handle:
        (schema, channel, message), *_ = list(make_reader(handle).iter_messages())
    assert schema.name == "foxglove.GeoJSON" and channel.topic == "/contour"
    inner = json.loads(json.loads(message.data)["geojson"])
    assert inner["features"][0]["properties"]["level_cps"] == LEVEL_CPS


def test_simulated_mission_is_scored_against_its_field(tmp_path: Path) -> None:
    from shared.scenario import build_field, load_scenario

    scenario_path = Path("services/sim/scenarios/cs137_contour.toml")
    scenario, base = load_scenario(scenario_path)
    field = build_field(scenario, base)
    rec = spiral_recording(duration_s=150.0, clyc=False, spectra=False, rate=field.rate_cps)
    rec.add(
        SwarmState(
            t_ns=rec.sorted_fused()[-1].t_ns,
            seq=0,
            brain_id="brain",
            mode="contour",
            members=["uas0"],
            t_avg_cps=500.0,
            grad_east_cps_per_m=0.0,
            grad_north_cps_per_m=0.0,
            theta_h_rad=0.0,
            heading_rad=0.0,
            error_cps=0.0,
            r_c=0.0,
            spin_rate_radps=0.1,
            source=SourceEstimate(east_m=25.5, north_m=24.0, unc_m=1.0),
        )
    )
    sources = SourceOptions(EstimateOptions(source_plane_up_m=None))  # the field's flight plane
    metrics = write_products(rec, tmp_path, ProductOptions(scenario_path, sources=sources), lost=0)
    assert set(metrics["products_skipped"]) <= {"map.tif", "spectra"}
    radius = metrics["equivalent_radius_m"]
    assert metrics["map"]["contour_vs_truth_rmse_m"] < 0.02 * radius
    assert metrics["map"]["contour_vs_truth_max_m"] < 0.06 * radius
    # the estimated source, not the brain's (25.5, 24.0): nothing identified, gross channel
    assert metrics["source_estimate_from"] == "source estimate (gross channel)"
    assert metrics["source_estimate_error_m"] < 0.3
    assert (tmp_path / "plot.png").exists() and (tmp_path / "map.png").exists()
    assert "true (simulated) contour" in (tmp_path / "report.html").read_text()


def test_without_rasterio_the_geotiff_is_skipped(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import services.ground_station.geo_out as geo_out

    monkeypatch.setattr(geo_out, "rasterio_available", lambda: False)
    rec = spiral_recording(duration_s=20.0, clyc=False, spectra=False)
    metrics = write_products(rec, tmp_path, ProductOptions(), lost=0)
    assert "rasterio" in metrics["products_skipped"]["map.tif"]
    assert not (tmp_path / "map.tif").exists()
    assert (tmp_path / "contour.geojson").exists()


def test_a_bad_scenario_skips_only_the_scores(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("duration_s = [\n")
    rec = spiral_recording(duration_s=20.0, clyc=False, spectra=False)
    metrics = write_products(rec, tmp_path / "out", ProductOptions(bad), lost=0)
    (reason,) = [v for k, v in metrics["products_skipped"].items() if k.startswith("scenario")]
    assert "bad.toml" in reason
    assert not (tmp_path / "out" / "plot.png").exists()
    assert (tmp_path / "out" / "contour.geojson").exists()
    assert (tmp_path / "out" / "report.html").exists()
