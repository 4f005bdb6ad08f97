"""Opaque boxes across the contour: sharp radial shadows (a known weak spot).

One 2×10⁵ cps@1 m source at (25, 25) m, contour 300/500/800 cps, one box of 2–10 m a side
whose centre is 0.3–0.8 of the contour radius from the source (μ 2, 7.5 or 17.8 /m — all
opaque over metres), so its shadow cuts the contour; start opposite the box. 200 s.
Run: python bench/exp_obstacles.py [--json] [--cases N] [--estimator lsq]
"""

from __future__ import annotations

import argparse
import json
import math
import random

import numpy as np
from exp_common import run_table


def case(i: int, estimator: str) -> dict:
    rnd = random.Random(500 + i)
    src = [25.0, 25.0]
    strength = 2e5
    level = rnd.choice([300.0, 500.0, 800.0])
    radius = math.sqrt(strength / level) * 0.85
    a = rnd.uniform(0, 2 * math.pi)
    dist = rnd.uniform(0.3, 0.8) * radius
    w = rnd.uniform(2, 10)
    h = rnd.uniform(2, 10)
    cx, cy = src[0] + dist * math.cos(a), src[1] + dist * math.sin(a)
    return {
        "seed": i,
        "duration_s": 200.0,
        "field": {
            "background_cps": 2.0,
            "sources": [{"position_m": src, "strength_cps_at_1m": strength}],
            "obstacles": [
                {
                    "min_m": [cx - w / 2, cy - h / 2],
                    "max_m": [cx + w / 2, cy + h / 2],
                    "mu_per_m": rnd.choice([17.8, 7.5, 2.0]),
                }
            ],
        },
        "swarm": {
            "n_uas": 3,
            "radius_m": 2.0,
            "start_center_m": [
                src[0] - 1.5 * radius * math.cos(a),
                src[1] - 1.5 * radius * math.sin(a),
            ],
            "estimator": estimator,
        },
        "mission": {"mode": "contour", "contour_cps": level},
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--cases", type=int, default=12)
    parser.add_argument("--estimator", default="lsq")
    args = parser.parse_args()
    rel = []
    for i in range(args.cases):
        m, _ = run_table(case(i, args.estimator))
        rel.append(m["contour_rel_rmse"] if m["contour_rel_rmse"] is not None else math.inf)
    a = np.array(rel)
    out = {
        "cases": args.cases,
        "estimator": args.estimator,
        "median_rel_rmse": float(np.median(a)),
        "max_rel_rmse": float(a.max()),
        "over_8pct": int(np.sum(a > 0.08)),
        "rel_rmse": rel,
    }
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        print("| estimator | cases | median rel RMSE | max | cases > 8 % |")
        print("|---|---|---|---|---|")
        print(
            f"| {args.estimator} | {args.cases} | {out['median_rel_rmse']:.4f} | "
            f"{out['max_rel_rmse']:.4f} | {out['over_8pct']} |"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
