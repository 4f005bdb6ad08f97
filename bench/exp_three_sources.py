"""Seed Fig. 13: contour mapping around three sources (1/R² with air), per estimator.

Run: python bench/exp_three_sources.py [--json] [--seeds N]
"""

from __future__ import annotations

import argparse

from exp_common import ESTIMATORS, ROOT, plot_run, report, sweep


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print JSON rows instead of markdown")
    parser.add_argument("--seeds", type=int, default=5)
    args = parser.parse_args()
    rows = sweep("three_sources", args.seeds, ESTIMATORS)
    plot_run(
        "three_sources",
        ROOT / "docs/img/exp_three_sources.png",
        seed=0,
        title="Fig. 13: three sources, 400 cps contour (lsq)",
    )
    report(rows, args.json)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
