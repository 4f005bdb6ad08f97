"""Source localization on scenarios nobody tuned for: random layouts of 1–5 sources.

Each trial draws (numpy, seeded by the trial number) K ∈ {1…5} Cs-137 sources at least
`--min-sep-m` apart, strengths log-uniform in 2·10⁴–9·10⁴ cps at 1 m, background 2 cps, and
flies one of two missions in `radswarm sim run`'s simulator:
* `survey`: the sources 8 m inside an 80 × 60 m area, four drones on 5 m lawnmower lanes;
* `contour`: the sources in a 30 × 30 m square 10 m from the start, three drones following the
  400 cps contour for 300 s (whichever loop they meet first), then `--refine-s` of refinement.
The estimator reports the sources; scoring is bench/exp_localize.py's (one-to-one matching
within 5 m). Per K: trials where the count was right, found / true, spurious, position and
strength errors, 95 % coverage.

Run: python bench/exp_random_sources.py [--json] [--trials N] [--min-sep-m D]
                                         [--mode survey|contour] [--refine-s S]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from exp_localize import cell, score_scenario, summarise

from shared.scenario import parse_scenario

AREA_M = (80.0, 60.0)
EDGE_M = 8.0
CONTOUR_BOX_M = ((10.0, 10.0), (40.0, 40.0))


def draw_sources(
    rng: np.random.Generator,
    k: int,
    min_sep_m: float,
    box_m: tuple[tuple[float, float], tuple[float, float]],
) -> list[dict]:
    """K sources in `box_m`, rejection-sampled until every pair is `min_sep_m` apart."""
    (e0, n0), (e1, n1) = box_m
    while True:
        xy = np.column_stack([rng.uniform(e0, e1, k), rng.uniform(n0, n1, k)])
        d = np.hypot(*(xy[:, None, :] - xy[None, :, :]).transpose(2, 0, 1))
        if k == 1 or d[np.triu_indices(k, 1)].min() >= min_sep_m:
            break
    strengths = np.exp(rng.uniform(np.log(2e4), np.log(9e4), k))
    return [
        {"position_m": [float(x), float(y)], "strength_cps_at_1m": float(s)}
        for (x, y), s in zip(xy, strengths, strict=True)
    ]


def trial(index: int, min_sep_m: float, mode: str, refine_s: float) -> dict:
    rng = np.random.default_rng([index, 2026])
    k = int(rng.integers(1, 6))
    if mode == "survey":
        box = ((EDGE_M, EDGE_M), (AREA_M[0] - EDGE_M, AREA_M[1] - EDGE_M))
        mission = {
            "mode": "survey",
            "area_min_m": [0.0, 0.0],
            "area_max_m": list(AREA_M),
            "line_spacing_m": 5.0,
        }
        duration_s, n_uas = 600.0, 4
    else:
        box = CONTOUR_BOX_M
        mission = {"mode": "contour", "contour_cps": 400.0}
        duration_s, n_uas = 300.0, 3
    doc = {
        "seed": index,
        "duration_s": duration_s,
        "field": {"background_cps": 2.0, "sources": draw_sources(rng, k, min_sep_m, box)},
        "swarm": {"n_uas": n_uas, "radius_m": 2.0, "start_center_m": [0.0, 0.0]},
        "mission": {**mission, "refine_s": refine_s},
    }
    return {"k": k, **score_scenario(parse_scenario(doc), Path("."))}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--trials", type=int, default=20)
    parser.add_argument("--min-sep-m", type=float, default=15.0)
    parser.add_argument("--mode", choices=("survey", "contour"), default="survey")
    parser.add_argument("--refine-s", type=float, default=0.0)
    args = parser.parse_args()
    runs = [trial(i, args.min_sep_m, args.mode, args.refine_s) for i in range(args.trials)]
    rows = []
    for k in sorted({r["k"] for r in runs}):
        mine = [r for r in runs if r["k"] == k]
        right = sum(r["found"] == r["true"] and r["spurious"] == 0 for r in mine)
        rows.append({"k": k, "trials": len(mine), "right_count": right, **summarise(str(k), mine)})
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0

    f = cell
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
