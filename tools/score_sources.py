"""Score a mission's estimated sources against its scenario's truth.

    python tools/score_sources.py OUT_DIR/metrics.json SCENARIO.toml [--json]

Each true source is matched to the nearest estimated one (`sources_estimated` in metrics.json
of `radswarm demo` or `radswarm sim run`); printed per source: position error (m), strength
error (relative, against the scenario's `strength_cps_at_1m`), whether the truth lies inside
the reported 95 % ellipse, the nuclide; then the estimates matched to no true source
(spurious). Moving sources are scored at t = 0.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any


def inside_ellipse(entry: dict[str, Any], east_m: float, north_m: float) -> bool | None:
    """Whether a point lies in the entry's 95 % ellipse (None when the ellipse is unbounded)."""
    e = entry["ellipse_95"]
    if e["major_m"] is None or e["minor_m"] is None:
        return None
    t = math.radians(e["angle_deg"])
    dx, dy = east_m - entry["east_m"], north_m - entry["north_m"]
    u = dx * math.cos(t) + dy * math.sin(t)
    v = -dx * math.sin(t) + dy * math.cos(t)
    return (u / e["major_m"]) ** 2 + (v / e["minor_m"]) ** 2 <= 1.0


def score(metrics: dict[str, Any], truth: list[dict[str, Any]]) -> dict[str, Any]:
    """Per true source its nearest estimate's errors; the unmatched estimates."""
    estimates = metrics.get("sources_estimated", [])
    rows, used = [], set()
    for k, src in enumerate(truth):
        east, north = src["position_m"]
        if not estimates:
            rows.append({"true_index": k, "found": False})
            continue
        j, best = min(
            enumerate(estimates),
            key=lambda p: math.hypot(p[1]["east_m"] - east, p[1]["north_m"] - north),
        )
        used.add(j)
        rows.append(
            {
                "true_index": k,
                "found": True,
                "true_m": [east, north],
                "estimate_m": [best["east_m"], best["north_m"]],
                "position_error_m": math.hypot(best["east_m"] - east, best["north_m"] - north),
                "strength_error": best["strength_cps_at_1m"] / src["strength_cps_at_1m"] - 1.0,
                "inside_ellipse_95": inside_ellipse(best, east, north),
                "ellipse_95": best["ellipse_95"],
                "nuclide": best["nuclide"],
                "true_nuclide": src.get("nuclide", "Cs137"),
                "channel": best["channel"],
            }
        )
    spurious = [e for j, e in enumerate(estimates) if j not in used]
    return {"sources": rows, "n_estimated": len(estimates), "spurious": spurious}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("metrics", type=Path)
    parser.add_argument("scenario", type=Path)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    import tomllib

    metrics = json.loads(args.metrics.read_text())
    truth = tomllib.loads(args.scenario.read_text()).get("field", {}).get("sources", [])
    result = score(metrics, truth)
    if args.json:
        print(json.dumps(result, indent=2))
        return 0
    for row in result["sources"]:
        if not row["found"]:
            print(f"source {row['true_index']}: not found")
            continue
        print(
            f"source {row['true_index']} at {row['true_m']}: error {row['position_error_m']:.3f} m,"
            f" strength {row['strength_error']:+.1%}, inside 95 %: {row['inside_ellipse_95']},"
            f" nuclide {row['nuclide']} (true {row['true_nuclide']}), channel {row['channel']}"
        )
    print(f"{result['n_estimated']} estimated, {len(result['spurious'])} spurious")
    return 0


if __name__ == "__main__":
    sys.exit(main())
