"""How far a simulated mission's CZT counts scatter about the scenario's true field.

For a `radswarm demo` run (the world drives the emulated detectors from the scenario's field):
each CZT window of measurements.csv is compared with the counts the true field predicts at its
recorded position over its live time. Printed as one JSON line per run: χ²/n of the Pearson
residuals for the main mission and for the refinement (split at metrics.json's
`refine.t_start_s`), and per bin of expected counts the χ²/n and the relative scatter beyond
Poisson (√(mean (c − μ)² − mean μ) / mean μ). Pure Poisson counts give χ²/n ≈ 1 and no extra
scatter; a rate-proportional extra scatter makes χ²/n grow with the counts per window.

Run: python tools/count_residuals.py SCENARIO.toml OUT_DIR [OUT_DIR ...]
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

import numpy as np

from shared.scenario import ScenarioError, build_field, load_scenario

BINS = ((0, 30), (30, 60), (60, 150), (150, 400), (400, 800), (800, 2000), (2000, 1e12))


def residuals(out: Path, field) -> dict:
    metrics = json.loads((out / "metrics.json").read_text())
    t0_ns = metrics["t0_ns"]
    refine_s = (metrics.get("refine") or {}).get("t_start_s")
    with (out / "measurements.csv").open(newline="") as handle:
        rows = [r for r in csv.DictReader(handle) if r["sensor_id"].startswith("czt")]
    east = np.array([float(r["east_m"]) for r in rows])
    north = np.array([float(r["north_m"]) for r in rows])
    counts = np.array([float(r["gross_counts"]) for r in rows])
    live_s = np.array([float(r["live_time_s"]) for r in rows])
    t_s = (np.array([int(r["t_ns"]) for r in rows]) - t0_ns) / 1e9
    mu = field.rate_cps(east, north, 0.0) * live_s
    z2 = (counts - mu) ** 2 / np.maximum(mu, 1.0)
    split = np.inf if refine_s is None else refine_s
    phases = {}
    for name, sel in (("main", t_s < split), ("refine", t_s >= split)):
        if sel.any():
            phases[name] = {"n": int(sel.sum()), "chi2_per_n": float(z2[sel].mean())}
    bins = []
    for lo, hi in BINS:
        sel = (mu >= lo) & (mu < hi)
        if sel.sum() < 10:
            continue
        extra = max(0.0, float(np.mean((counts[sel] - mu[sel]) ** 2) - np.mean(mu[sel])))
        bins.append({
            "expected_counts": [lo, hi], "n": int(sel.sum()), "chi2_per_n": float(z2[sel].mean()),
            "extra_rel_sd": float(np.sqrt(extra) / np.mean(mu[sel])),
            "measured_over_expected": float(counts[sel].sum() / mu[sel].sum()),
        })  # fmt: skip
    return {"out": str(out), "phases": phases, "bins": bins}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenario", type=Path)
    parser.add_argument("out", type=Path, nargs="+", help="a mission's products directory")
    args = parser.parse_args()
    try:
        scenario, base = load_scenario(args.scenario)
        field = build_field(scenario, base)
    except ScenarioError as error:
        print(f"count_residuals: {error}", file=sys.stderr)
        return 2
    for out in args.out:
        try:
            print(json.dumps(residuals(out, field)))
        except (OSError, ValueError, KeyError) as error:
            print(f"count_residuals: {out}: {error}", file=sys.stderr)
            return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
