"""The mission products written at the end of a mission.

- `track.csv`: the columns of `radswarm sim run`, from the recorded nav fixes;
- `measurements.csv`: one row per fused measurement;
- `metrics.json`: as `radswarm sim run` (with the true field when the mission was simulated:
  `--scenario`), plus the recording's own numbers (fused measurements held and lost);
- `plot.png`: the field (in simulation), the true contour and the recorded paths.
"""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from services.ground_station.recording import Recording
from services.ground_station.track import track_from_fixes, write_measurements
from services.sim.runner import SimResult

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class ProductOptions:
    """What the products may use beyond the recording: the simulated truth, when there is one."""

    scenario_path: Path | None = None


def write_products(
    recording: Recording, out_dir: Path, options: ProductOptions, *, lost: int
) -> dict[str, Any]:
    """Write every product into `out_dir`; returns the metrics."""
    from services.sim.metrics import path_lengths_m
    from services.sim.output import compute_metrics, write_metrics, write_plot, write_track
    from services.sim.scenario import build_field, load_scenario

    out_dir.mkdir(parents=True, exist_ok=True)
    rows = write_measurements(out_dir / "measurements.csv", recording)
    metrics: dict[str, Any] = {
        "fused_measurements": rows,
        "fused_lost": lost,
        "fused_duplicates": recording.duplicates,
        "uas": sorted(recording.fixes),
    }
    try:
        result, t0_ns = track_from_fixes(recording)
    except ValueError as error:
        log.warning("no track", extra={"fields": {"reason": str(error)}})
        write_metrics(out_dir / "metrics.json", metrics)
        return metrics
    write_track(out_dir / "track.csv", result)
    metrics["t0_ns"] = t0_ns
    if options.scenario_path is not None:
        scenario, base_dir = load_scenario(options.scenario_path)
        field = build_field(scenario, base_dir)
        metrics = {**compute_metrics(scenario, field, _present(result)), **metrics}
        metrics.pop("sim_wall_s", None)
        metrics.pop("realtime_factor", None)
        metrics["duration_s"] = float(result.t_s[-1])
        source = _source_estimate(recording)
        if source is not None:
            metrics["source_estimate_m"] = list(source)
        write_plot(out_dir / "plot.png", scenario, field, result, "radswarm demo (mesh)")
    else:
        metrics["path_length_m"] = [float(v) for v in path_lengths_m(result.members_m)]
    write_metrics(out_dir / "metrics.json", metrics)
    (out_dir / "products.json").write_text(
        json.dumps(sorted(p.name for p in out_dir.iterdir() if p.is_file()), indent=2) + "\n"
    )
    return metrics


def _present(result: SimResult) -> SimResult:
    """Trim leading and trailing rows where no drone has a position.

    Time 0 is then the first recorded fix, a few seconds after the world started: for a
    moving source the field is evaluated that much early (documented in docs/fleet.md).
    """
    centers = result.centers_m
    ok = np.all(np.isfinite(centers), axis=1)
    if not ok.any():
        return result
    first, last = int(np.argmax(ok)), len(ok) - int(np.argmax(ok[::-1]))
    return SimResult(
        t_s=result.t_s[first:last] - result.t_s[first],
        members_m=result.members_m[first:last],
        ids=result.ids,
    )


def _source_estimate(recording: Recording) -> tuple[float, float] | None:
    for state in reversed(recording.swarm):
        if state.source is not None:
            return (state.source.east_m, state.source.north_m)
    return None
