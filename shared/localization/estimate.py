"""Where are the sources, how many, how strong: the public entry point of the estimator.

Why forward selection with a removal test: K = 1…K_max is fitted in turn, each K started from
the K − 1 optimum plus a new source at the best places the likelihood scan (and the caller's
starts) offer. K is accepted only when (a) BIC prefers it, 2ΔL > 3 ln n (three parameters per
source), and (b) every one of its sources is significant on its own: removing it and re-fitting
the others raises the deviance by at least `min_significance`. (a) keeps noise out; (b) keeps
one source from being split into two neighbours (removing either costs little, the other
absorbs it) and lets a weak but distinct second source in (removing it costs a lot).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from shared.localization.continuum import median_ratio
from shared.localization.fit import Bounds, FitResult, fit_from_starts, maximize_likelihood
from shared.localization.model import Channel, Data, mean_counts, nll
from shared.localization.sandwich import dispersion_scales
from shared.localization.scan import scan_candidates
from shared.localization.uncertainty import (
    MAX_SCALE,
    NON_ELLIPTICAL,
    Ellipse,
    ellipse_from_cov,
    inside_hull,
    profile_axis_scales,
)

Status = Literal["ok", "not_enough_data"]


class MeasurementError(ValueError):
    """Measurement arrays that cannot be fitted (shapes, NaN, negative counts or live time)."""


@dataclass(frozen=True)
class Measurements:
    """Fused measurements of one channel, local ENU metres.

    `usable` False marks a measurement to leave out (no RTK fix, stale); it is counted in
    `Estimate.n_excluded`. Windows must not overlap (each count is used once). `offset_counts`
    (None for zeros) are counts expected in each window from neither the channel's point
    sources nor its flat background: in a photopeak channel, the continuum estimated under the
    peak. `offset_var_counts` (None for zeros) is the variance of each window's offset when it
    is itself a noisy estimate (the side-window counts behind the continuum): the continuum is
    then profiled out of an on/off likelihood (`continuum.py`) instead of taken as known.
    """

    east_m: np.ndarray
    north_m: np.ndarray
    up_m: np.ndarray
    live_time_s: np.ndarray
    counts: np.ndarray
    usable: np.ndarray | None = None
    offset_counts: np.ndarray | None = None
    offset_var_counts: np.ndarray | None = None

    @classmethod
    def from_arrays(
        cls,
        east_m: Sequence[float] | np.ndarray,
        north_m: Sequence[float] | np.ndarray,
        live_time_s: Sequence[float] | np.ndarray,
        counts: Sequence[float] | np.ndarray,
        up_m: Sequence[float] | np.ndarray | float = 0.0,
        usable: Sequence[bool] | np.ndarray | None = None,
        offset_counts: Sequence[float] | np.ndarray | None = None,
        offset_var_counts: Sequence[float] | np.ndarray | None = None,
    ) -> Measurements:
        """Validate and wrap; a `MeasurementError` names the array at fault.

        Offsets and their variances are checked here (finite, ≥ 0) rather than dropped row by
        row later: a bad offset is a caller's bug, not a bad measurement. A variance needs an
        offset (it is the offset's).
        """
        arrays = {
            "east_m": np.asarray(east_m, dtype=float).ravel(),
            "north_m": np.asarray(north_m, dtype=float).ravel(),
            "live_time_s": np.asarray(live_time_s, dtype=float).ravel(),
            "counts": np.asarray(counts, dtype=float).ravel(),
        }
        n = arrays["east_m"].size
        arrays["up_m"] = np.broadcast_to(np.asarray(up_m, dtype=float), (n,)).copy()
        for name, a in arrays.items():
            if a.size != n:
                raise MeasurementError(f"measurements: `{name}` has {a.size} values, expected {n}")
        ok = None
        if usable is not None:
            ok = np.asarray(usable, dtype=bool).ravel()
            if ok.size != n:
                raise MeasurementError(f"measurements: `usable` has {ok.size} values, expected {n}")
        off = _counts_array("offset_counts", offset_counts, n)
        var = _counts_array("offset_var_counts", offset_var_counts, n)
        if var is not None and off is None:
            raise MeasurementError(
                "measurements: `offset_var_counts` given without `offset_counts`"
            )
        return cls(usable=ok, offset_counts=off, offset_var_counts=var, **arrays)


def _counts_array(
    name: str, values: Sequence[float] | np.ndarray | None, n: int
) -> np.ndarray | None:
    """An optional per-window array of n finite values ≥ 0 (a `MeasurementError` names it)."""
    if values is None:
        return None
    a = np.asarray(values, dtype=float).ravel()
    if a.size != n:
        raise MeasurementError(f"measurements: `{name}` has {a.size} values, expected {n}")
    bad = ~(np.isfinite(a) & (a >= 0))
    if bad.any():
        i = int(np.argmax(bad))
        raise MeasurementError(f"measurements: `{name}`[{i}] = {a[i]!r} (must be finite and >= 0)")
    return a


@dataclass(frozen=True)
class EstimatorConfig:
    """Knobs of the estimator; the defaults are the ones the documented numbers use."""

    k_max: int = 5
    min_significance: float = 25.0
    """Deviance a source must add on its own (2ΔL when it is removed and the rest re-fitted)."""
    source_plane_up_m: float = 0.0
    min_measurements: int = 20
    min_extent_m: float = 1.0
    """Below this spread of positions the survey cannot separate position from strength."""
    scan_grid_points: int = 900
    scan_cells: int = 40
    """The scan bins the survey into about this many cells across its larger side."""
    race_cells: int = 150
    """Starts race on the survey binned this finely (the winner is polished on all data)."""
    starts_per_source: int = 3
    profile_check: bool = True


@dataclass(frozen=True)
class SourceEstimate:
    """One source: position, strength (counts/s at 1 m in this channel), their uncertainty.

    `open` is True when the 95 % region is not closed or not trustworthy as an ellipse: the
    source is outside the surveyed hull (`"outside_hull"`), the profile did not close
    (`"unbounded"`), or it is far from elliptical (`"non_elliptical"`, ellipse stretched).
    """

    east_m: float
    north_m: float
    strength_cps_at_1m: float
    strength_unc_cps: float
    strength_95_cps: tuple[float, float]
    ellipse_95: Ellipse
    position_cov_m2: tuple[tuple[float, float], tuple[float, float]]
    significance: float
    open: bool
    flags: tuple[str, ...] = ()


@dataclass(frozen=True)
class Estimate:
    """The estimator's answer: sources strongest first, or a clear reason there are none."""

    status: Status
    message: str
    sources: tuple[SourceEstimate, ...] = ()
    background_cps: float | None = None
    background_unc_cps: float | None = None
    n_used: int = 0
    n_excluded: int = 0
    nll_by_k: tuple[float, ...] = field(default_factory=tuple)
    """Minimum −ln L for K = 0, 1, … as tried (the model-selection trail)."""


def _prepare(meas: Measurements, config: EstimatorConfig) -> tuple[Data, int, str | None]:
    """The usable rows as the fit's `Data`, the number left out, and why not to fit (or None).

    With offset variances the continuum is profiled (`continuum.py`); windows whose side
    windows counted nothing take the channel's median ratio α = v / o of the others.
    """
    ok = np.ones(meas.counts.size, bool) if meas.usable is None else meas.usable.copy()
    finite = (
        np.isfinite(meas.east_m)
        & np.isfinite(meas.north_m)
        & np.isfinite(meas.up_m)
        & np.isfinite(meas.live_time_s)
        & np.isfinite(meas.counts)
    )
    ok &= finite & (meas.live_time_s > 0) & (meas.counts >= 0)
    excluded = int(ok.size - ok.sum())
    offset = None if meas.offset_counts is None else meas.offset_counts[ok]
    offset_var = None if meas.offset_var_counts is None else meas.offset_var_counts[ok]
    data = Data(
        meas.east_m[ok],
        meas.north_m[ok],
        meas.up_m[ok] - config.source_plane_up_m,
        meas.live_time_s[ok],
        meas.counts[ok],
        offset,
        offset_var,
        median_ratio(offset, offset_var),
    )
    if data.n < config.min_measurements:
        return data, excluded, f"{data.n} usable measurements (at least {config.min_measurements})"
    spread = max(float(np.ptp(data.east_m)), float(np.ptp(data.north_m)))
    if spread < config.min_extent_m:
        return data, excluded, f"measurements span {spread:.2f} m (at least {config.min_extent_m})"
    if data.counts.sum() <= 0:
        return data, excluded, "no counts in any usable measurement"
    return data, excluded, None


def estimate_sources(
    meas: Measurements,
    channel: Channel,
    config: EstimatorConfig = EstimatorConfig(),
    starts_m: Sequence[tuple[float, float]] = (),
    background_cps: float | None = None,
) -> Estimate:
    """Fit 0…k_max point sources to one channel's measurements; pure, no I/O, no clock.

    `starts_m` are extra start positions from the caller (the contour's centre, the seek
    estimate, the rate map's maxima). `background_cps` given fixes the background, None fits it.
    """
    data, excluded, problem = _prepare(meas, config)
    if problem is not None:
        return Estimate("not_enough_data", problem, n_used=data.n, n_excluded=excluded)
    extent = max(float(np.ptp(data.east_m)), float(np.ptp(data.north_m)))
    margin = max(0.5 * extent, 10.0)
    bounds = Bounds(
        (float(data.east_m.min()) - margin, float(data.east_m.max()) + margin),
        (float(data.north_m.min()) - margin, float(data.north_m.max()) + margin),
    )
    scan_margin = 0.2 * extent
    scan_e = (float(data.east_m.min()) - scan_margin, float(data.east_m.max()) + scan_margin)
    scan_n = (float(data.north_m.min()) - scan_margin, float(data.north_m.max()) + scan_margin)
    coarse = data.binned(extent / config.scan_cells)
    race = data.binned(extent / config.race_cells)
    fit_bg = background_cps is None
    excess = float(data.counts.sum() - np.sum(data.offset()))
    rate0 = max(excess, 0.0) / float(data.live_time_s.sum())
    theta = np.array([math.log(max(rate0, 1e-9))]) if fit_bg else np.zeros(0)
    if fit_bg:
        best = maximize_likelihood(data, theta, 0, channel, None, bounds)
    else:
        best = maximize_likelihood(data, theta, 0, channel, background_cps, bounds)
    trail = [best.nll]
    penalty = 3.0 * math.log(data.n)
    significance: list[float] = []
    for k in range(1, config.k_max + 1):
        cand = scan_candidates(
            coarse,
            mean_counts(coarse, best.theta, k - 1, channel, background_cps),
            channel,
            scan_e,
            scan_n,
            grid_points=config.scan_grid_points,
            max_candidates=config.starts_per_source,
        )
        starts = [(e, n, s) for e, n, s, _ in cand]
        existing = best.theta[: 3 * (k - 1)].reshape(-1, 3)
        for e, n in starts_m:
            if all(math.hypot(e - x, n - y) > 2.0 for x, y, _ in existing):
                starts.append((e, n, max(rate0, 1.0) * 25.0))
        if not starts:
            break
        trial = _best_of(data, race, best, starts, channel, background_cps, bounds)
        trail.append(trial.nll)
        if not 2.0 * (best.nll - trial.nll) > penalty:
            break
        sig, reduced = _removal_significance(data, trial, channel, background_cps, bounds)
        if min(sig) < config.min_significance:
            # The extra source is not needed, but the re-fit without it may be a better
            # (K − 1)-source optimum than the one found before (e.g. a mirror image fixed).
            weakest = reduced[int(np.argmin(sig))]
            if weakest.nll < best.nll - 1e-6:
                best = weakest
                significance = (
                    _removal_significance(data, best, channel, background_cps, bounds)[0]
                    if best.n_sources
                    else []
                )
            break
        best, significance = trial, sig
    return _summarise(
        data, best, significance, excluded, trail, channel, background_cps, bounds, config
    )


def _best_of(
    data: Data,
    race: Data,
    base: FitResult,
    starts: list[tuple[float, float, float]],
    channel: Channel,
    background_cps: float | None,
    bounds: Bounds,
) -> FitResult:
    """The best K-source fit over starts that add one source to the (K − 1)-source optimum.

    The starts race on the finely binned survey; the winner is polished on every measurement,
    then each source is also tried mirrored through the nearest measurement position (a
    source beside a straight lane has a mirror image across it that fits that lane alike).
    """
    k = base.n_sources + 1
    src = base.theta[: 3 * base.n_sources]
    rest = base.theta[3 * base.n_sources :]
    thetas = [np.concatenate([src, [e, n, math.log(max(s, 1e-6))], rest]) for e, n, s in starts]
    polished = fit_from_starts(data, race, thetas, k, channel, background_cps, bounds)
    return _try_mirrors(data, race, polished, range(k), channel, background_cps, bounds)


def _try_mirrors(
    data: Data,
    race: Data,
    fit: FitResult,
    which: Sequence[int],
    channel: Channel,
    background_cps: float | None,
    bounds: Bounds,
) -> FitResult:
    """Re-fit with each listed source reflected through its nearest measurement; keep the best.

    Each mirror is tried on the binned survey first; only one that beats the current fit there
    is polished on every measurement (most mirrors are clearly worse, and cheaply so).
    """
    best = fit
    best_race = nll(race, best.theta, best.n_sources, channel, background_cps)
    for j in which:
        e, n = best.theta[3 * j], best.theta[3 * j + 1]
        i = int(np.argmin((data.east_m - e) ** 2 + (data.north_m - n) ** 2))
        if math.hypot(data.east_m[i] - e, data.north_m[i] - n) < 0.05:
            continue
        theta0 = best.theta.copy()
        theta0[3 * j] = 2.0 * data.east_m[i] - e
        theta0[3 * j + 1] = 2.0 * data.north_m[i] - n
        k = best.n_sources
        trial = maximize_likelihood(race, theta0, k, channel, background_cps, bounds, max_iter=25)
        if not trial.nll < best_race - 1e-6:
            continue
        res = maximize_likelihood(data, trial.theta, k, channel, background_cps, bounds)
        if res.nll < best.nll - 1e-6:
            best = res
            best_race = nll(race, best.theta, k, channel, background_cps)
    return best


def _removal_significance(
    data: Data, fit: FitResult, channel: Channel, background_cps: float | None, bounds: Bounds
) -> tuple[list[float], list[FitResult]]:
    """Per source: 2ΔL when it is removed and the remaining parameters re-fitted (and the fits)."""
    k = fit.n_sources
    out = []
    fits = []
    for j in range(k):
        keep = np.ones(fit.theta.size, bool)
        keep[3 * j : 3 * j + 3] = False
        res = maximize_likelihood(
            data, fit.theta[keep], k - 1, channel, background_cps, bounds, max_iter=30
        )
        out.append(2.0 * (res.nll - fit.nll))
        fits.append(res)
    return out, fits


def _summarise(
    data: Data,
    fit: FitResult,
    significance: list[float],
    excluded: int,
    trail: list[float],
    channel: Channel,
    background_cps: float | None,
    bounds: Bounds,
    config: EstimatorConfig,
) -> Estimate:
    k = fit.n_sources
    try:
        cov = np.linalg.inv(fit.hessian)
        cov_ok = bool(np.all(np.isfinite(cov)) and np.all(np.diag(cov) > 0))
    except np.linalg.LinAlgError:
        cov, cov_ok = np.full_like(fit.hessian, np.inf), False
    bg = bg_unc = None
    if background_cps is None:
        bg = float(np.exp(fit.theta[3 * k]))
        bg_unc = bg * math.sqrt(cov[3 * k, 3 * k]) if cov_ok else None
    else:
        bg = background_cps
    positions = np.column_stack([data.east_m, data.north_m])
    scales = dispersion_scales(data, fit.theta, k, cov, channel, background_cps) if cov_ok else []
    sources = []
    for j in range(k):
        e, n, ln_s = fit.theta[3 * j : 3 * j + 3]
        s = float(np.exp(ln_s))
        flags: list[str] = []
        c2 = cov[3 * j : 3 * j + 2, 3 * j : 3 * j + 2]
        if cov_ok:
            phi_pos, phi_s = scales[j]
            c2 = c2 * phi_pos
            ell = ellipse_from_cov(c2)
            sd_ln = math.sqrt(cov[3 * j + 2, 3 * j + 2] * phi_s)
            if config.profile_check:
                sa, sb = profile_axis_scales(data, fit, j, c2, channel, background_cps, bounds)
                if max(sa, sb) >= MAX_SCALE:
                    flags.append("unbounded")
                elif max(sa, sb) > NON_ELLIPTICAL:
                    flags.append("non_elliptical")
                ma, mi = ell.major_m * sa, ell.minor_m * sb
                if mi > ma:
                    ell = Ellipse(mi, ma, (ell.angle_deg + 180.0) % 180.0 - 90.0)
                else:
                    ell = Ellipse(ma, mi, ell.angle_deg)
        else:
            ell = Ellipse(math.inf, math.inf, 0.0)
            sd_ln = math.inf
            flags.append("unbounded")
        if not inside_hull(positions, np.array([e, n])):
            flags.append("outside_hull")
        sources.append(
            SourceEstimate(
                east_m=float(e),
                north_m=float(n),
                strength_cps_at_1m=s,
                strength_unc_cps=s * sd_ln if math.isfinite(sd_ln) else math.inf,
                strength_95_cps=(s * math.exp(-1.96 * sd_ln), s * math.exp(1.96 * sd_ln)),
                ellipse_95=ell,
                position_cov_m2=(
                    (float(c2[0, 0]), float(c2[0, 1])),
                    (float(c2[1, 0]), float(c2[1, 1])),
                ),
                significance=float(significance[j]) if j < len(significance) else math.nan,
                open=bool({"unbounded", "outside_hull", "non_elliptical"} & set(flags)),
                flags=tuple(flags),
            )
        )
    sources.sort(key=lambda src: -src.strength_cps_at_1m)
    msg = f"{k} source(s) from {data.n} measurements"
    return Estimate("ok", msg, tuple(sources), bg, bg_unc, data.n, excluded, tuple(trail))
