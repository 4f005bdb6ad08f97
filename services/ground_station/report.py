"""The mission report: `map.png` (estimated map, tracks, contours, source) and `report.html`.

The HTML is one self-contained file: inline CSS, no script, no CDN, the map referenced as the
relative `map.png` beside it, so the output directory can be copied or mailed as it is. The
tables come straight from the recording (latest PeakReport and PsdSummary per sensor, CLYC
neutron rates of the fused measurements) and from the mission's metrics.
"""

from __future__ import annotations

import html
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from services.ground_station.recording import Recording
from shared.mapping.rate_map import RateMap, is_sensor_kind


@dataclass(frozen=True)
class MapFigure:
    """What map.png shows besides the estimated map."""

    rate: RateMap
    tracks: dict[str, np.ndarray] = field(default_factory=dict)
    """Per UAS, (k, 2) east/north positions (NaN breaks the line)."""
    estimated_contour: Sequence[np.ndarray] = ()
    true_contour: Sequence[np.ndarray] = ()
    level_cps: float | None = None
    source_m: tuple[float, float] | None = None
    source_label: str = ""
    true_sources_m: np.ndarray | None = None
    sources: Sequence[dict[str, Any]] = ()
    """Estimated sources (`sources_estimated` entries): a × each, and its 95 % ellipse."""
    title: str = ""


def write_map_png(path: Path, figure: MapFigure) -> None:
    """The estimated rate map (log colour) with tracks, contours and the source estimate."""
    # Figure + Agg canvas directly: importing pyplot would double the plotting cost.
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.colors import LogNorm
    from matplotlib.figure import Figure

    rate = figure.rate
    fig = Figure(figsize=(7.5, 6.8), dpi=100)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    z = rate.rate_cps
    finite = z[np.isfinite(z) & (z > 0)]
    if finite.size:
        vmin = max(float(np.percentile(finite, 1)), 1e-3)
        vmax = max(float(finite.max()), vmin * 10)
        half = rate.cell_m / 2
        extent = (
            rate.east_m[0] - half,
            rate.east_m[-1] + half,
            rate.north_m[0] - half,
            rate.north_m[-1] + half,
        )
        mesh = ax.imshow(
            np.ma.masked_invalid(np.maximum(z, vmin)),
            origin="lower",
            extent=extent,
            norm=LogNorm(vmin=vmin, vmax=vmax),
            cmap="viridis",
            interpolation="nearest",
        )
        fig.colorbar(mesh, ax=ax, label=f"estimated {rate.roi} rate (cps)")
    for k, line in enumerate(figure.true_contour):
        ax.plot(line[:, 0], line[:, 1], "w--", lw=1.5, label="true contour" if k == 0 else None)
    for k, line in enumerate(figure.estimated_contour):
        label = f"estimated {figure.level_cps:g} cps contour" if k == 0 else None
        ax.plot(line[:, 0], line[:, 1], "r-", lw=2, label=label)
    for uas, xy in sorted(figure.tracks.items()):
        ax.plot(xy[:, 0], xy[:, 1], lw=0.6, alpha=0.8, label=uas)
    if figure.true_sources_m is not None and len(figure.true_sources_m):
        src = np.asarray(figure.true_sources_m)
        ax.plot(src[:, 0], src[:, 1], "m*", ms=13, label="true source")
    if figure.source_m is not None and not figure.sources:
        ax.plot(*figure.source_m, "rx", ms=11, mew=2.5, label=figure.source_label or "source")
    _draw_sources(ax, figure.sources)
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.set_aspect("equal")
    ax.set_xlim(rate.east_m[0], rate.east_m[-1])
    ax.set_ylim(rate.north_m[0], rate.north_m[-1])
    ax.set_title(figure.title, fontsize=9)
    # below the axes: inside, it would hide part of the map wherever it went
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.09), ncol=4, fontsize=7,
                  facecolor="0.8")  # fmt: skip
    fig.subplots_adjust(left=0.1, right=0.98, bottom=0.2, top=0.95)
    fig.savefig(path)


def _draw_sources(ax: Any, sources: Sequence[dict[str, Any]]) -> None:
    """A × per estimated source, its 95 % ellipse, and its nuclide beside it."""
    from services.ground_station.source_products import ellipse_enu

    for k, entry in enumerate(sources):
        label = "estimated source (95 % ellipse)" if k == 0 else None
        ax.plot(entry["east_m"], entry["north_m"], "rx", ms=11, mew=2.5, label=label)
        ring = ellipse_enu(entry)
        if ring is not None:
            ax.plot(ring[:, 0], ring[:, 1], "r-", lw=1.2)
        ax.annotate(
            entry["nuclide"] or "gross",
            (entry["east_m"], entry["north_m"]),
            xytext=(6, 6),
            textcoords="offset points",
            color="red",
            fontsize=8,
        )


