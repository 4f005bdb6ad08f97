"""Seek: random single-source cases; distance of the final centre (and of the estimate).

Each case: one source of 10⁴–10⁶ cps at 1 m, background 1–5 cps, start 15–60 m away,
N = 3–5 members on a 1–4 m circle, 150 s. Target: final centre within 1 m of the source.
Run: python bench/exp_seek.py [--json] [--cases N]
"""

from __future__ import annotations

import argparse
import json
import math
import random

import numpy as np
from exp_common import run_table


def case(i: int) -> tuple[dict, float]:
    """The scenario table and the source's signal at the start (cps)."""
    rnd = random.Random(100 + i)
    src = [rnd.uniform(0, 60), rnd.uniform(0, 60)]
    strength = 10 ** rnd.uniform(4, 6)
    d0 = rnd.uniform(15, 60)
    a = rnd.uniform(0, 2 * math.pi)
    table = {
        "seed": i,
        "duration_s": 150.0,
        "field": {
            "background_cps": rnd.uniform(1, 5),
            "sources": [{"position_m": src, "strength_cps_at_1m": strength}],
        },
        "swarm": {
            "n_uas": rnd.choice([3, 3, 4, 5]),
            "radius_m": rnd.uniform(1, 4),
            "start_center_m": [src[0] + d0 * math.cos(a), src[1] + d0 * math.sin(a)],
        },
        "mission": {"mode": "seek"},
    }
    return table, strength / d0**2


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--cases", type=int, default=20)
    args = parser.parse_args()
    rows = []
    for i in range(args.cases):
        table, signal = case(i)
        m, _ = run_table(table)
        rows.append(
            {
                "case": i,
                "signal_at_start_cps": signal,
                "source_error_m": m["source_error_m"],
                "estimate_error_m": m["source_estimate_error_m"],
            }
        )
    err = np.array([r["source_error_m"] for r in rows])
    summary = {
        "cases": len(rows),
        "median_error_m": float(np.median(err)),
        "within_1m": int(np.sum(err < 1.0)),
        "failures": [r for r in rows if r["source_error_m"] >= 1.0],
    }
    if args.json:
        print(json.dumps({"summary": summary, "rows": rows}, indent=2))
        return 0
    print("| cases | median final error (m) | within 1 m | failures (signal at start, cps) |")
    print("|---|---|---|---|")
    fails = ", ".join(
        f"case {r['case']} ({r['signal_at_start_cps']:.1f})" for r in summary["failures"]
    )
    print(
        f"| {summary['cases']} | {summary['median_error_m']:.4f} | {summary['within_1m']} | "
        f"{fails or '—'} |"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
