"""A photopeak channel beside another nuclide's source: the continuum fixed or profiled.

On ROI counts drawn through the emulators' detector physics (`tests/roi_survey.py`:
GR1 response, Poisson channels, the sensor's side-window continuum and its variance) over the
`two_nuclides` survey (70 × 40 m, lanes 5 m apart), the `cs137_662` channel is fitted twice
per seed: with the continuum as a known offset (`fixed`) and profiled as an on/off
measurement (`profiled`, docs/localization.md §1). Three cases:

* `co60_alone`: a Co-60 source only (1e5 cps at 1 m at (50, 30)); a `Cs137` source held at
  the Co-60 position, strength free: its strength (cps at 1 m) and 2ΔL, the fitted background,
  and the spurious sources the full estimate reports;
* `pair`: Cs-137 at (20, 30) and Co-60 at (50, 30), 1e5 each: sources found, spurious
  (farther than 1 m from the Cs-137 source), the Cs-137 position error;
* `pair_weak`: the pair and a weak Cs-137 source of 1.5e3 at (44, 31.5), 6 m from the Co-60
  one: whether it is found within 1 m, its significance, spurious.

Run: python bench/exp_continuum.py [--json] [--seeds N]
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
from typing import Any

import exp_common  # noqa: F401 — puts the repository on sys.path
import numpy as np

from shared.localization import Channel, EstimatorConfig, Measurements, estimate_sources
from shared.localization.air import mu_per_m
from shared.localization.continuum import median_ratio
from shared.localization.fit import Bounds, maximize_likelihood
from shared.localization.model import Data
from tests.roi_survey import RoiSurvey, draw_survey, lanes

ROI = "cs137_662"
MU = mu_per_m(661.657)
CS, CO, WEAK = (20.0, 30.0), (50.0, 30.0), (44.0, 31.5)
CASES = {
    "co60_alone": [("Co60", CO, 1e5)],
    "pair": [("Cs137", CS, 1e5), ("Co60", CO, 1e5)],
    "pair_weak": [("Cs137", CS, 1e5), ("Co60", CO, 1e5), ("Cs137", WEAK, 1.5e3)],
}
ARMS = ("fixed", "profiled")


def _arrays(s: RoiSurvey, arm: str) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    var = s.continuum_var[ROI] if arm == "profiled" else None
    return s.counts[ROI], s.continuum[ROI], var


def _estimate(s: RoiSurvey, arm: str):
    y, o, v = _arrays(s, arm)
    meas = Measurements.from_arrays(
        s.east_m, s.north_m, s.live_time_s, y, offset_counts=o, offset_var_counts=v
    )
    return estimate_sources(meas, Channel(MU), EstimatorConfig(k_max=4))


def _held_at(s: RoiSurvey, arm: str, at: tuple[float, float]) -> dict[str, float]:
    """A source held at `at`, strength and background free: its strength, 2ΔL, background."""
    y, o, v = _arrays(s, arm)
    h = np.zeros_like(y)
    data = Data(s.east_m, s.north_m, h, s.live_time_s, y, o, v, median_ratio(o, v))
    bounds = Bounds((-100.0, 200.0), (-100.0, 200.0))
    ch = Channel(MU)
    without = maximize_likelihood(data, np.array([math.log(0.5)]), 0, ch, None, bounds)
    theta = np.array([at[0], at[1], math.log(100.0), math.log(0.5)])
    held = maximize_likelihood(
        data, theta, 1, ch, None, bounds, fixed=np.array([True, True, False, False])
    )
    return {
        "strength_cps_at_1m": float(math.exp(held.theta[2])),
        "two_delta_ln_l": max(float(2.0 * (without.nll - held.nll)), 0.0),
        "background_cps": float(math.exp(held.theta[3])),
    }


def _near(est, at, within_m: float) -> list[Any]:
    return [x for x in est.sources if math.hypot(x.east_m - at[0], x.north_m - at[1]) < within_m]


def run(seeds: int) -> list[dict[str, Any]]:
    e, n = lanes((0.0, 10.0), (70.0, 50.0), 5.0)
    rows = []
    for case, sources in CASES.items():
        for seed in range(seeds):
            survey = draw_survey(sources, e, n, seed)
            for arm in ARMS:
                est = _estimate(survey, arm)
                row: dict[str, Any] = {"case": case, "seed": seed, "arm": arm}
                real = {"co60_alone": [], "pair": [CS], "pair_weak": [CS, WEAK]}[case]
                row["spurious"] = sum(
                    1 for x in est.sources if all(not _near_one(x, r, 1.0) for r in real)
                )
                if case == "co60_alone":
                    row.update(_held_at(survey, arm, CO))
                else:
                    cs = _near(est, CS, 1.0)
                    row["cs137_error_m"] = (
                        math.hypot(cs[0].east_m - CS[0], cs[0].north_m - CS[1]) if cs else None
                    )
                if case == "pair_weak":
                    weak = _near(est, WEAK, 1.0)
                    row["weak_found"] = bool(weak)
                    row["weak_significance"] = weak[0].significance if weak else None
                rows.append(row)
    return rows


def _near_one(x: Any, at: tuple[float, float], within_m: float) -> bool:
    return math.hypot(x.east_m - at[0], x.north_m - at[1]) < within_m


def _span(values: list[float], fmt: str = ".1f") -> str:
    if not values:
        return "–"
    lo, hi, mid = min(values), max(values), statistics.median(values)
    return f"{lo:{fmt}}–{hi:{fmt}} (median {mid:{fmt}})"


def table(rows: list[dict[str, Any]]) -> str:
    out = ["| case | arm | seeds with a spurious source | spurious in all | detail |",
           "|---|---|---|---|---|"]  # fmt: skip
    for case in CASES:
        for arm in ARMS:
            r = [x for x in rows if x["case"] == case and x["arm"] == arm]
            with_spurious = sum(1 for x in r if x["spurious"])
            if case == "co60_alone":
                detail = (
                    f"held at Co-60: {_span([x['strength_cps_at_1m'] for x in r])} cps@1m, "
                    f"2ΔL {_span([x['two_delta_ln_l'] for x in r])}, "
                    f"background {_span([x['background_cps'] for x in r], '.2f')} cps"
                )
            else:
                errs = [x["cs137_error_m"] for x in r if x["cs137_error_m"] is not None]
                detail = f"Cs-137 found {len(errs)}/{len(r)}, error {_span(errs, '.3f')} m"
                if case == "pair_weak":
                    sig = [x["weak_significance"] for x in r if x["weak_found"]]
                    detail += f"; weak one found {len(sig)}/{len(r)}, significance {_span(sig)}"
            total = sum(x["spurious"] for x in r)
            out.append(f"| {case} | {arm} | {with_spurious} / {len(r)} | {total} | {detail} |")
    return "\n".join(out)


def main() -> int:
    parser = argparse.ArgumentParser(description=(__doc__ or "").split("\n")[0])
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--seeds", type=int, default=10)
    args = parser.parse_args()
    rows = run(args.seeds)
    print(json.dumps(rows, indent=1) if args.json else table(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
