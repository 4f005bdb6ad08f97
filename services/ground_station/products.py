"""The mission products written at the end of a mission (docs/fleet.md, "Mission products").

- `track.csv`: the columns of `radswarm sim run`, from the recorded nav fixes;
- `measurements.csv`: one row per fused measurement;
- `metrics.json`: as `radswarm sim run` (with the true field when the mission was simulated:
  `--scenario`), plus the recording's own numbers (fused measurements held and lost), the
  map's numbers and which products were skipped and why; after a refinement its legs
  (`refine`, `refine_products.py`), the contour and seek scores then being the main mission's;
- `plot.png`: the field (in simulation), the true contour and the recorded paths;
- `contour.geojson`, `contour.kml`: the T_r contour estimated from the measurements (`maps.py`,
  `geo_out.py`); `map.tif`: the estimated rate map as GeoTIFF (optional extra `geo`);
- `spectra/{uas}_{sensor}.n42`: each sensor's spectra summed over the mission (`n42_out.py`);
- `sources.geojson`, `sources.kml`: the estimated sources with their 95 % ellipses, and
  `maps/{channel}.png`: the rate map of each nuclide (and neutron) channel with its sources
  (`source_products.py`);
- `report.html` with `map.png`: map, tracks, contours, sources, peaks, neutrons, numbers.

A product that cannot be made (no fixes, no CZT or CLYC data, no rasterio) is skipped with a
log line and a `products_skipped` entry in metrics.json; the others are still written.
"""

from __future__ import annotations

import json
import logging
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from services.ground_station.recording import Recording
from services.ground_station.refine_products import main_mission_end_ns, refine_entry
from services.ground_station.source_products import FinalSources, SourceOptions, final_sources
from services.ground_station.track import track_from_fixes, write_measurements
from shared.geo import Datum
from shared.mapping.rate_map import MapOptions, RateMap, contour_enu, rate_map, samples
from shared.messages import Mission
from shared.tracks import Track, write_track

log = logging.getLogger(__name__)

FOLLOWED_KIND = "czt"
"""The sensor whose rate the swarm follows (the brain's T_m)."""


@dataclass(frozen=True)
class ProductOptions:
    """What the products may use beyond the recording: the simulated truth, when there is one."""

    scenario_path: Path | None = None
    map: MapOptions = field(default_factory=MapOptions)
    sources: SourceOptions = field(default_factory=SourceOptions)


@dataclass(frozen=True)
class Survey:
    """The map estimated from the measurements and its T_r contour (ENU and GeoJSON)."""

    rate: RateMap
    datum: Datum
    level_cps: float | None
    """None for a mission without a contour level (seek): map only."""
    lines_enu: list[np.ndarray]
    geojson: dict[str, Any] | None
    lonlat: list[np.ndarray]
    properties: dict[str, Any]


def map_survey(recording: Recording, options: MapOptions | None = None) -> Survey | None:
    """The estimated map and contour of the rate the swarm follows; None (logged) if impossible.

    The service calls it before closing the MCAP (the contour goes in as `/contour`) and hands
    the result to `write_products`, so it is computed once.
    """
    mission = recording.mission
    if mission is None:
        log.warning("no map", extra={"fields": {"reason": "no mission recorded"}})
        return None
    data = samples(recording.sorted_fused(), mission.roi, FOLLOWED_KIND)
    if len(data) == 0:
        reason = f"no usable {FOLLOWED_KIND} fused measurement with rate {mission.roi!r}"
        log.warning("no map", extra={"fields": {"reason": reason}})
        return None
    rate = rate_map(data, options)
    datum = Datum(mission.datum_lat_deg, mission.datum_lon_deg, mission.datum_alt_m)
    level = mission.contour_cps if mission.contour_cps > 0 else None
    properties: dict[str, Any] = {
        "level_cps": level,
        "roi": mission.roi,
        "mission_id": mission.mission_id,
        "n_measurements": len(data),
        "sensor_kind": FOLLOWED_KIND,
        "flight_altitude_m": mission.altitude_m,
        "estimated_from": "fused measurements (kernel map, docs/fleet.md)",
    }
    if level is None:
        return Survey(rate, datum, None, [], None, [], properties)
    from services.ground_station.geo_out import contour_geojson, lines_lonlat

    lines = contour_enu(rate, level)
    lonlat = lines_lonlat(datum, lines)
    return Survey(
        rate, datum, level, lines, contour_geojson(lonlat, properties), lonlat, properties
    )


