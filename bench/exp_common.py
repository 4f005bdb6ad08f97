"""Shared helpers of the experiment scripts: run a shipped scenario with overrides."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

SCENARIOS = ROOT / "services" / "sim" / "scenarios"


def load_table(name: str) -> dict[str, Any]:
    import tomllib

    return tomllib.loads((SCENARIOS / f"{name}.toml").read_text(encoding="utf-8"))


def run_table(table: dict[str, Any], base_dir: Path = SCENARIOS) -> tuple[dict[str, Any], Any]:
    """Run a scenario table; returns (metrics, SimResult)."""
    from services.sim.runner import run
    from shared.mission_outputs import compute_metrics
    from shared.scenario import build_field, controller_config, parse_scenario

    scenario = parse_scenario(table)
    field = build_field(scenario, base_dir)
    result = run(scenario, field, controller_config(scenario))
    return compute_metrics(scenario, field, result, result.decisions, result.wall_s), (
        scenario,
        field,
        result,
    )


def run_named(name: str, seed: int | None = None, **sections: dict[str, Any]):
    """Run shipped scenario `name` with `seed` and per-section key overrides."""
    table = load_table(name)
    if seed is not None:
        table["seed"] = seed
    for section, values in sections.items():
        if isinstance(values, dict):
            table.setdefault(section, {}).update(values)
        else:
            table[section] = values
    return run_table(table)


def plot_run(
    name: str,
    out: Path,
    seed: int | None = None,
    title: str | None = None,
    **sections: dict[str, Any],
) -> dict[str, Any]:
    from shared.mission_outputs import write_plot

    metrics, (scenario, field, result) = run_named(name, seed, **sections)
    out.parent.mkdir(parents=True, exist_ok=True)
    write_plot(out, scenario, field, result, title or name)
    return metrics


def median(values: list[float]) -> float:
    import statistics

    vals = [v for v in values if v is not None]
    return statistics.median(vals) if vals else float("nan")


def markdown_summary(rows: list[dict[str, Any]], key: str) -> str:
    """Median of each numeric column per value of `key`, as a markdown table."""
    groups: dict[Any, list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault(r[key], []).append(r)
    cols = [c for c in rows[0] if c not in (key, "seed") and isinstance(rows[0][c], (int, float))]
    lines = [
        f"| {key} | n | " + " | ".join(f"median {c}" for c in cols) + " |",
        "|---|---|" + "---|" * len(cols),
    ]
    for k, rs in groups.items():
        lines.append(
            f"| {k} | {len(rs)} | "
            + " | ".join(f"{median([r[c] for r in rs]):.4g}" for c in cols)
            + " |"
        )
    return "\n".join(lines)


METRIC_KEYS = (
    "time_to_contour_s",
    "contour_rmse_m",
    "contour_rel_rmse",
    "contour_max_error_m",
    "path_length_m_mean",
    "center_path_length_m",
)


def sweep(
    name: str, seeds: int, variants: dict[str, dict[str, dict[str, Any]]], keys=METRIC_KEYS
) -> list[dict[str, Any]]:
    """Run scenario `name` for each variant (label → section overrides) and seed 0..seeds-1."""
    rows = []
    for label, sections in variants.items():
        for seed in range(seeds):
            m, _ = run_named(name, seed=seed, **sections)
            rows.append({"variant": label, "seed": seed, **{k: m.get(k) for k in keys}})
    return rows


ESTIMATORS = {
    "circle (seed)": {"swarm": {"estimator": "circle"}},
    "lsq": {"swarm": {"estimator": "lsq"}},
    "kalman": {"swarm": {"estimator": "kalman"}},
}


def report(rows: list[dict[str, Any]], as_json: bool, key: str = "variant") -> None:
    import json

    if as_json:
        print(json.dumps(rows, indent=2))
    else:
        print(markdown_summary(rows, key))
