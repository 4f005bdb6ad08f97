"""Source localization in the fast simulator: errors, coverage, vs the map-maximum estimate.

For each scenario and seed (the scenario's seed + k), `radswarm sim run`'s metrics are
computed and the estimated sources matched one-to-one to the true ones (same nuclide when the
estimate has one; optimal assignment, a match farther than 5 m counts as missed + spurious).
Per scenario: sources found / true, spurious, position error (median, max), strength error
(median, max of |S/S_true − 1|), the fraction of sources inside their 95 % ellipse, and the
map-maximum estimate (the centre of the highest-rate 1 m cell of the gross counts with ≥ 0.5 s
of live time, what a rate map's maximum gives) against the nearest true source.

Run: python bench/exp_localize.py [--json] [--seeds N] [--scenario NAME ...]
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
from collections.abc import Callable
from pathlib import Path

import msgspec
import numpy as np
from scipy.optimize import linear_sum_assignment

from services.sim.localize import sim_metrics
from services.sim.runner import run
from shared.scenario import Scenario, build_field, controller_config, load_scenario

SCENARIOS = (
    "cs137_contour",
    "cs137_seek",
    "three_sources",
    "five_sources_survey",
    "building_source",
    "two_nuclides",
)
MATCH_M = 5.0
SHIPPED = Path(__file__).resolve().parent.parent / "services" / "sim" / "scenarios"


def inside(entry: dict, truth: tuple[float, float]) -> bool:
    ell = entry["ellipse_95"]
    if ell["major_m"] is None or ell["minor_m"] is None:
        return True  # unbounded: the region is the whole plane
    a = math.radians(ell["angle_deg"])
    de, dn = truth[0] - entry["east_m"], truth[1] - entry["north_m"]
    u = de * math.cos(a) + dn * math.sin(a)
    v = -de * math.sin(a) + dn * math.cos(a)
    return (u / max(ell["major_m"], 1e-12)) ** 2 + (v / max(ell["minor_m"], 1e-12)) ** 2 <= 1


def map_maximum(result) -> tuple[float, float] | None:
    log = result.log
    pos = log.positions_m.reshape(-1, 2)
    ok = log.alive.ravel()
    counts = log.counts["gross"].ravel()[ok]
    pos = pos[ok]
    cells = np.floor(pos).astype(np.int64)
    keys, inv = np.unique(cells, axis=0, return_inverse=True)
    inv = inv.ravel()
    live = np.bincount(inv, minlength=len(keys)) * log.dt_s
    rate = np.bincount(inv, counts, len(keys)) / np.maximum(live, 1e-9)
    rate[live < 0.5] = -1.0
    best = int(np.argmax(rate))
    return float(keys[best, 0] + 0.5), float(keys[best, 1] + 0.5)


def score(
    name: str, seed_offset: int, adjust: Callable[[Scenario], Scenario] | None = None
) -> dict:
    """One seed of a shipped scenario (`adjust` may change it, e.g. its mission), scored."""
    scenario, base = load_scenario(SHIPPED / f"{name}.toml")
    scenario = msgspec.structs.replace(scenario, seed=scenario.seed + seed_offset)
    if adjust is not None:
        scenario = adjust(scenario)
    return score_scenario(scenario, base)


def score_scenario(scenario: Scenario, base: Path) -> dict:
    """Fly `scenario` in the fast simulator and score its source estimates against its truth."""
    field = build_field(scenario, base)
    result = run(scenario, field, controller_config(scenario))
    m = sim_metrics(scenario, field, result)
    truth = [(s.position_m, s.strength_cps_at_1m, s.nuclide) for s in field.sources]
    est = m["sources_estimated"]
    cost = np.full((len(truth), len(est)), 1e9)
    for i, (p, _, nuc) in enumerate(truth):
        for j, e in enumerate(est):
            if e["nuclide"] is not None and e["nuclide"] != nuc:
                continue
            d = math.hypot(e["east_m"] - p[0], e["north_m"] - p[1])
            if d <= MATCH_M:
                cost[i, j] = d
    rows, cols = linear_sum_assignment(cost) if est else ([], [])
    pairs = [(i, j) for i, j in zip(rows, cols, strict=True) if cost[i, j] < 1e9]
    pos_err = [cost[i, j] for i, j in pairs]
    str_err = [abs(est[j]["strength_cps_at_1m"] / truth[i][1] - 1.0) for i, j in pairs]
    covered = [inside(est[j], truth[i][0]) for i, j in pairs]
    matched = dict(pairs)
    per_source = [
        {
            "strength_cps_at_1m": truth[i][1],
            "pos_err_m": cost[i, matched[i]] if i in matched else None,
            "strength_err": (
                abs(est[matched[i]]["strength_cps_at_1m"] / truth[i][1] - 1.0)
                if i in matched
                else None
            ),
            "major_m": est[matched[i]]["ellipse_95"]["major_m"] if i in matched else None,
            "covered": inside(est[matched[i]], truth[i][0]) if i in matched else None,
        }
        for i in range(len(truth))
    ]
    mm = map_maximum(result)
    mm_err = min(math.hypot(mm[0] - p[0], mm[1] - p[1]) for p, _, _ in truth)
    return {
        "true": len(truth),
        "found": len(pairs),
        "spurious": len(est) - len(pairs),
        "pos_err_m": pos_err,
        "strength_err": str_err,
        "covered": covered,
        "open": sum(bool(est[j]["open"]) for _, j in pairs),
        "map_max_err_m": mm_err,
        "strongest_err_m": m["source_estimate_error_m"],
        "per_source": per_source,
    }


def summarise(name: str, runs: list[dict]) -> dict:
    pos = [e for r in runs for e in r["pos_err_m"]]
    st = [e for r in runs for e in r["strength_err"]]
    cov = [c for r in runs for c in r["covered"]]
    return {
        "scenario": name,
        "seeds": len(runs),
        "true_per_seed": runs[0]["true"],
        "found": sum(r["found"] for r in runs),
        "true_total": sum(r["true"] for r in runs),
        "spurious": sum(r["spurious"] for r in runs),
        "pos_err_m_median": statistics.median(pos) if pos else None,
        "pos_err_m_max": max(pos) if pos else None,
        "strength_err_median": statistics.median(st) if st else None,
        "strength_err_max": max(st) if st else None,
        "coverage_95": sum(cov) / len(cov) if cov else None,
        "open": sum(r["open"] for r in runs),
        "map_max_err_m_median": statistics.median(r["map_max_err_m"] for r in runs),
    }


def cell(v: float | None, pct: bool = False) -> str:
    """A table cell: a dash for None, a percentage or two decimals."""
    return "–" if v is None else (f"{100 * v:.1f} %" if pct else f"{v:.2f}")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--scenario", nargs="*", default=list(SCENARIOS))
    args = parser.parse_args()
    rows = [summarise(n, [score(n, k) for k in range(args.seeds)]) for n in args.scenario]
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    print(
        "| scenario | found / true | spurious | position error median / max (m) | "
        "strength error median / max | in 95 % ellipse | open | map maximum error (m) |"
    )
    print("|---|---|---|---|---|---|---|---|")
    f = cell
    for r in rows:
        print(
            f"| {r['scenario']} | {r['found']} / {r['true_total']} | {r['spurious']} | "
            f"{f(r['pos_err_m_median'])} / {f(r['pos_err_m_max'])} | "
            f"{f(r['strength_err_median'], True)} / {f(r['strength_err_max'], True)} | "
            f"{f(r['coverage_95'], True)} | {r['open']} | {f(r['map_max_err_m_median'])} |"
        )  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
