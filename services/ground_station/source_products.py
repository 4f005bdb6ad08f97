"""The source products: the final estimate, `sources.geojson`, `sources.kml`, per-channel maps.

The final estimate is the live one's code (`sources.py`) on every fused measurement of the
mission, binned finer (`FINAL_CELL_M`), once, when the products are written.

GIS conventions as `geo_out.py`: WGS-84 from local ENU with the mission datum (exact), sources
on the datum's tangent plane (up = 0). Per source a Point feature and, when its 95 % region is
bounded, a Polygon feature of the ellipse (`ELLIPSE_POINTS` vertices, closed, counter-clockwise
as RFC 7946 §3.1.6 asks of exterior rings), both with the same properties; the feature's
`kind` says which (`source` or `ellipse_95`).
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from services.ground_station.recording import Recording
from services.ground_station.sources import (
    GROSS,
    ChannelResult,
    EstimateOptions,
    SourceInputs,
    estimate_all,
    measurement_channels,
    reported_channels,
    reported_entries,
    usable,
)
from shared.geo import Datum
from shared.mapping.rate_map import Samples, is_sensor_kind

KML_NS = "http://www.opengis.net/kml/2.2"
COORD_DECIMALS = 8
ELLIPSE_POINTS = 72
FINAL_CELL_M = 0.2
FINAL_MAX_BINS = 20_000
REQUIRED_PROPERTIES = (
    "nuclide",
    "strength_cps_at_1m",
    "strength_unc",
    "activity_MBq",
    "dose_uSv_h_at_1m",
    "channel",
)


@dataclass(frozen=True)
class SourceOptions:
    """What the final estimate knows beyond the recording."""

    estimate: EstimateOptions = field(default_factory=EstimateOptions)
    counts_per_photon: Callable[[float, tuple[float, float] | None], float] | None = None
    """The CZT's response (activity, dose, gross strength from a photopeak channel)."""


@dataclass(frozen=True)
class FinalSources:
    """The final estimate: every channel's result and the reported entries."""

    results: list[ChannelResult]
    entries: list[dict[str, Any]]
    reported: list[str]

    def status(self) -> dict[str, str]:
        return {r.spec.name: r.estimate.status for r in self.results}

    def messages(self) -> dict[str, str]:
        return {r.spec.name: r.estimate.message for r in self.results}


def final_sources(recording: Recording, options: SourceOptions) -> FinalSources:
    """The estimate of every channel on the whole mission, and what the products report."""
    from services.ground_station.live_sources import specs_for

    inputs = SourceInputs(FINAL_CELL_M, FINAL_MAX_BINS)
    for m in recording.sorted_fused():
        inputs.add(m)
    identified = recording.identified
    specs = specs_for(inputs, identified, options.counts_per_photon)
    starts = brain_starts(recording)
    results = estimate_all(specs, inputs.snapshot(), options.estimate, starts)
    return FinalSources(
        results, reported_entries(results, identified), reported_channels(results, identified)
    )


def brain_starts(recording: Recording) -> list[tuple[float, float]]:
    """The brain's last source estimate, as a start for the fit."""
    for state in reversed(recording.swarm):
        if state.source is not None:
            return [(state.source.east_m, state.source.north_m)]
    return []


def ellipse_enu(entry: dict[str, Any], n: int = ELLIPSE_POINTS) -> np.ndarray | None:
    """(n + 1, 2) closed ENU ring of the 95 % ellipse, counter-clockwise; None if unbounded."""
    e = entry["ellipse_95"]
    if e["major_m"] is None or e["minor_m"] is None:
        return None
    phi = np.linspace(0.0, 2.0 * math.pi, n + 1)
    phi[-1] = 0.0  # the ring closes on exactly its first point
    theta = math.radians(e["angle_deg"])
    a, b = e["major_m"], e["minor_m"]
    east = entry["east_m"] + a * np.cos(theta) * np.cos(phi) - b * np.sin(theta) * np.sin(phi)
    north = entry["north_m"] + a * np.sin(theta) * np.cos(phi) + b * np.cos(theta) * np.sin(phi)
    return np.column_stack([east, north])


def _lonlat(datum: Datum, enu: np.ndarray) -> list[list[float]]:
    lat, lon, _ = datum.from_enu(np.column_stack([enu, np.zeros(len(enu))]))
    return [
        [round(float(x), COORD_DECIMALS), round(float(y), COORD_DECIMALS)]
        for x, y in zip(np.atleast_1d(lon), np.atleast_1d(lat), strict=True)
    ]


def properties(entry: dict[str, Any], index: int, mission_id: str) -> dict[str, Any]:
    """A source's feature properties: the contract's six, then position and region."""
    e = entry["ellipse_95"]
    out = {k: entry[k] for k in REQUIRED_PROPERTIES}
    out.update(
        source_index=index,
        east_m=entry["east_m"],
        north_m=entry["north_m"],
        ellipse_major_m=e["major_m"],
        ellipse_minor_m=e["minor_m"],
        ellipse_angle_deg=e["angle_deg"],
        open=entry["open"],
        flags=entry["flags"],
        channel_strength_cps_at_1m=entry["channel_strength_cps_at_1m"],
        position_channel=entry.get("position_channel", entry["channel"]),
        mission_id=mission_id,
    )
    return out


