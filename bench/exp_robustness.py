"""Robustness: random contour scenarios (not tuned for), per estimator.

Each case draws 1–3 point sources (1e4.3–1e6 cps at 1 m), a contour level giving an equivalent
radius of 8–30 m for the strongest, a start 0.5 R inside to 25 m outside, N = 3–6 members on a
1.5–4 m circle, background 1–5 cps, Poisson counts; duration enough for ~1.2 laps. Reports the
distribution of contour_rel_rmse (target ≤ 3 % single source, ≤ 5 % three sources).
Run: python bench/exp_robustness.py [--json] [--cases N]
"""

from __future__ import annotations

import argparse
import json
import math
import random

import numpy as np
from exp_common import run_table


def case(i: int, estimator: str) -> dict:
    rnd = random.Random(i)
    k = rnd.choice([1, 1, 2, 3])
    srcs = [
        {
            "position_m": [rnd.uniform(20, 60), rnd.uniform(20, 60)],
            "strength_cps_at_1m": 10 ** rnd.uniform(4.3, 6),
        }
        for _ in range(k)
    ]
    strongest = max(s["strength_cps_at_1m"] for s in srcs)
    radius = rnd.uniform(8, 30)
    ang = rnd.uniform(0, 2 * math.pi)
    d0 = radius + rnd.uniform(-radius * 0.5, 25)
    c0 = srcs[0]["position_m"]
    return {
        "seed": i,
        "duration_s": 2 * math.pi * radius * 1.5 / 1.2 + 40 + (k - 1) * 60,
        "field": {"background_cps": rnd.uniform(1, 5), "sources": srcs},
        "swarm": {
            "n_uas": rnd.choice([3, 3, 4, 5, 6]),
            "radius_m": rnd.uniform(1.5, 4),
            "start_center_m": [c0[0] + d0 * math.cos(ang), c0[1] + d0 * math.sin(ang)],
            "estimator": estimator,
        },
        "mission": {"mode": "contour", "contour_cps": strongest / radius**2},
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--cases", type=int, default=40)
    parser.add_argument("--estimators", default="circle,lsq,kalman")
    args = parser.parse_args()
    out = {}
    for est in args.estimators.split(","):
        rel = []
        for i in range(args.cases):
            m, _ = run_table(case(i, est))
            rel.append(m["contour_rel_rmse"] if m["contour_rel_rmse"] is not None else math.inf)
        a = np.array(rel)
        out[est] = {
            "cases": args.cases,
            "median_rel_rmse": float(np.median(a)),
            "p90_rel_rmse": float(np.percentile(a, 90)),
            "max_rel_rmse": float(a.max()),
            "over_3pct": int(np.sum(a > 0.03)),
        }
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        print("| estimator | cases | median rel RMSE | p90 | max | cases > 3 % |")
        print("|---|---|---|---|---|---|")
        for est, r in out.items():
            print(
                f"| {est} | {r['cases']} | {r['median_rel_rmse']:.4f} | {r['p90_rel_rmse']:.4f} "
                f"| {r['max_rel_rmse']:.4f} | {r['over_3pct']} |"
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
