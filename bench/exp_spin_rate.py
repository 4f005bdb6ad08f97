"""Seed Fig. 12: mean member path length (150 s) against the spin rate, both directions.

Fixed rates 0, ±0.075, ±0.1, ±0.2, ±0.3 rad/s and the adaptive rate (bounded 0.05–0.3 rad/s
from the radius of curvature of the centre's path), cs137_contour with Poisson counts, cruise
speed fixed at 1.3 m/s so only the spin differs. Also plots the adaptive rate over time
(Fig. 12a) from one run.
Run: python bench/exp_spin_rate.py [--json] [--seeds N]
"""

from __future__ import annotations

import argparse

from exp_common import ROOT, report, run_named, sweep

CRUISE = {"cruise_speed_mps": 1.3}
RATES = (0.0, 0.075, -0.075, 0.1, -0.1, 0.2, -0.2, 0.3, -0.3)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print JSON rows instead of markdown")
    parser.add_argument("--seeds", type=int, default=3)
    args = parser.parse_args()
    variants = {
        f"{w:+.3f} rad/s": {"mission": {"spin_rate_radps": w}, "controller": CRUISE} for w in RATES
    }
    variants["adaptive"] = {"controller": CRUISE}
    rows = sweep("cs137_contour", args.seeds, variants)
    _plot(rows)
    report(rows, args.json)
    return 0


def _plot(rows) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    _, (_, _, result) = run_named("cs137_contour", seed=0, controller=CRUISE)
    t = np.array([d.t_s for d in result.decisions])
    w = np.array([d.spin_rate_radps for d in result.decisions])
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4))
    a.plot(t, w)
    a.set_xlabel("t (s)")
    a.set_ylabel("spin rate (rad/s)")
    a.set_title("Fig. 12a: adaptive spin rate (bounds 0.05–0.3)")
    fixed = [r for r in rows if r["variant"] != "adaptive"]
    rates = sorted({float(r["variant"].split()[0]) for r in fixed})
    means = [
        np.mean([r["path_length_m_mean"] for r in fixed if float(r["variant"].split()[0]) == x])
        for x in rates
    ]
    b.plot(rates, means, "o-", label="fixed rate")
    adaptive = np.mean([r["path_length_m_mean"] for r in rows if r["variant"] == "adaptive"])
    b.axhline(adaptive, color="r", ls="--", label="adaptive")
    b.set_xlabel("spin rate (rad/s)")
    b.set_ylabel("mean member path length in 150 s (m)")
    b.set_title("Fig. 12b: path length vs spin rate")
    b.legend()
    fig.tight_layout()
    fig.savefig(ROOT / "docs/img/exp_spin_rate.png", dpi=100)


if __name__ == "__main__":
    raise SystemExit(main())
