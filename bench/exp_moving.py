"""Seed Fig. 14: a source moving at 0.07 m/s from (10, 40) m towards (40, 10) m, per estimator.

Scored against the contour at the time of each sample (the contour moves with the source).
Run: python bench/exp_moving.py [--json] [--seeds N]
"""

from __future__ import annotations

import argparse

from exp_common import ESTIMATORS, ROOT, plot_run, report, sweep


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print JSON rows instead of markdown")
    parser.add_argument("--seeds", type=int, default=5)
    args = parser.parse_args()
    rows = sweep("moving_source", args.seeds, ESTIMATORS)
    plot_run(
        "moving_source",
        ROOT / "docs/img/exp_moving.png",
        seed=0,
        title="Fig. 14: moving source (dotted: contour at t=0, dashed: at the end)",
    )
    report(rows, args.json)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
