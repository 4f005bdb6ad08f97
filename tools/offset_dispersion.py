"""How a photopeak channel's continuum offset behaves in a mission recording: noise, bias, leak.

    python tools/offset_dispersion.py OUT/mission.mcap [--channel Cs137] [--by Co60] [--flat]

For every usable CZT measurement of the recording: the channel's ROI counts y, the continuum
o the sensor estimated from its side windows, and that estimate's variance v (net variance −
counts). The channel is fitted by the estimator (continuum profiled, `continuum.py`); against
that fit's λ, with the measurements within `--exclude-m` of its sources left out, the residual
y − o − λ is grouped by the rate in another channel (`--by`, the nuclide whose Compton
continuum lies under this channel's peak):

- `pearson_fixed`: mean (y − o − λ)² / (o + λ), the dispersion if o were exact (1 if Poisson);
- `pearson_onoff`: mean (y − o − λ)² / (o + λ + v): with the side windows' noise (1 if
  `net_var` is right);
- `bias_of_offset`: Σ (y − o − λ) / Σ o and its 1 σ: the side-window estimate's relative error
  (a curved continuum under a linear estimate would show here).

`leak`: an extra source of this channel fixed at the `--by` channel's strongest source, its
strength free, fitted with the offset taken as known (the fixed-offset Poisson likelihood) and
with the continuum profiled: its strength (counts/s at 1 m) and 2ΔL, what the selection would
see of a spurious source there. Prints JSON.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from services.ground_station.replay import TRACK_TYPES, recording_from_files
from services.ground_station.sources import (
    channel_spec,
    continuum_counts,
    continuum_var_counts,
    roi_channels,
    usable,
)
from shared.localization import Channel, EstimatorConfig, Measurements, estimate_sources
from shared.localization.continuum import median_ratio
from shared.localization.fit import Bounds, maximize_likelihood
from shared.localization.model import Data
from shared.mapping.rate_map import is_sensor_kind

BANDS_CPS = (0.0, 50.0, 200.0, 500.0, 1000.0, 3000.0, math.inf)
COLUMNS = 10
"""east, north, up, live time, then y, o, v of the channel and of the `by` channel."""


def rows(path: Path, channel: str, by: str) -> np.ndarray:
    """One row per usable CZT measurement carrying both channels (`COLUMNS`)."""
    recording, _ = recording_from_files([path], None, TRACK_TYPES)  # type: ignore[arg-type]
    out = []
    for m in recording.sorted_fused():
        if not usable(m) or not is_sensor_kind(m.sensor_id, "czt"):
            continue
        groups = roi_channels(m.rois)
        if channel not in groups or by not in groups:
            continue
        row = [m.east_m, m.north_m, m.up_m, m.live_time_s]
        for rois in (groups[channel], groups[by]):
            row += [sum(r.counts for r in rois), continuum_counts(rois), continuum_var_counts(rois)]
        out.append(row)
    return np.array(out, dtype=float).reshape(-1, COLUMNS)


def fit(
    east: np.ndarray, north: np.ndarray, height: np.ndarray, live: np.ndarray,
    y: np.ndarray, o: np.ndarray, v: np.ndarray | None, mu: float,
):  # fmt: skip
    """The estimator on one channel (continuum profiled when v is given)."""
    meas = Measurements.from_arrays(
        east, north, live, y, up_m=height, offset_counts=o, offset_var_counts=v
    )
    return estimate_sources(meas, Channel(mu), EstimatorConfig(k_max=4, profile_check=False))


def leak(
    data: Data, mu: float, own: list[tuple[float, float, float]], at: tuple[float, float],
    background_cps: float,
) -> dict[str, float]:  # fmt: skip
    """Strength and 2ΔL of an extra source held at `at`, the channel's own sources re-fitted."""
    ch = Channel(mu)
    bounds = Bounds((-1e3, 1e3), (-1e3, 1e3))
    base = [v for e, n, s in own for v in (e, n, math.log(s))]
    ln_b = [math.log(max(background_cps, 1e-3))]
    without = maximize_likelihood(data, np.array(base + ln_b), len(own), ch, None, bounds)
    theta = np.array([*base, at[0], at[1], math.log(10.0), *ln_b])
    fixed = np.zeros(theta.size, bool)
    fixed[3 * len(own) : 3 * len(own) + 2] = True
    with_it = maximize_likelihood(data, theta, len(own) + 1, ch, None, bounds, fixed=fixed)
    return {
        "strength_cps_at_1m": float(math.exp(with_it.theta[3 * len(own) + 2])),
        "two_delta_ln_l": float(2.0 * (without.nll - with_it.nll)),
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=(__doc__ or "").split("\n")[0])
    parser.add_argument("mcap", type=Path)
    parser.add_argument("--channel", default="Cs137")
    parser.add_argument("--by", default="Co60")
    parser.add_argument("--flat", action="store_true", help="sources in the flight plane (sim)")
    parser.add_argument("--exclude-m", type=float, default=10.0)
    args = parser.parse_args()
    a = rows(args.mcap, args.channel, args.by)
    if len(a) < 20:
        print(f"{args.mcap}: {len(a)} measurements with {args.channel} and {args.by}")
        return 1
    east, north, up, live, y, o, v, by_y, by_o, by_v = a.T
    height = np.zeros_like(up) if args.flat else up
    mu = channel_spec(args.channel, [], [], None).air_mu_per_m
    mu_by = channel_spec(args.by, [], [], None).air_mu_per_m
    by_fit = fit(east, north, height, live, by_y, by_o, by_v, mu_by)
    est = fit(east, north, height, live, y, o, v, mu)
    lam = np.full_like(y, est.background_cps or 0.0) * live
    near = np.zeros(y.size, bool)
    for s in est.sources:
        d = np.maximum(np.sqrt((east - s.east_m) ** 2 + (north - s.north_m) ** 2 + height**2), 0.1)
        lam += live * s.strength_cps_at_1m * np.exp(-mu * d) / d**2
        near |= np.hypot(east - s.east_m, north - s.north_m) < args.exclude_m
    m = o + lam
    rate_by = by_y / live
    bands = []
    for lo, hi in itertools.pairwise(BANDS_CPS):
        k = (rate_by >= lo) & (rate_by < hi) & ~near
        if k.sum() < 10:
            continue
        r = y[k] - m[k]
        bands.append(
            {
                "by_rate_cps": [lo, hi if math.isfinite(hi) else None],
                "n": int(k.sum()),
                "offset_mean_counts": float(o[k].mean()),
                "net_var_over_counts": float((v[k] + y[k]).sum() / max(y[k].sum(), 1.0)),
                "pearson_fixed": float(np.mean(r**2 / m[k])),
                "pearson_onoff": float(np.mean(r**2 / (m[k] + v[k]))),
                "bias_of_offset": float(r.sum() / max(o[k].sum(), 1e-9)),
                "bias_of_offset_sd": float(math.sqrt((m[k] + v[k]).sum()) / max(o[k].sum(), 1e-9)),
            }
        )
    out: dict[str, Any] = {"channel": args.channel, "by": args.by, "n": len(a), "bands": bands}
    if by_fit.sources:
        at = (by_fit.sources[0].east_m, by_fit.sources[0].north_m)
        own = [(s.east_m, s.north_m, s.strength_cps_at_1m) for s in est.sources]
        fixed = Data(east, north, height, live, y, o)
        onoff = Data(east, north, height, live, y, o, v, median_ratio(o, v))
        bg = est.background_cps or 1e-3
        out["leak"] = {
            "at_m": at,
            "fixed_offset": leak(fixed, mu, own, at, bg),
            "profiled": leak(onoff, mu, own, at, bg),
        }
    old = fit(east, north, height, live, y, o, None, mu)
    out["sources"] = {
        "profiled": [_source(s) for s in est.sources],
        "fixed_offset": [_source(s) for s in old.sources],
    }
    print(json.dumps(out, indent=1))
    return 0


def _source(s: Any) -> dict[str, float]:
    return {
        "east_m": s.east_m,
        "north_m": s.north_m,
        "strength_cps_at_1m": s.strength_cps_at_1m,
        "significance": s.significance,
    }


if __name__ == "__main__":
    raise SystemExit(main())