CSS = """
body { font-family: system-ui, sans-serif; margin: 2em auto; max-width: 60em; color: #222; }
h1 { font-size: 1.5em; } h2 { font-size: 1.15em; margin-top: 1.6em; border-bottom: 1px solid #ccc; }
table { border-collapse: collapse; margin: 0.5em 0; font-size: 0.9em; }
th, td { border: 1px solid #ccc; padding: 0.2em 0.6em; text-align: left; }
th { background: #f0f0f0; } td.num { text-align: right; font-variant-numeric: tabular-nums; }
.note { color: #666; font-size: 0.9em; } img { max-width: 100%; border: 1px solid #ccc; }
"""


def _fmt(value: Any) -> str:
    if value is None:
        return "–"
    if isinstance(value, float):
        if not math.isfinite(value):
            return "–"
        return f"{value:.4g}"
    if isinstance(value, list | tuple):
        return ", ".join(_fmt(v) for v in value)
    if isinstance(value, dict):
        return "; ".join(f"{k} {_fmt(v)}" for k, v in value.items()) or "–"
    return str(value)


def _table(header: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    head = "".join(f"<th>{html.escape(h)}</th>" for h in header)
    body = []
    for row in rows:
        cells = []
        for v in row:
            cls = ' class="num"' if isinstance(v, int | float) and not isinstance(v, bool) else ""
            cells.append(f"<td{cls}>{html.escape(_fmt(v))}</td>")
        body.append("<tr>" + "".join(cells) + "</tr>")
    return f"<table><tr>{head}</tr>{''.join(body)}</table>"


def peaks_section(recording: Recording) -> str:
    """Peaks and nuclides per sensor, from the latest PeakReport of each."""
    if not recording.peaks:
        return "<p class='note'>No peak report was recorded.</p>"
    parts = []
    for (uas, sensor), report in sorted(recording.peaks.items()):
        parts.append(
            f"<h3>{html.escape(uas)} / {html.escape(sensor)}</h3>"
            f"<p class='note'>latest window: {report.live_time_s:.1f} s live, "
            f"{report.real_time_s:.1f} s real</p>"
        )
        nuclides = [
            (n.name, n.category, round(n.confidence, 3), [round(e, 1) for e in n.lines_keV])
            for n in report.nuclides
        ]
        parts.append(
            _table(["nuclide", "category", "confidence", "lines (keV)"], nuclides)
            if nuclides
            else "<p>No nuclide identified.</p>"
        )
        peaks = [
            (p.energy_keV, p.fwhm_keV, p.net_area, p.net_area_unc, p.significance)
            for p in report.peaks
        ]
        parts.append(
            _table(["energy (keV)", "FWHM (keV)", "net area", "± (1σ)", "significance"], peaks)
            if peaks
            else "<p>No peak found.</p>"
        )
    return "".join(parts)


def neutron_section(recording: Recording) -> str:
    """CLYC neutron rates (fused measurements: mean, max) and the latest PSD state."""
    rows = []
    fused = {
        (m.uas_id, m.sensor_id) for per_uas in recording.fused.values() for m in per_uas.values()
    }
    sensors = sorted(k for k in fused | set(recording.psd) if is_sensor_kind(k[1], "clyc"))
    if not sensors:
        return "<p class='note'>No CLYC data was recorded.</p>"
    for key in sensors:
        rates = np.array(
            [
                m.neutron_rate_cps
                for m in recording.fused.get(key[0], {}).values()
                if m.sensor_id == key[1]
            ]
        )
        psd = recording.psd.get(key)
        rows.append(
            (
                key[0],
                key[1],
                len(rates),
                float(rates.mean()) if rates.size else None,
                float(rates.max()) if rates.size else None,
                psd.fom if psd else None,
                psd.fom_unc if psd else None,
                psd.neutrons if psd else None,
                psd.gammas if psd else None,
            )
        )
    header = ["UAS", "sensor", "windows", "mean n (cps)", "max n (cps)", "PSD FOM", "FOM ±",
              "neutrons", "gammas"]  # fmt: skip
    return _table(header, rows)


def sources_section(
    sources: Sequence[dict[str, Any]] | None, channel_maps: Sequence[tuple[str, str]]
) -> str:
    """The estimated sources (one row each) and the rate map of every nuclide channel."""
    from services.ground_station.source_products import SOURCES_HEADER, sources_rows

    if sources is None:
        return "<p class='note'>No source estimate (see products_skipped).</p>"
    table = (
        _table(SOURCES_HEADER, sources_rows(sources))
        if sources
        else "<p>No source found in the measurements.</p>"
    )
    maps = "".join(
        f"<h3>{html.escape(name)} channel</h3>"
        f'<img src="{html.escape(path)}" alt="{html.escape(name)} rate map">'
        for name, path in channel_maps
    )
    note = (
        "<p class='note'>Maximum-likelihood fit of point sources to the fused measurements "
        "(docs/localization.md); strengths as CZT gross counts/s at 1 m, ellipses 95 %.</p>"
    )
    return table + note + maps


def dose_section(recording: Recording) -> str:
    """H*(10) dose rate per sensor that carries one (CZT): windows, mean, max, where the max was.

    Rates at flight altitude, from each window's spectrum (docs/dose.md): a survey's worst
    place, not the dose on the ground."""
    per_sensor: dict[tuple[str, str], list] = {}
    for per_uas in recording.fused.values():
        for m in per_uas.values():
            if m.dose_rate_usv_h >= 0.0 and not m.stale:
                per_sensor.setdefault((m.uas_id, m.sensor_id), []).append(m)
    if not per_sensor:
        return "<p class='note'>No dose rate was recorded (no sensor with a dose function).</p>"
    rows = []
    for (uas, sensor), ms in sorted(per_sensor.items()):
        live = sum(m.live_time_s for m in ms)
        mean = sum(m.dose_rate_usv_h * m.live_time_s for m in ms) / live if live > 0 else None
        top = max(ms, key=lambda m: m.dose_rate_usv_h)
        where = f"{top.east_m:.1f}, {top.north_m:.1f}, {top.up_m:.1f}"
        rows.append((uas, sensor, len(ms), mean, top.dose_rate_usv_h, where))
    header = ["UAS", "sensor", "windows", "mean H*(10) (µSv/h)", "max (µSv/h)",
              "max at E, N, U (m)"]  # fmt: skip
    note = (
        "<p class='note'>Ambient dose equivalent rate H*(10) at flight altitude, from each "
        "0.1 s CZT spectrum through the detector's G(E) function (ICRP 74 coefficients); "
        "the max of single windows includes their counting noise.</p>"
    )
    return _table(header, rows) + note


def metrics_section(metrics: dict[str, Any]) -> str:
    rows = [
        (k, v)
        for k, v in metrics.items()
        if not isinstance(v, dict) and not (isinstance(v, list) and v and isinstance(v[0], dict))
    ]
    nested = "".join(
        f"<h3>{html.escape(k)}</h3>" + _table([k, "value"], list(v.items()))
        for k, v in metrics.items()
        if isinstance(v, dict)
    )
    return _table(["metric", "value"], rows) + nested


def report_html(
    *,
    title: str,
    mission_rows: Sequence[tuple[str, Any]],
    map_png: str | None,
    map_note: str,
    recording: Recording,
    metrics: dict[str, Any],
    files: Sequence[str],
    sources: Sequence[dict[str, Any]] | None = None,
    channel_maps: Sequence[tuple[str, str]] = (),
) -> str:
    """The report page (a string of self-contained HTML)."""
    figure = (
        f'<img src="{html.escape(map_png)}" alt="estimated rate map">'
        if map_png
        else "<p class='note'>No map: no usable measurement was recorded.</p>"
    )
    listing = "".join(f'<li><a href="{html.escape(f)}">{html.escape(f)}</a></li>' for f in files)
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{html.escape(title)}</title>
<style>{CSS}</style></head><body>
<h1>{html.escape(title)}</h1>
<section id="mission"><h2>Mission</h2>{_table(["parameter", "value"], mission_rows)}</section>
<section id="map"><h2>Map</h2>{figure}<p class="note">{html.escape(map_note)}</p></section>
<section id="sources"><h2>Sources</h2>{sources_section(sources, channel_maps)}</section>
<section id="peaks"><h2>Peaks and nuclides</h2>{peaks_section(recording)}</section>
<section id="dose"><h2>Dose rate</h2>{dose_section(recording)}</section>
<section id="neutrons"><h2>Neutrons</h2>{neutron_section(recording)}</section>
<section id="metrics"><h2>Mission numbers</h2>{metrics_section(metrics)}</section>
<section id="files"><h2>Files</h2><ul>{listing}</ul></section>
</body></html>
"""
