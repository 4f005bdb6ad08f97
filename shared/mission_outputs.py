"""A mission's scored outputs, simulated or flown: metrics.json and plot.png (matplotlib, Agg)."""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from shared.mapping.contours import contour_lines, contour_metrics, evaluation_grid, path_lengths_m
from shared.radiation_field import Field
from shared.scenario import Scenario
from shared.swarm.types import SwarmDecision
from shared.tracks import Track


def compute_metrics(
    scenario: Scenario,
    field: Field,
    result: Track,
    decisions: Sequence[SwarmDecision] = (),
    wall_s: float = 0.0,
    estimates: Mapping[str, Any] | None = None,
    survey: Mapping[str, Any] | None = None,
    refine: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """What metrics.json holds: contour metrics (contour missions), source error (seek).

    `decisions` and `wall_s` are a simulation's controller log and run time; a recorded
    mission has neither (its source estimate and real-time factor are then None).
    `estimates` (`sources_estimated`, strongest first, and per-channel status; see
    docs/localization.md) are merged in, and then the strongest gives `source_estimate_m` /
    `source_estimate_error_m` in every mode; `survey` is a survey's lane progress; `refine`
    the refinement pass (its start `t_start_s` and legs): the contour is scored before it.
    """
    centers = result.centers_m
    lengths = path_lengths_m(result.members_m)
    last = decisions[-1] if decisions else None
    out: dict[str, Any] = {
        "mode": scenario.mission.mode,
        "n_uas": scenario.swarm.n_uas,
        "duration_s": scenario.duration_s,
        "path_length_m_mean": float(np.mean(lengths)),
        "path_length_m": [float(v) for v in lengths],
        "center_path_length_m": float(np.nansum(np.hypot(*np.diff(centers, axis=0).T))),
        "final_center_m": [float(v) for v in centers[-1]],
        "sim_wall_s": wall_s,
        "realtime_factor": float(result.t_s[-1]) / wall_s if wall_s > 0 else None,
        "time_to_contour_s": None,
        "contour_rmse_m": None,
        "contour_rel_rmse": None,
        "source_error_m": None,
        "source_estimate_m": None,
        "source_estimate_error_m": None,
    }
    if scenario.mission.mode == "contour" and scenario.mission.contour_cps is not None:
        out["contour_cps"] = scenario.mission.contour_cps
        flown = (
            slice(None)
            if refine is None
            else slice(int(np.searchsorted(result.t_s, refine["t_start_s"], "right")))
        )
        out.update(
            contour_metrics(field, result.t_s[flown], centers[flown], scenario.mission.contour_cps)
        )
    sources = field.source_positions(float(result.t_s[-1]))
    if scenario.mission.mode == "seek" and sources.size:
        d = np.hypot(*(sources - centers[-1]).T)
        out["source_error_m"] = float(d.min())
        if last is not None and last.source_east_m is not None and last.source_north_m is not None:
            est = np.array([last.source_east_m, last.source_north_m])
            out["source_estimate_m"] = [float(v) for v in est]
            out["source_estimate_error_m"] = float(np.hypot(*(sources - est).T).min())
    if survey is not None:
        out["survey"] = dict(survey)
    if refine is not None:
        out["refine"] = dict(refine)
    if estimates is not None:
        out.update(estimates)
        found = out.get("sources_estimated") or []
        out["source_estimate_m"] = out["source_estimate_error_m"] = None
        if found:
            est = np.array([found[0]["east_m"], found[0]["north_m"]])
            out["source_estimate_m"] = [float(v) for v in est]
            if sources.size:
                out["source_estimate_error_m"] = float(np.hypot(*(sources - est).T).min())
    return out


def write_metrics(path: Path, metrics: dict[str, Any]) -> None:
    clean = {
        k: (None if isinstance(v, float) and not math.isfinite(v) else v)
        for k, v in metrics.items()
    }
    path.write_text(json.dumps(clean, indent=2) + "\n", encoding="utf-8")


def write_plot(path: Path, scenario: Scenario, field: Field, result: Track, title: str) -> None:
    """The field (log colour), the true contour, the centre's path and the members' paths."""
    # Figure + the Agg canvas directly: importing pyplot would double the plotting cost.
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.colors import LogNorm
    from matplotlib.figure import Figure
    from matplotlib.patches import Rectangle

    centers = result.centers_m
    x, y = evaluation_grid(centers, field, 10.0, 300)
    gx, gy = np.meshgrid(x, y)
    t_end = float(result.t_s[-1])
    z = field.rate_cps(gx, gy, t_end)
    fig = Figure(figsize=(7, 6), dpi=100)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    positive = z[z > 0]
    vmin = max(float(positive.min()) if positive.size else 1e-3, 1e-3)
    mesh = ax.imshow(
        np.maximum(z, vmin),
        origin="lower",
        extent=(x[0], x[-1], y[0], y[-1]),
        norm=LogNorm(vmin=vmin, vmax=max(float(z.max()), vmin * 10)),
        cmap="viridis",
        interpolation="nearest",
    )
    fig.colorbar(mesh, ax=ax, label="rate (cps)")
    level = scenario.mission.contour_cps
    if level is not None:
        if not field.static:
            z0 = field.rate_cps(gx, gy, 0.0)
            for line in contour_lines(x, y, z0, level):
                ax.plot(line[:, 0], line[:, 1], "w:", lw=1.2)
        for k, line in enumerate(contour_lines(x, y, z, level)):
            ax.plot(line[:, 0], line[:, 1], "w--", lw=1.5, label="true contour" if k == 0 else None)
    for k in range(result.members_m.shape[1]):
        m = result.members_m[:, k]
        ax.plot(m[:, 0], m[:, 1], lw=0.5, alpha=0.7, label=result.ids[k])
    ax.plot(centers[:, 0], centers[:, 1], "r-", lw=2, label="centre")
    ax.plot(centers[0, 0], centers[0, 1], "ro", ms=5)
    for box in field.obstacles:
        ax.add_patch(
            Rectangle(
                box.min_m,
                box.max_m[0] - box.min_m[0],
                box.max_m[1] - box.min_m[1],
                fill=False,
                ec="k",
                lw=1.5,
                hatch="//",
            )
        )
    for s in field.sources:
        p0, p1 = s.position_m, s.position_at(t_end)
        ax.plot([p0[0], p1[0]], [p0[1], p1[1]], "m-", lw=1)
        ax.plot(p1[0], p1[1], "m*", ms=12)
    ax.set_xlabel("x east (m)")
    ax.set_ylabel("y north (m)")
    ax.set_aspect("equal")
    ax.set_xlim(x[0], x[-1])
    ax.set_ylim(y[0], y[-1])
    ax.set_title(title, fontsize=9)
    ax.legend(loc="upper right", fontsize=7)
    fig.subplots_adjust(left=0.1, right=0.98, bottom=0.08, top=0.95)  # tight_layout costs 0.3 s
    fig.savefig(path)