def sources_geojson(
    datum: Datum, entries: Sequence[dict[str, Any]], mission_id: str
) -> dict[str, Any]:
    """RFC 7946 FeatureCollection: a Point per source, a Polygon per bounded 95 % ellipse."""
    features = []
    for k, entry in enumerate(entries):
        props = properties(entry, k, mission_id)
        point = _lonlat(datum, np.array([[entry["east_m"], entry["north_m"]]]))[0]
        features.append(
            {
                "type": "Feature",
                "geometry": {"type": "Point", "coordinates": point},
                "properties": {"kind": "source", **props},
            }
        )
        ring = ellipse_enu(entry)
        if ring is not None:
            features.append(
                {
                    "type": "Feature",
                    "geometry": {"type": "Polygon", "coordinates": [_lonlat(datum, ring)]},
                    "properties": {"kind": "ellipse_95", **props},
                }
            )
    return {"type": "FeatureCollection", "features": features}


def sources_kml(datum: Datum, entries: Sequence[dict[str, Any]], name: str) -> bytes:
    """KML 2.2: per source a Placemark with a Point and its ellipse's Polygon, and its data."""
    ET.register_namespace("", KML_NS)

    def q(tag: str) -> str:
        return f"{{{KML_NS}}}{tag}"

    root = ET.Element(q("kml"))
    doc = ET.SubElement(root, q("Document"))
    ET.SubElement(doc, q("name")).text = name
    style = ET.SubElement(doc, q("Style"), {"id": "source"})
    line = ET.SubElement(style, q("LineStyle"))
    ET.SubElement(line, q("color")).text = "ff00ffff"  # aabbggrr: opaque yellow
    ET.SubElement(line, q("width")).text = "2"
    poly_style = ET.SubElement(style, q("PolyStyle"))
    ET.SubElement(poly_style, q("fill")).text = "0"
    height = datum.alt_m
    for k, entry in enumerate(entries):
        mark = ET.SubElement(doc, q("Placemark"))
        label = entry["nuclide"] or "source (gross)"
        strength = entry["strength_cps_at_1m"]
        ET.SubElement(mark, q("name")).text = f"{label}: {strength:.4g} cps at 1 m"
        ET.SubElement(mark, q("styleUrl")).text = "#source"
        data = ET.SubElement(mark, q("ExtendedData"))
        for key, value in properties(entry, k, "").items():
            if key == "mission_id":
                continue
            item = ET.SubElement(data, q("Data"), {"name": key})
            ET.SubElement(item, q("value")).text = "" if value is None else str(value)
        multi = ET.SubElement(mark, q("MultiGeometry"))
        point = ET.SubElement(multi, q("Point"))
        lon, lat = _lonlat(datum, np.array([[entry["east_m"], entry["north_m"]]]))[0]
        coords = f"{lon:.{COORD_DECIMALS}f},{lat:.{COORD_DECIMALS}f},{height:.3f}"
        ET.SubElement(point, q("coordinates")).text = coords
        ring = ellipse_enu(entry)
        if ring is not None:
            polygon = ET.SubElement(multi, q("Polygon"))
            ET.SubElement(polygon, q("altitudeMode")).text = "clampToGround"
            outer = ET.SubElement(ET.SubElement(polygon, q("outerBoundaryIs")), q("LinearRing"))
            ET.SubElement(outer, q("coordinates")).text = " ".join(
                f"{x:.{COORD_DECIMALS}f},{y:.{COORD_DECIMALS}f},{height:.3f}"
                for x, y in _lonlat(datum, ring)
            )
    ET.indent(root)
    return ET.tostring(root, encoding="utf-8", xml_declaration=True)


def channel_samples(recording: Recording, channel: str) -> Samples:
    """The usable measurements of one estimate channel, for its rate map."""
    rows = []
    kind = "clyc" if channel == "neutron" else "czt"
    for m in recording.sorted_fused():
        if not is_sensor_kind(m.sensor_id, kind) or not usable(m):
            continue
        counts = measurement_channels(m).get(channel)
        if counts is not None:
            rows.append((m.east_m, m.north_m, counts, m.live_time_s))
    table = np.array(rows, dtype=float).reshape(-1, 4)
    return Samples(table[:, 0], table[:, 1], table[:, 2], table[:, 3], channel)


def map_channels(final: FinalSources) -> list[str]:
    """The channels that get their own rate map: every channel but gross (it is `map.png`)."""
    return [r.spec.name for r in final.results if r.spec.name != GROSS]


def sources_rows(entries: Iterable[dict[str, Any]]) -> list[tuple[Any, ...]]:
    """The report's sources table."""
    rows = []
    for entry in entries:
        e = entry["ellipse_95"]
        rows.append(
            (
                entry["nuclide"] or "unknown (gross)",
                entry["channel"],
                round(entry["east_m"], 2),
                round(entry["north_m"], 2),
                entry["strength_cps_at_1m"],
                entry["strength_unc"],
                entry["activity_MBq"],
                entry["dose_uSv_h_at_1m"],
                e["major_m"],
                e["minor_m"],
                round(e["angle_deg"], 1),
                ", ".join(entry["flags"]) or "–",
            )
        )
    return rows


SOURCES_HEADER = [
    "nuclide",
    "channel",
    "east (m)",
    "north (m)",
    "strength (cps at 1 m)",
    "± (1σ)",
    "activity (MBq)",
    "dose rate at 1 m (µSv/h)",
    "95 % major (m)",
    "95 % minor (m)",
    "angle (°)",
    "flags",
]
