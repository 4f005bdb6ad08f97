"""Source localization on scenarios nobody tuned for: random surveys of 1–5 sources.

Each trial draws (numpy, seeded by the trial number) K ∈ {1…5} Cs-137 sources in an 80 × 60 m
area, at least `--min-sep-m` apart and 8 m inside its edges, strengths log-uniform in
2·10⁴–9·10⁴ cps at 1 m, background 2 cps; four drones fly 5 m lawnmower lanes over it
(`[mission] mode = "survey"`) and `radswarm sim run`'s estimator reports the sources. Scoring is
bench/exp_localize.py's (one-to-one matching within 5 m). Per K: trials where the count was
right, found / true, spurious, position and strength errors, 95 % coverage.

Run: python bench/exp_random_sources.py [--json] [--trials N] [--min-sep-m D]
"""

from __future__ import annotations

import argparse
import json
import statistics
from pathlib import Path

import numpy as np
from exp_localize import score_scenario

from shared.scenario import parse_scenario

AREA_M = (80.0, 60.0)
EDGE_M = 8.0


def draw_sources(rng: np.random.Generator, k: int, min_sep_m: float) -> list[dict]:
    """K sources, rejection-sampled until every pair is at least `min_sep_m` apart."""
    while True:
        xy = np.column_stack(
            [rng.uniform(EDGE_M, AREA_M[0] - EDGE_M, k), rng.uniform(EDGE_M, AREA_M[1] - EDGE_M, k)]
        )
        d = np.hypot(*(xy[:, None, :] - xy[None, :, :]).transpose(2, 0, 1))
        if k == 1 or d[np.triu_indices(k, 1)].min() >= min_sep_m:
            break
    strengths = np.exp(rng.uniform(np.log(2e4), np.log(9e4), k))
    return [
        {"position_m": [float(x), float(y)], "strength_cps_at_1m": float(s)}
        for (x, y), s in zip(xy, strengths, strict=True)
    ]


def trial(index: int, min_sep_m: float) -> dict:
    rng = np.random.default_rng([index, 2026])
    k = int(rng.integers(1, 6))
    doc = {
        "seed": index,
        "duration_s": 600.0,
        "field": {"background_cps": 2.0, "sources": draw_sources(rng, k, min_sep_m)},
        "swarm": {"n_uas": 4, "radius_m": 2.0, "start_center_m": [0.0, 0.0]},
        "mission": {
            "mode": "survey",
            "area_min_m": [0.0, 0.0],
            "area_max_m": list(AREA_M),
            "line_spacing_m": 5.0,
        },
    }
    return {"k": k, **score_scenario(parse_scenario(doc), Path("."))}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--trials", type=int, default=20)
    parser.add_argument("--min-sep-m", type=float, default=15.0)
    args = parser.parse_args()
    runs = [trial(i, args.min_sep_m) for i in range(args.trials)]
    rows = []
    for k in sorted({r["k"] for r in runs}):
        mine = [r for r in runs if r["k"] == k]
        pos = [e for r in mine for e in r["pos_err_m"]]
        st = [e for r in mine for e in r["strength_err"]]
        cov = [c for r in mine for c in r["covered"]]
        rows.append(
            {
                "k": k,
                "trials": len(mine),
                "right_count": sum(r["found"] == r["true"] and r["spurious"] == 0 for r in mine),
                "found": sum(r["found"] for r in mine),
                "true_total": sum(r["true"] for r in mine),
                "spurious": sum(r["spurious"] for r in mine),
                "pos_err_m_median": statistics.median(pos) if pos else None,
                "pos_err_m_max": max(pos) if pos else None,
                "strength_err_median": statistics.median(st) if st else None,
                "strength_err_max": max(st) if st else None,
                "coverage_95": sum(cov) / len(cov) if cov else None,
            }
        )
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0

    def f(v: float | None, pct: bool = False) -> str:
        return "–" if v is None else (f"{100 * v:.1f} %" if pct else f"{v:.2f}")

    print(
        "| sources | trials | right count | found / true | spurious | position error median / "
        "max (m) | strength error median / max | in 95 % ellipse |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(
            f"| {r['k']} | {r['trials']} | {r['right_count']} | {r['found']} / {r['true_total']} | "
            f"{r['spurious']} | {f(r['pos_err_m_median'])} / {f(r['pos_err_m_max'])} | "
            f"{f(r['strength_err_median'], True)} / {f(r['strength_err_max'], True)} | "
            f"{f(r['coverage_95'], True)} |"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