def write_products(
    recording: Recording,
    out_dir: Path,
    options: ProductOptions,
    *,
    lost: int,
    survey: Survey | None = None,
) -> dict[str, Any]:
    """Write every product into `out_dir`; returns the metrics.

    `survey` is `map_survey(recording, options.map)` when the caller already made it.
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    writer = _Writer()
    rows = write_measurements(out_dir / "measurements.csv", recording)
    metrics: dict[str, Any] = {
        "fused_measurements": rows,
        "fused_lost": lost,
        "fused_duplicates": recording.duplicates,
        "uas": sorted(recording.fixes),
    }
    result: Track | None = None
    try:
        result, t0_ns = track_from_fixes(recording)
    except ValueError as error:
        log.warning("no track", extra={"fields": {"reason": str(error)}})
        writer.skipped["track.csv"] = str(error)
    truth = None
    if options.scenario_path is not None:
        path = options.scenario_path
        truth = writer.attempt("scenario (plot.png, scores)", lambda: _Truth.load(path))
    main_end_ns = main_mission_end_ns(recording.revisions)
    if result is not None:
        write_track(out_dir / "track.csv", result)
        metrics["t0_ns"] = t0_ns
        main_s = None if main_end_ns is None else (main_end_ns - t0_ns) / 1e9
        metrics = {**_track_metrics(result, truth, main_s), **metrics}
        if truth is not None:
            writer.attempt("plot.png", lambda: _write_truth_plot(out_dir, truth, result))
    if survey is None:
        survey = writer.attempt("map", lambda: map_survey(recording, options.map))
    if survey is None:
        writer.skipped.setdefault("map", "no usable measurement (see log)")
    else:
        metrics["map"] = writer.attempt("map metrics", lambda: _map_metrics(survey, truth, result))
        writer.attempt("contour", lambda: _write_contour(out_dir, survey))
        writer.attempt("map.tif", lambda: _write_geotiff(out_dir, survey, writer))
    if main_end_ns is not None:
        end_ns = t0_ns + round(float(result.t_s[-1]) * 1e9) if result is not None else 0
        metrics["refine"] = refine_entry(recording.revisions, end_ns, t0_ns if result else None)
    mission_id = recording.mission.mission_id if recording.mission else "unknown"
    from services.ground_station.n42_out import write_spectra

    spectra = writer.attempt(
        "spectra", lambda: write_spectra(recording, out_dir / "spectra", mission_id)
    )
    if not spectra:
        writer.skipped.setdefault("spectra", "no spectrum was recorded")
    else:
        metrics["spectra"] = {w.path.name: {"counts": w.counts, "live_time_s": w.live_time_s,
                              "accumulations": w.accumulations} for w in spectra}  # fmt: skip
    final = writer.attempt("sources", lambda: final_sources(recording, options.sources))
    if final is not None:
        metrics["sources_estimated"] = final.entries
        metrics["sources_estimate_status"] = final.status()
        metrics["sources_estimate_message"] = final.messages()
        metrics["sources_estimate_channels"] = final.reported
        writer.attempt("sources.geojson", lambda: _write_sources(out_dir, recording, final))
    source = _source(recording, survey, final)
    if source is not None:
        metrics["source_estimate_m"] = [source[0], source[1]]
        metrics["source_estimate_from"] = source[2]
        if truth is not None:
            t_end = float(_present(result).t_s[-1]) if result is not None else 0.0
            true_sources = truth.field.source_positions(t_end)
            if len(true_sources):
                d = np.hypot(*(true_sources - np.array(source[:2])).T)
                metrics["source_estimate_error_m"] = float(d.min())
    metrics["products_skipped"] = writer.skipped
    writer.attempt(
        "report.html",
        lambda: _write_report(
            out_dir, recording, survey, result, truth, metrics, source, final, options.map
        ),
    )
    metrics["products_skipped"] = writer.skipped
    from shared.mission_outputs import write_metrics

    write_metrics(out_dir / "metrics.json", metrics)
    listing = sorted(str(p.relative_to(out_dir)) for p in out_dir.rglob("*") if p.is_file())
    (out_dir / "products.json").write_text(json.dumps(listing, indent=2) + "\n")
    return metrics


class _Skip(Exception):
    """A product that does not apply to this mission (logged as skipped, not as a failure)."""


class _Writer:
    """Runs each product, so that one that fails is logged and skipped, not fatal to the rest."""

    def __init__(self) -> None:
        self.skipped: dict[str, str] = {}

    def attempt(self, name: str, make: Callable[[], Any]) -> Any:
        try:
            return make()
        except _Skip as why:
            log.warning("product skipped", extra={"fields": {"product": name, "reason": str(why)}})
            self.skipped[name] = str(why)
            return None
        except Exception as error:  # a product bug or bad data must not lose the others
            log.exception("product failed", extra={"fields": {"product": name}})
            self.skipped[name] = f"{type(error).__name__}: {error}"
            return None


@dataclass(frozen=True)
class _Truth:
    """The simulated scenario and its field (only with --scenario)."""

    scenario: Any
    field: Any

    @classmethod
    def load(cls, path: Path) -> _Truth:
        from shared.scenario import ScenarioError, build_field, load_scenario

        try:
            scenario, base_dir = load_scenario(path)
            return cls(scenario, build_field(scenario, base_dir))
        except ScenarioError as error:
            raise _Skip(str(error)) from error


def _track_metrics(result: Track, truth: _Truth | None, main_s: float | None) -> dict[str, Any]:
    """Scores against the scenario; with a refinement (`main_s`: when its first leg was put,
    seconds on the track's clock) the contour and seek scores are those of the main mission,
    as the orbits leave the contour on purpose; `duration_s` is the whole flight's."""
    from shared.mapping.contours import path_lengths_m
    from shared.mission_outputs import compute_metrics

    if truth is None:
        return {"path_length_m": [float(v) for v in path_lengths_m(result.members_m)]}
    present = _present(result)
    scored = present
    if main_s is not None:
        first = int(np.argmax(np.all(np.isfinite(result.centers_m), axis=1)))
        keep = present.t_s <= main_s - float(result.t_s[first])
        if keep.sum() >= 2:
            scored = Track(present.t_s[keep], present.members_m[keep], present.ids)
    metrics = compute_metrics(truth.scenario, truth.field, scored)
    metrics["n_uas"] = len(present.ids)  # the drones recorded, not the scenario's default
    metrics.pop("sim_wall_s", None)
    metrics.pop("realtime_factor", None)
    metrics["duration_s"] = float(present.t_s[-1])
    if scored is not present:
        metrics["main_mission_s"] = float(scored.t_s[-1])
    return metrics


def _write_truth_plot(out_dir: Path, truth: _Truth, result: Track) -> None:
    from shared.mission_outputs import write_plot

    write_plot(out_dir / "plot.png", truth.scenario, truth.field, result, "radswarm demo (mesh)")


def _present(result: Track) -> Track:
    """Trim leading and trailing rows where no drone has a position.

    Time 0 is then the first recorded fix, a few seconds after the world started: for a
    moving source the field is evaluated that much early (documented in docs/fleet.md).
    """
    centers = result.centers_m
    ok = np.all(np.isfinite(centers), axis=1)
    if not ok.any():
        return result
    first, last = int(np.argmax(ok)), len(ok) - int(np.argmax(ok[::-1]))
    return Track(
        t_s=result.t_s[first:last] - result.t_s[first],
        members_m=result.members_m[first:last],
        ids=result.ids,
    )


def _true_contour(truth: _Truth, survey: Survey, result: Track | None) -> list[np.ndarray]:
    """The scenario's contour at the mission's level, on the map's grid, at the mission's end."""
    from shared.mapping.contours import contour_lines

    if survey.level_cps is None:
        return []
    t_end = float(_present(result).t_s[-1]) if result is not None else 0.0
    gx, gy = np.meshgrid(survey.rate.east_m, survey.rate.north_m)
    z = truth.field.rate_cps(gx, gy, t_end)
    return contour_lines(survey.rate.east_m, survey.rate.north_m, z, survey.level_cps)


def _map_metrics(survey: Survey, truth: _Truth | None, result: Track | None) -> dict[str, Any]:
    out: dict[str, Any] = {
        "n_measurements": survey.rate.n_measurements,
        "cell_m": survey.rate.cell_m,
        "mapped_area_m2": float(np.isfinite(survey.rate.rate_cps).sum()) * survey.rate.cell_m**2,
        "contour_lines": len(survey.lines_enu),
        "contour_length_m": float(
            sum(np.hypot(*np.diff(ln, axis=0).T).sum() for ln in survey.lines_enu)
        ),
    }
    if truth is not None and survey.lines_enu:
        from shared.mapping.contours import distance_to_polylines

        true_lines = _true_contour(truth, survey, result)
        if true_lines:
            d = distance_to_polylines(np.concatenate(survey.lines_enu), true_lines)
            out["contour_vs_truth_rmse_m"] = float(np.sqrt(np.mean(d**2)))
            out["contour_vs_truth_max_m"] = float(d.max())
    return out


def _write_contour(out_dir: Path, survey: Survey) -> None:
    from services.ground_station.geo_out import contour_kml

    if survey.geojson is None:
        raise _Skip("the mission has no contour level (contour_cps = 0)")
    (out_dir / "contour.geojson").write_text(json.dumps(survey.geojson) + "\n", encoding="utf-8")
    name = f"radswarm {survey.properties['mission_id']}: {survey.level_cps:g} cps contour"
    (out_dir / "contour.kml").write_bytes(contour_kml(survey.lonlat, survey.properties, name))


def _write_geotiff(out_dir: Path, survey: Survey, writer: _Writer) -> None:
    from services.ground_station.geo_out import rasterio_available, write_geotiff

    if not rasterio_available():
        log.info("map.tif skipped", extra={"fields": {"reason": "rasterio is not installed"}})
        writer.skipped["map.tif"] = "rasterio is not installed (pip install radswarm[geo])"
        return
    tags = {k: v for k, v in survey.properties.items() if v is not None}
    write_geotiff(out_dir / "map.tif", survey.datum, survey.rate, tags)


def _write_sources(out_dir: Path, recording: Recording, final: FinalSources) -> None:
    from services.ground_station.source_products import sources_geojson, sources_kml

    mission = recording.mission
    if mission is None:
        raise _Skip("no mission recorded (no datum for WGS-84)")
    datum = Datum(mission.datum_lat_deg, mission.datum_lon_deg, mission.datum_alt_m)
    doc = sources_geojson(datum, final.entries, mission.mission_id)
    (out_dir / "sources.geojson").write_text(json.dumps(doc) + "\n", encoding="utf-8")
    name = f"radswarm {mission.mission_id}: estimated sources"
    (out_dir / "sources.kml").write_bytes(sources_kml(datum, final.entries, name))


def _source(
    recording: Recording, survey: Survey | None, final: FinalSources | None = None
) -> tuple[float, float, str] | None:
    """The strongest estimated source, else the brain's last estimate, else the map's maximum."""
    if final is not None and final.entries:
        best = final.entries[0]
        return (best["east_m"], best["north_m"], f"source estimate ({best['channel']} channel)")
    for state in reversed(recording.swarm):
        if state.source is not None:
            return (state.source.east_m, state.source.north_m, "swarm state")
    if survey is not None and np.isfinite(survey.rate.rate_cps).any():
        east, north, _ = survey.rate.peak()
        return (east, north, "map maximum")
    return None


def _mission_rows(mission: Mission | None) -> list[tuple[str, Any]]:
    if mission is None:
        return [("mission", "not recorded")]
    return [
        ("mission", mission.mission_id),
        ("fleet", mission.fleet_id),
        ("mode", mission.mode),
        ("contour level (cps)", mission.contour_cps or None),
        ("rate followed", mission.roi),
        ("altitude (m)", mission.altitude_m),
        (
            "datum (lat, lon, h)",
            [mission.datum_lat_deg, mission.datum_lon_deg, mission.datum_alt_m],
        ),
    ]


def _write_report(
    out_dir: Path,
    recording: Recording,
    survey: Survey | None,
    result: Track | None,
    truth: _Truth | None,
    metrics: dict[str, Any],
    source: tuple[float, float, str] | None,
    final: FinalSources | None = None,
    map_options: MapOptions | None = None,
) -> None:
    from services.ground_station.report import MapFigure, report_html, write_map_png

    entries = final.entries if final is not None else []
    channel_maps = _write_channel_maps(out_dir, recording, final, map_options) if final else []

    map_png = None
    note = ""
    if survey is not None:
        tracks = {}
        if result is not None:
            tracks = {u: result.members_m[:, k] for k, u in enumerate(result.ids)}
        true_lines = _true_contour(truth, survey, result) if truth is not None else []
        sources = None
        if truth is not None:
            t_end = float(_present(result).t_s[-1]) if result is not None else 0.0
            sources = truth.field.source_positions(t_end)
        figure = MapFigure(
            rate=survey.rate,
            tracks=tracks,
            estimated_contour=survey.lines_enu,
            true_contour=true_lines,
            level_cps=survey.level_cps,
            source_m=(source[0], source[1]) if source else None,
            source_label=f"source estimate ({source[2]})" if source else "",
            true_sources_m=sources,
            sources=entries,
            title=f"{survey.properties['mission_id']}: estimated {survey.rate.roi} rate",
        )
        write_map_png(out_dir / "map.png", figure)
        map_png = "map.png"
        note = (
            f"Estimated from {survey.rate.n_measurements} {FOLLOWED_KIND} fused measurements "
            f"({survey.rate.roi} rate), {survey.rate.cell_m:.2f} m cells; red: the estimated "
            "contour"
            + ("; white dashed: the true (simulated) contour" if true_lines else "")
            + ("; ×: estimated sources with their 95 % ellipses" if entries else "")
            + (f"; ×: {source[2]}" if source and not entries else "")
            + "."
        )
    mission = recording.mission
    files = sorted(
        str(p.relative_to(out_dir))
        for p in out_dir.rglob("*")
        if p.is_file() and p.name != "report.html"
    )
    page = report_html(
        title=f"radswarm mission {mission.mission_id if mission else ''}".strip(),
        mission_rows=_mission_rows(mission),
        map_png=map_png,
        map_note=note,
        recording=recording,
        metrics=metrics,
        files=[*files, "metrics.json"] if "metrics.json" not in files else files,
        sources=entries if final is not None else None,
        channel_maps=channel_maps,
    )
    (out_dir / "report.html").write_text(page, encoding="utf-8")


def _write_channel_maps(
    out_dir: Path, recording: Recording, final: FinalSources, options: MapOptions | None
) -> list[tuple[str, str]]:
    """`maps/{channel}.png` for every nuclide and neutron channel; (channel, path) written."""
    from services.ground_station.report import MapFigure, write_map_png
    from services.ground_station.source_products import channel_samples, map_channels
    from services.ground_station.sources import entries

    by_name = {r.spec.name: r for r in final.results}
    written = []
    for name in map_channels(final):
        data = channel_samples(recording, name)
        if len(data) == 0:
            continue
        rate = rate_map(data, options)
        (out_dir / "maps").mkdir(exist_ok=True)
        path = f"maps/{name}.png"
        figure = MapFigure(
            rate=rate,
            sources=entries(by_name[name]),
            title=f"{name} channel: estimated rate and its sources",
        )
        write_map_png(out_dir / path, figure)
        written.append((name, path))
    return written
