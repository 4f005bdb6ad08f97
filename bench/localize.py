"""Speed of the source fit: Levenberg–Marquardt on the exact Hessian vs Nelder–Mead.

10 000 measurements (a lawnmower survey at 0.1 m steps, 0.05 s each) over three Cs-137
sources, Poisson counts drawn from the simulator's field model (shared/radiation_field.py). Both
optimisers minimise the same likelihood (shared.localization.model.nll) of the 3-source model
with fitted background, from the same three start vectors (each source moved 2 m in a random
direction, strengths halved); each keeps the best of its three results. Ours is the
estimator's own multi-start (`fit_from_starts`: the starts race on the survey binned into
0.4 m cells, the winner is polished on all 10 000 measurements, binning included in the time);
Nelder–Mead runs on all measurements from each start. The anchor is
scipy.optimize.minimize(method="Nelder-Mead") in the same process; `ratio` is anchor / ours.
Times are wall clock (`*_ms_p50`); `fit_cpu_ms_p50` is the process CPU time of ours (the
machine may be shared: wall ≥ CPU when other processes hold the cores). `estimate_ms_p50` is
the whole estimator (model selection for K = 1…5, profile-checked
ellipses) on the same data, for information.

Run: python bench/localize.py [--json] [--repeats N]
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import time

import numpy as np
from scipy.optimize import minimize

from shared.localization import Channel, EstimatorConfig, Measurements, estimate_sources
from shared.localization.fit import Bounds, fit_from_starts
from shared.localization.model import Data, nll
from shared.radiation_field import Field, PointSource

TRUTH = ((20.0, 20.0, 1.0e5), (35.0, 28.0, 8.0e4), (26.0, 38.0, 6.0e4))
BACKGROUND_CPS = 2.0
MU = 0.0093


def survey(n: int = 10_000, step_m: float = 0.1) -> tuple[np.ndarray, np.ndarray]:
    """Lanes 5 m apart over 0–60 m east, boustrophedon, truncated to n points."""
    xs, ys = [], []
    row = 2.5
    while sum(x.size for x in xs) < n:
        x = np.arange(0.0, 60.0, step_m)
        xs.append(x if len(xs) % 2 == 0 else x[::-1])
        ys.append(np.full(x.size, row))
        row += 5.0
    return np.concatenate(xs)[:n], np.concatenate(ys)[:n]


def starts(rng: np.random.Generator) -> list[np.ndarray]:
    out = []
    for _ in range(3):
        theta = []
        for e, n, s in TRUTH:
            a = rng.uniform(0, 2 * math.pi)
            theta += [e + 2.0 * math.cos(a), n + 2.0 * math.sin(a), math.log(0.5 * s)]
        out.append(np.array([*theta, math.log(5.0)]))
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--repeats", type=int, default=7)
    args = parser.parse_args()
    rng = np.random.default_rng(11)
    e, n = survey()
    field = Field(
        sources=tuple(PointSource((x, y), s) for x, y, s in TRUTH),
        background_cps=BACKGROUND_CPS,
        air_mu_per_m=MU,
    )
    dt = 0.05
    counts = rng.poisson(field.rate_cps(e, n) * dt).astype(float)
    data = Data(e, n, np.zeros(e.size), np.full(e.size, dt), counts)
    channel = Channel(MU)
    bounds = Bounds((-30.0, 90.0), (-30.0, 90.0))
    start_set = starts(rng)

    def ours() -> float:
        race = data.binned(60.0 / EstimatorConfig().race_cells)  # part of the timed fit
        return fit_from_starts(data, race, start_set, 3, channel, None, bounds).nll

    def anchor() -> float:
        best = math.inf
        for s in start_set:
            res = minimize(
                lambda th: nll(data, th, 3, channel, None),
                s,
                method="Nelder-Mead",
                options={"maxiter": 20_000, "maxfev": 20_000, "xatol": 1e-4, "fatol": 1e-6},
            )
            best = min(best, float(res.fun))
        return best

    def timed(fn) -> tuple[float, float]:
        t0 = time.perf_counter()
        c0 = time.process_time()
        value = fn()
        cpu_ms.append((time.process_time() - c0) * 1e3)
        return (time.perf_counter() - t0) * 1e3, value

    cpu_ms: list[float] = []
    ours_ms, anchor_ms, est_ms, ours_cpu = [], [], [], []
    ours_nll = anchor_nll = math.nan
    for r in range(args.repeats):
        ms, ours_nll = timed(ours)
        ours_ms.append(ms)
        ours_cpu.append(cpu_ms[-1])
        if r < max(1, args.repeats // 3):  # Nelder–Mead takes seconds: fewer repeats
            ms, anchor_nll = timed(anchor)
            anchor_ms.append(ms)
        meas = Measurements.from_arrays(e, n, np.full(e.size, dt), counts)
        t0 = time.perf_counter()
        est = estimate_sources(meas, channel, EstimatorConfig())
        est_ms.append((time.perf_counter() - t0) * 1e3)
    fit_p50 = statistics.median(ours_ms)
    anchor_p50 = statistics.median(anchor_ms)
    out = {
        "n_measurements": int(e.size),
        "n_sources": 3,
        "starts": len(start_set),
        "fit_ms_p50": fit_p50,
        "fit_cpu_ms_p50": statistics.median(ours_cpu),
        "anchor_nelder_mead_ms_p50": anchor_p50,
        "ratio": anchor_p50 / fit_p50,
        "fit_nll": ours_nll,
        "anchor_nll": anchor_nll,
        "estimate_ms_p50": statistics.median(est_ms),
        "estimate_sources_found": len(est.sources),
        "repeats": args.repeats,
        "anchor_repeats": len(anchor_ms),
    }
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        for k, v in out.items():
            print(f"{k}: {v:.4g}" if isinstance(v, float) else f"{k}: {v}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
