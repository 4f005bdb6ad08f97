"""Seed Fig. 7: gradient direction error against source distance and against N.

A formation of N members evenly on a circle of radius r, at distance d from a point source
(1/R², air), in random orientations. Direction error of the circle estimate (equal to the LSQ
plane fit on a perfect circle) of ∇T (the seed's linear readings) and of ∇ln T (ours), noise-
free (the estimator's own bias: the field is not linear over the formation) and with Poisson
counts in a 1 s window for a 1 Ci Cs-137 source seen by a 1 cm³ CZT (~800 cps at 10 m).

Run: python bench/exp_gradient.py [--json] [--trials N]
"""

from __future__ import annotations

import argparse
import json
import math

import numpy as np
from exp_common import ROOT

S_CPS_AT_1M = 800 * 100 * math.exp(0.093)  # 800 cps at 10 m
MU = 0.0093
BACKGROUND = 3.0


def direction_errors_deg(d_m, n, r_m, trials, rng, counts_window_s=None, log_space=True):
    """Errors (deg) of the estimated gradient direction at the formation centre."""
    from shared.swarm.gradient import circle_gradient

    out = []
    for _ in range(trials):
        phase = rng.uniform(0, 2 * math.pi)
        offs = [
            (
                r_m * math.cos(phase + 2 * math.pi * k / n),
                r_m * math.sin(phase + 2 * math.pi * k / n),
            )
            for k in range(n)
        ]
        # source on the -x axis at distance d from the centre: true gradient points to -x
        rates = []
        for ox, oy in offs:
            dist = max(math.hypot(ox + d_m, oy), 0.1)
            rates.append(S_CPS_AT_1M * math.exp(-MU * dist) / dist**2 + BACKGROUND)
        if counts_window_s is not None:
            rates = [(rng.poisson(lam * counts_window_s) + 0.5) / counts_window_s for lam in rates]
        values = [math.log(v) for v in rates] if log_space else rates
        gx, gy = circle_gradient(values, offs, r_m)
        err = abs(math.degrees(math.atan2(gy, gx) - math.pi))
        out.append(min(err % 360, 360 - err % 360))
    return np.array(out)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print JSON instead of markdown")
    parser.add_argument("--trials", type=int, default=400)
    args = parser.parse_args()
    rng = np.random.default_rng(7)
    distances = [0.7, 1.0, 2.0, 3.0, 5.0, 10.0, 20.0, 30.0, 50.0]
    rows = []
    for d in distances:
        for r in (1.0, 2.0):
            lin = direction_errors_deg(d, 3, r, args.trials, rng, None, log_space=False)
            log = direction_errors_deg(d, 3, r, args.trials, rng, None, log_space=True)
            noisy = direction_errors_deg(d, 3, r, args.trials, rng, 1.0, log_space=True)
            rows.append(
                {
                    "d_m": d,
                    "r_m": r,
                    "n": 3,
                    "max_bias_linear_deg": float(lin.max()),
                    "max_bias_log_deg": float(log.max()),
                    "median_poisson_1s_deg": float(np.median(noisy)),
                    "p90_poisson_1s_deg": float(np.percentile(noisy, 90)),
                }
            )
    by_n = []
    for n in (3, 4, 5, 6, 8):
        for d in (2.0, 10.0, 30.0):
            lin = direction_errors_deg(d, n, 2.0, args.trials, rng, None, log_space=False)
            noisy = direction_errors_deg(d, n, 2.0, args.trials, rng, 1.0, log_space=True)
            by_n.append(
                {
                    "n": n,
                    "d_m": d,
                    "r_m": 2.0,
                    "max_bias_linear_deg": float(lin.max()),
                    "median_poisson_1s_deg": float(np.median(noisy)),
                }
            )
    _plot(rows, by_n)
    if args.json:
        print(json.dumps({"by_distance": rows, "by_n": by_n}, indent=2))
        return 0
    _table(
        [
            "d (m)",
            "r (m)",
            "max bias, T (deg)",
            "max bias, ln T (deg)",
            "median, Poisson 1 s (deg)",
            "p90 (deg)",
        ],
        [
            [
                x["d_m"],
                x["r_m"],
                x["max_bias_linear_deg"],
                x["max_bias_log_deg"],
                x["median_poisson_1s_deg"],
                x["p90_poisson_1s_deg"],
            ]
            for x in rows
        ],
    )
    print()
    _table(
        ["N", "d (m)", "max bias, T (deg)", "median, Poisson 1 s (deg)"],
        [[x["n"], x["d_m"], x["max_bias_linear_deg"], x["median_poisson_1s_deg"]] for x in by_n],
    )
    return 0


def _table(header, rows):
    print("| " + " | ".join(header) + " |")
    print("|" + "---|" * len(header))
    for row in rows:
        cells = [f"{v:.1f}" if isinstance(v, float) else str(v) for v in row]
        print("| " + " | ".join(cells) + " |")


def _plot(rows, by_n):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4))
    for r in (1.0, 2.0):
        sel = [x for x in rows if x["r_m"] == r]
        d = [x["d_m"] for x in sel]
        a.plot(d, [x["max_bias_linear_deg"] for x in sel], "o-", label=f"bias, T, r={r} m")
        a.plot(d, [x["max_bias_log_deg"] for x in sel], "s--", label=f"bias, ln T, r={r} m")
        a.plot(
            d, [x["median_poisson_1s_deg"] for x in sel], "^:", label=f"median Poisson 1 s, r={r} m"
        )
    a.set_xscale("log")
    a.set_xlabel("source distance from centre (m)")
    a.set_ylabel("direction error (deg)")
    a.set_title("Fig. 7b: error vs distance (N = 3)")
    a.legend(fontsize=7)
    for d in (2.0, 10.0, 30.0):
        sel = [x for x in by_n if x["d_m"] == d]
        b.plot(
            [x["n"] for x in sel],
            [x["max_bias_linear_deg"] for x in sel],
            "o-",
            label=f"bias, d={d} m",
        )
        b.plot(
            [x["n"] for x in sel],
            [x["median_poisson_1s_deg"] for x in sel],
            "^:",
            label=f"Poisson, d={d} m",
        )
    b.set_xlabel("N (members)")
    b.set_ylabel("direction error (deg)")
    b.set_title("Fig. 7c: error vs N (r = 2 m)")
    b.legend(fontsize=7)
    fig.tight_layout()
    out = ROOT / "docs/img/exp_gradient.png"
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=100)


if __name__ == "__main__":
    raise SystemExit(main())
