"""Peak fit: Gaussians on a linear background, multiplets together, all regions at once.

The model of a region is the seed's S_p(i) = Σ_k h_k·exp(−(i − c_k)²/(2(s·σ_k)²)) + B1 +
B2·(i − i0), with σ_k from the resolution model and one width scale s per region (so a
multiplet keeps the detector's FWHM(E) shape while a singlet's width is effectively free).
The fit starts from a closed-form linear least-squares solve for heights and background at
the search centroids, then takes a few Levenberg–Marquardt steps on all parameters. Every
region is padded to the same length and the normal equations of all regions are solved in
one batched call, so the cost is a handful of numpy operations, not one scipy fit per peak.

Weights are Poisson with the variance taken from the current model (Pearson χ²), which does
not bias areas low the way weighting by the data does.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from shared.spectra.model import EnergyCalibration
from shared.spectra.search import Candidates

__all__ = ["FittedPeak", "cumulative", "fit_channels", "fit_peaks", "fit_peaks_cum"]

# Python floats, not numpy scalars: they multiply into every FittedPeak field, and a numpy
# scalar there reaches the wire (msgspec refuses it). Same values as the numpy expressions.
_FWHM_PER_SIGMA = float(2.0 * np.sqrt(2.0 * np.log(2.0)))
_SQRT_2PI = float(np.sqrt(2.0 * np.pi))
_FAR = -1e9  # centroid of an unused peak slot (channels)
_FREE_WIDTH = (0.5, 2.0)  # width scale bounds, see fit_peaks
_PRESET_WIDTH = (0.75, 1.35)
# A peak's core: ±1.5 FWHM (±3.5σ) holds all but 0.05 % of its area.
_CORE_FWHM = 1.5
_SQRT_PI_2 = math.sqrt(math.pi) / 2.0  # h·σ·√(π/2)·Δerf = h·(√2σ)·(√π/2)·Δerf

try:
    # The gufuncs `np.linalg.solve` and `inv` call for float64 stacks, without the wrappers'
    # checks and conversions (3–9 µs a call, as much as the LAPACK work on these 7 × 7
    # systems). Private, but present since numpy 1.x; without it, the public functions.
    from numpy.linalg import _umath_linalg

    _SOLVE_GUFUNC, _INV_GUFUNC = _umath_linalg.solve, _umath_linalg.inv
except (ImportError, AttributeError):  # pragma: no cover - depends on the numpy build
    _SOLVE_GUFUNC = _INV_GUFUNC = None


def _raise_singular(err: str, flag: int) -> None:
    """The error `np.linalg` raises for a singular matrix (called by numpy's errstate)."""
    raise np.linalg.LinAlgError("Singular matrix")


def _solve(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``np.linalg.solve(a, b)`` for float64 stacks with b of shape (..., m, n): the same
    gufunc and error handling (a singular matrix raises ``LinAlgError``), so the same values."""
    if _SOLVE_GUFUNC is None:  # pragma: no cover - depends on the numpy build
        return np.linalg.solve(a, b)
    with np.errstate(
        call=_raise_singular, invalid="call", over="ignore", divide="ignore", under="ignore"
    ):
        return _SOLVE_GUFUNC(a, b)


def _inv(a: np.ndarray) -> np.ndarray:
    """``np.linalg.inv(a)`` for a float64 stack, as ``_solve`` for ``np.linalg.solve``."""
    if _INV_GUFUNC is None:  # pragma: no cover - depends on the numpy build
        return np.linalg.inv(a)
    with np.errstate(
        call=_raise_singular, invalid="call", over="ignore", divide="ignore", under="ignore"
    ):
        return _INV_GUFUNC(a)


@dataclass(frozen=True)
class FittedPeak:
    """One fitted photopeak."""

    energy_keV: float
    energy_unc_keV: float
    fwhm_keV: float
    net_area: float
    net_area_unc: float
    significance: float
    centroid_ch: float  # channel-index coordinates (centre of channel i is i)
    fwhm_ch: float
    height: float
    background_per_ch: float
    chi2_per_dof: float
    multiplet: int  # number of peaks fitted together in its region

    def to_dict(self) -> dict[str, float]:
        return {
            "energy_keV": round(self.energy_keV, 3),
            "energy_unc_keV": round(self.energy_unc_keV, 3),
            "fwhm_keV": round(self.fwhm_keV, 3),
            "net_area": round(self.net_area, 2),
            "net_area_unc": round(self.net_area_unc, 2),
            "significance": round(self.significance, 2),
            "multiplet": self.multiplet,
        }


def _regions(
    c0: np.ndarray,
    f0: np.ndarray,
    rank: np.ndarray,
    window_fwhm: float,
    n: int,
    k_max: int,
    min_sep: float,
) -> list[tuple[int, int, list[float], list[float]]]:
    """Fit regions: (lo, hi, centroids, FWHMs) of peaks whose windows overlap.

    Candidates closer than ``min_sep``·FWHM are one peak first (the higher ``rank`` kept).
    Plain Python: a spectrum has tens of candidates, where numpy's per-call cost dominates.
    """
    cl, fl = c0.tolist(), f0.tolist()
    sep = [min_sep * f for f in fl]
    keep: list[int] = []
    for i in np.argsort(-rank).tolist():
        ci = cl[i]
        for j in keep:
            if abs(ci - cl[j]) < sep[j]:
                break
        else:
            keep.append(i)
    keep.sort(key=cl.__getitem__)
    groups: list[list] = []  # [lo edge, hi edge, members]
    for i in keep:
        lo_e, hi_e = cl[i] - window_fwhm * fl[i], cl[i] + window_fwhm * fl[i]
        last = groups[-1] if groups else None
        if last is not None and lo_e <= last[1]:
            j = last[2][-1]
            # Overlapping windows make a multiplet only when the peaks themselves overlap
            # (cores within ±_CORE_FWHM of each other). Otherwise each keeps its own region,
            # the windows cut back to where the neighbour's core begins: one linear
            # background across a chain of separate peaks (CsI: K-40 1461 to Tl-208 2614 keV,
            # 1100 keV of falling continuum) bent the fit and put 2614 at 2710 keV with
            # three times its counts.
            core_j, core_i = _CORE_FWHM * fl[j], _CORE_FWHM * fl[i]
            if cl[i] - cl[j] < core_j + core_i and len(last[2]) < k_max:
                last[0], last[1] = min(last[0], lo_e), max(last[1], hi_e)
                last[2].append(i)
                continue
            last[1] = min(last[1], cl[i] - core_i)
            lo_e = max(lo_e, cl[j] + core_j)
        groups.append([lo_e, hi_e, [i]])
    out = []
    for lo_f, hi_f, members in groups:
        lo, hi = max(math.floor(lo_f), 0), min(math.ceil(hi_f) + 1, n)
        if hi - lo >= 5:
            out.append(
                (lo, hi, list(map(cl.__getitem__, members)), list(map(fl.__getitem__, members)))
            )
    return out


def fit_channels(
    counts: np.ndarray,
    centroid_ch: np.ndarray,
    fwhm_ch: np.ndarray,
    significance: np.ndarray | None = None,
    *,
    iterations: int = 1,
    window_fwhm: float = 2.2,
    k_max: int = 6,
    width_bounds: tuple[float, float] = (0.5, 2.0),
    min_separation_fwhm: float = 0.55,
) -> dict[str, np.ndarray]:
    """Fit peaks at the given starting centroids (channel-index coordinates).

    Candidates closer than ``min_separation_fwhm``·FWHM are one peak (the more significant,
    by ``significance``, is kept). Returns parallel arrays: centroid, centroid_unc, fwhm,
    area, area_unc, height, background (per channel under the peak), chi2 (per dof of its
    region), multiplet size.
    """
    fit = _fit(
        counts,
        centroid_ch,
        fwhm_ch,
        significance,
        iterations=iterations,
        window_fwhm=window_fwhm,
        k_max=k_max,
        width_bounds=width_bounds,
        min_separation_fwhm=min_separation_fwhm,
    )
    if not fit:
        return _empty_result()
    out = dict(zip(_KEYS, np.array(fit).T, strict=True))
    out["multiplet"] = out["multiplet"].astype(int)
    return out


_KEYS = (
    "centroid",
    "centroid_unc",
    "fwhm",
    "area",
    "area_unc",
    "height",
    "background",
    "chi2",
    "multiplet",
)


def _fit(
    counts: np.ndarray,
    centroid_ch: np.ndarray,
    fwhm_ch: np.ndarray,
    significance: np.ndarray | None,
    *,
    iterations: int,
    window_fwhm: float,
    k_max: int,
    width_bounds: tuple[float, float],
    min_separation_fwhm: float,
) -> list[tuple[float, ...]]:
    """``fit_channels`` as one row per peak (values in the order of ``_KEYS``), by region.

    The arrays are small (a few regions × ~150 channels), so the cost is numpy's per-call
    overhead and, as much, the copies numpy makes to broadcast or to walk a strided operand,
    and ``exp``. So the arrays are laid out (parameter, region, channel), which makes every
    Jacobian row block contiguous; the work arrays are allocated once and written in place;
    ``exp`` runs only on the peak slots in use; and what is known per region before the fit
    is computed in plain floats. Every value is the same IEEE operation on the same operands
    as in the straightforward array code (``tests/shared/spectra/test_fit_fast.py``).
    """
    counts = np.asarray(counts, dtype=float)
    c0 = np.asarray(centroid_ch, dtype=float)
    f0 = np.asarray(fwhm_ch, dtype=float)
    if c0.size == 0:
        return []
    rank = np.ones_like(c0) if significance is None else np.asarray(significance, dtype=float)
    n = counts.size
    groups = _regions(c0, f0, rank, window_fwhm, n, k_max, min_separation_fwhm)
    if not groups:
        return []
    r = len(groups)
    # Regions with more peaks first (stable; the rows come out in region order below), so
    # slot j is in use in the first used[j] regions and unused in the rest.
    order = sorted(range(r), key=lambda gi: -len(groups[gi][2]))
    sizes = [len(groups[gi][2]) for gi in order]
    k = sizes[0]
    used = [sum(1 for z in sizes if z > j) for j in range(k)]
    length = max(g[1] - g[0] for g in groups)
    p, i_s = 3 + 2 * k, 2 + k
    # One table, a row per region: lo, hi, x0, k centroids, k FWHMs. An unused slot sits far
    # outside its region with σ = 1, so its Gaussian is exactly 0 there: its Jacobian rows
    # vanish and its height and centroid steps are exactly 0, no mask needed.
    flat: list[float] = []
    for gi in order:
        lo, hi, cs, fs = groups[gi]
        pad = k - len(cs)
        flat += (lo, hi, 0.5 * (lo + hi - 1), *cs, *(_FAR,) * pad, *fs, *(_FWHM_PER_SIGMA,) * pad)
    tab = np.array(flat).reshape(r, 3 + 2 * k)
    c_rk = tab[:, 3 : 3 + k]  # (region, slot), updated in place
    sig_rk = tab[:, 3 + k :] / _FWHM_PER_SIGMA
    bound = sig_rk * _FWHM_PER_SIGMA
    c_lo, c_hi = (c_rk - bound).T, (c_rk + bound).T
    c, sig = c_rk.T, sig_rk.T  # (slot, region)
    # Neighbours in a multiplet stay on their own side of the midpoint between their starts:
    # two Gaussians that meet are degenerate (U-235 185.7 keV and a 205 keV candidate in CsI
    # slid onto one centroid, and both were dropped for their ±10⁵ areas). Slots are in
    # ascending order; slots j and j + 1 are both in use in the first used[j + 1] regions.
    for j in range(k - 1):
        u = used[j + 1]
        mid = 0.5 * (c[j, :u] + c[j + 1, :u])
        np.minimum(c_hi[j, :u], mid, out=c_hi[j, :u])
        np.maximum(c_lo[j + 1, :u], mid, out=c_lo[j + 1, :u])
    # Padded arrays (region, channel): x (channel), m (mask), y (counts, 0 outside).
    x = tab[:, :1] + np.arange(length)
    m = np.less(x, tab[:, 1:2], out=np.empty((r, length)))
    y = counts.take(x.astype(np.intp), mode="clip")
    y *= m
    # The Jacobian (parameter, region, channel), parameters in the order B1, B2, h_1…h_k, s,
    # c_1…c_k, so the linear ones are a contiguous slice; one more row carries the residual,
    # so one matmul per region gives JᵀWJ, JᵀWr (its last column) and the weighted χ² (its
    # corner). Its row blocks are contiguous, and the matmuls read it through transposed
    # views (BLAS takes the strides; nothing is copied).
    jac = np.empty((p + 1, r, length))
    jw = np.empty((p + 1, r, length))  # the Jacobian times the weights
    jac[0] = 1.0
    np.subtract(x, tab[:, 2:3], out=jac[1])
    gauss, width_row, cen_rows, resid = jac[2:i_s], jac[i_s], jac[i_s + 1 : p], jac[p]
    d = np.empty((k, r, length))
    tmp = np.empty((k, r, length))
    c3, sig3 = c[:, :, None], sig[:, :, None]
    # 1) Linear solve for B1, B2, h_k at fixed centroids and widths (s = 1). Its Gaussians
    # are those of the first Levenberg–Marquardt pass, which reuses them. The counts ride
    # in the (not yet used) width row, so AᵀWA and AᵀWy are one matmul.
    np.subtract(x, c3, out=d)
    d /= sig3
    _gaussians(d, gauss, used)
    np.copyto(width_row, y)
    wl = _box3(y)
    np.maximum(wl, 1.0, out=wl)
    np.divide(m, wl, out=wl)
    lin_w = jw[: i_s + 1]
    np.multiply(jac[: i_s + 1], wl, out=lin_w)
    ata = np.matmul(lin_w.transpose(1, 0, 2), jac[: i_s + 1].transpose(1, 2, 0))
    diag = ata.reshape(r, -1)[:, : i_s * (i_s + 2) : i_s + 2]
    diag += 1e-9 * np.maximum(diag, 1e-12) + 1e-12  # ridge on the diagonal
    lin_p = _solve(ata[:, :i_s, :i_s], ata[:, :i_s, i_s:])[:, :, 0]  # B1, B2, h_k
    heights = lin_p[:, 2:]
    np.maximum(heights, 0.0, out=heights)
    # 2) Levenberg–Marquardt on (B1, B2, h_k, s, c_k), parameters updated in place. The
    # Jacobian of the last pass also gives the covariance (one step from convergence, well
    # within its own uncertainty).
    # A multiplet's peaks share the detector's resolution: its width scale stays within the
    # preset bounds even when singlets are free (a CLYC U/Th multiplet of six peaks at half
    # the estimated width fitted better than four at the right width, and made Cr-51 and
    # I-131 of the narrow extras). Multiplets are the first used[1] regions.
    lo_s, hi_s = width_bounds
    if k > 1:
        lo_s, hi_s = np.full(r, lo_s), np.full(r, hi_s)
        lo_s[: used[1]] = max(width_bounds[0], _PRESET_WIDTH[0])
        hi_s[: used[1]] = min(width_bounds[1], _PRESET_WIDTH[1])
    s = np.ones(r)
    s_col = s[:, None]
    ss = sig
    h3 = heights.T[:, :, None]
    mu3 = np.empty((r, 1, length))
    mu = mu3[:, 0, :]
    wgt = np.empty((r, length))
    lin_t = jac[:i_s].transpose(1, 0, 2)
    jw_t, jac_t = jw.transpose(1, 0, 2), jac.transpose(1, 2, 0)
    full = np.empty((r, p + 1, p + 1))  # JᵀWJ with JᵀWr and the weighted χ² at its edges
    jtj, jtr = full[:, :p, :p], full[:, :p, p:]
    jtj_diag = full.reshape(r, -1)[:, : p * (p + 2) : p + 2]
    for it in range(iterations + 1):
        if it:
            ss = s * sig  # (slot, region)
            np.subtract(x, c3, out=d)
            d /= ss[:, :, None]
            _gaussians(d, gauss, used)
        np.matmul(lin_p[:, None, :], lin_t, out=mu3)  # B1 + B2·x + Σ h·g
        np.maximum(mu, 1.0, out=wgt)
        np.divide(m, wgt, out=wgt)
        # Centroid rows h·g·d/(sσ), width row Σ h·g·d²/s.
        np.multiply(h3, gauss, out=cen_rows)
        cen_rows *= d
        np.multiply(cen_rows, d, out=tmp)
        _sum_slots(tmp, width_row)
        if it:  # s = 1 in the first pass, and x / 1 is x
            width_row /= s_col
        cen_rows /= ss[:, :, None]
        np.subtract(y, mu, out=resid)
        np.multiply(jac, wgt, out=jw)
        np.matmul(jw_t, jac_t, out=full)
        if it == iterations:
            break
        damped = jtj.copy()
        damped.reshape(r, -1)[:, :: p + 1] += 1e-3 * jtj_diag + 1e-9
        step = _solve(damped, jtr)[:, :, 0]
        lin_p += step[:, :i_s]
        np.maximum(heights, 0.0, out=heights)
        s += step[:, i_s]
        np.minimum(np.maximum(s, lo_s, out=s), hi_s, out=s)
        c += step[:, i_s + 1 :].T
        np.minimum(np.maximum(c, c_lo, out=c), c_hi, out=c)
    # Covariance: a tiny ridge keeps the inverse finite for a peak fitted to zero height (no
    # centroid/width information; it is then dropped for its zero area); an unused slot's
    # all-zero rows get a unit diagonal so the inverse exists.
    fill = jtj_diag + 1.0
    fill *= 1e-9
    for j, u in enumerate(used):
        if u < r:
            fill[u:, 2 + j] += 1.0
            fill[u:, i_s + 1 + j] += 1.0
    jtj_diag += fill
    cov = _inv(jtj)
    # Per used slot in plain floats (the same operations as array code, a few peaks).
    chi2_w = full[:, p, p].tolist()
    cov_d, cov_hs = cov.diagonal(axis1=1, axis2=2).tolist(), cov[:, 2:i_s, i_s].tolist()
    c_l, ss_l, sig_l, lin_l = c_rk.tolist(), ss.T.tolist(), sig_rk.tolist(), lin_p.tolist()
    at = [0] * r
    for w, gi in enumerate(order):
        at[gi] = w
    rows = []
    for gi, (lo, hi, cs, _) in enumerate(groups):
        w = at[gi]
        n_g, dg, lin_g, ss_g, sig_g, c_g = len(cs), cov_d[w], lin_l[w], ss_l[w], sig_l[w], c_l[w]
        # Degrees of freedom: the region's channels less 3 + 2 per peak, at least 1.
        chi2 = chi2_w[w] / max(float(hi - lo - (3 + 2 * n_g)), 1.0)
        inflate = max(chi2, 1.0)
        var_s = dg[i_s] * inflate
        b1, b2, x0 = lin_g[0], lin_g[1], 0.5 * (lo + hi - 1)
        for j in range(n_g):
            hh, sw, sg, cc = lin_g[2 + j], ss_g[j], sig_g[j], c_g[j]
            da_dh = _SQRT_2PI * sw
            da_ds = _SQRT_2PI * hh * sg
            cov_ha = cov_hs[w][j] * inflate
            var_a = (
                da_dh**2 * (dg[2 + j] * inflate) + da_ds**2 * var_s + 2.0 * da_dh * da_ds * cov_ha
            )
            rows.append(
                (
                    cc,
                    math.sqrt(max(dg[i_s + 1 + j] * inflate, 0.0)),
                    sw * _FWHM_PER_SIGMA,
                    _SQRT_2PI * hh * sw,
                    math.sqrt(max(var_a, 0.0)),
                    hh,
                    b1 + b2 * (cc - x0),
                    chi2,
                    n_g,
                )
            )
    return rows


def _sum_slots(terms: np.ndarray, out: np.ndarray) -> None:
    """``np.sum(terms, axis=0, out=out)`` as k − 1 plain adds (the same order: numpy adds the
    slices of a leading axis one after the other), at a seventh of the reduction's cost."""
    if terms.shape[0] == 1:
        np.copyto(out, terms[0])
        return
    np.add(terms[0], terms[1], out=out)
    for j in range(2, terms.shape[0]):
        out += terms[j]


def _gaussians(d: np.ndarray, out: np.ndarray, used: list[int]) -> None:
    """exp(−d²/2) into ``out`` (slot, region, channel) for the first ``used[j]`` regions of
    slot j, 0 for the rest. ``exp`` costs ~60 instructions a value (over 100 where it
    underflows, as it does for an unused slot), so it runs on the used slots only; −0.5·d is
    exact, so the value is that of ``np.exp(-0.5 * d * d)``."""
    np.multiply(d, -0.5, out=out)
    out *= d
    for j, u in enumerate(used):
        block = out[j, :u]
        np.exp(block, out=block)
        if u < out.shape[1]:
            out[j, u:] = 0.0


_EDGE_STARTS = np.array([-4.5, -3.0, 1.5, 3.0])[:, None]  # window starts, FWHM from centroid
_ERF_SAT = 6.0  # erf(±x) rounds to ±1 for |x| ≥ 6 (math.erf and special.erf alike)


def _edge_like(
    cum: np.ndarray,
    centroid: Sequence[float],
    fwhm: Sequence[float],
    height: Sequence[float],
) -> list[bool]:
    """True where a "peak" is the top corner of a step (a Compton or LLD edge).

    The shoulders 1.5–3 FWHM either side of a real peak sit on the same smooth continuum,
    so the step between them follows the continuum's slope beside them; across an edge the
    step is not explained by that slope and is larger than the height the Gaussian fit makes
    up for the corner (1.8–2.8× in synthetic CZT spectra). The other fitted peaks are
    subtracted from the shoulders first, so a neighbour does not pass for a step.

    ``cum`` is the cumulative sum of the counts with a leading 0. The window sums, their
    means and variances are array code over all peaks at once; the rest is per peak in plain
    floats (a few peaks: cheaper than numpy's per-call cost), and a neighbour's Gaussian
    enters a peak's windows only when it reaches them (elsewhere its erf difference is
    exactly 0), so a peak without such a neighbour takes its means as they are.
    """
    n = cum.size - 1
    p = len(centroid)
    if p == 0:
        return []
    cen_fw = np.array((centroid, fwhm))
    cen, fw = cen_fw[0], cen_fw[1]
    # The four windows of every peak at once, rows (window, peak): −4.5…−3, −3…−1.5,
    # +1.5…+3, +3…+4.5 FWHM.
    starts = _EDGE_STARTS * fw + cen
    # Rows: lo, hi, total, mean, variance (4 windows each), then √2σ and the reach of the
    # peak's Gaussian (below, above), written in place.
    table = np.empty((23, p))
    lo, hi, total, mean, var = table[0:4], table[4:8], table[8:12], table[12:16], table[16:20]
    np.rint(starts, out=lo)
    np.minimum(np.maximum(lo, 0, out=lo), n - 1, out=lo)
    np.rint(starts + 1.5 * fw, out=hi)
    np.minimum(np.maximum(hi, lo + 1, out=hi), n, out=hi)
    np.subtract(cum[hi.astype(np.intp)], cum[lo.astype(np.intp)], out=total)
    width = hi - lo
    np.divide(total, width, out=mean)
    np.maximum(total, 1.0, out=var)
    var /= width * width
    scale = np.multiply(fw, math.sqrt(2.0) / _FWHM_PER_SIGMA, out=table[20])  # √2·σ
    reach = _ERF_SAT * scale
    np.subtract(cen, reach, out=table[21])
    np.add(cen, reach, out=table[22])
    per_peak = table.T.tolist()
    sc, reach_lo, reach_hi = table[20:].tolist()
    c, h = centroid, height
    out = []
    for i, pk in enumerate(per_peak):
        # Neighbours whose Gaussian reaches any of the four windows of peak i.
        a_i, b_i = pk[0] - 0.5, pk[7] - 0.5
        near = [j for j in range(p) if j != i and reach_hi[j] > a_i and reach_lo[j] < b_i]
        if near:
            means = []
            for w in range(4):
                lo_w, hi_w, inside = pk[w], pk[4 + w], pk[8 + w]
                for j in near:
                    # Mean of Gaussian j over the window (closed form), as counts.
                    ea = math.erf((lo_w - 0.5 - c[j]) / sc[j])
                    eb = math.erf((hi_w - 0.5 - c[j]) / sc[j])
                    inside -= h[j] * sc[j] * _SQRT_PI_2 * (eb - ea)
                means.append(inside / (hi_w - lo_w))
            l2, l1, r1, r2 = means
        else:
            l2, l1, r1, r2 = pk[12:16]
        v2, v1, w1, w2 = pk[16:20]
        # On a straight (or gently curved) continuum the step across the peak is three times
        # the steps beside it (window centres 4.5 and 1.5 FWHM apart); across an edge the
        # plateaus beside it are flat and the whole step is excess.
        excess = abs(l1 - r1) - 1.5 * (abs(l2 - l1) + abs(r1 - r2))
        noise = math.sqrt(v1 + w1 + 2.25 * (v2 + v1 + w1 + w2))
        out.append(excess > 1.0 * h[i] and excess > 5.0 * noise)
    return out


def _box3(y: np.ndarray) -> np.ndarray:
    """Three-channel running mean along the last axis (a variance estimate for weights),
    the first and last channel of each row as they are.

    Computed on the flat array (1-D slices: no strided copies), then the row ends, which the
    flat neighbours got wrong, are put back: the same sums (y + (left + right)) / 3.
    """
    out = np.empty_like(y)
    flat_y, flat_out = y.reshape(-1), out.reshape(-1)
    inner = flat_out[1:-1]
    np.add(flat_y[:-2], flat_y[2:], out=inner)
    inner += flat_y[1:-1]
    inner /= 3.0
    out[:, 0] = y[:, 0]
    out[:, -1] = y[:, -1]
    return out


def _empty_result() -> dict[str, np.ndarray]:
    e = np.empty(0)
    keys = ("centroid", "centroid_unc", "fwhm", "area", "area_unc", "height", "background", "chi2")
    out = {key: e for key in keys}
    out["multiplet"] = np.empty(0, dtype=int)
    return out


def fit_peaks(
    counts: np.ndarray,
    candidates: Candidates,
    calibration: EnergyCalibration,
    *,
    min_significance: float = 3.0,
    free_width: bool = True,
) -> list[FittedPeak]:
    """Fit the search candidates and return the peaks that survive, sorted by energy.

    ``free_width`` lets each region's width scale float in 0.5–2× the expected FWHM;
    otherwise it is held within 0.75–1.35× (a preset's resolution: a real unit differs from
    it by tens of per cent at low energy — the emulated GR1 has 4.5 keV at 59.5 keV where
    the CZT preset says 3.2 — and ±10 % left Am-241's peak at χ²/dof 25 and lost it).
    """
    counts = np.asarray(counts, dtype=float)
    return fit_peaks_cum(
        counts,
        cumulative(counts),
        candidates,
        calibration,
        min_significance=min_significance,
        free_width=free_width,
    )


def cumulative(counts: np.ndarray) -> np.ndarray:
    """Running sum of the counts with a leading 0: window sums as two lookups."""
    cum = np.empty(counts.size + 1)
    cum[0] = 0.0
    np.cumsum(counts, out=cum[1:])
    return cum


def fit_peaks_cum(
    counts: np.ndarray,
    cum: np.ndarray,
    candidates: Candidates,
    calibration: EnergyCalibration,
    *,
    min_significance: float = 3.0,
    free_width: bool = True,
) -> list[FittedPeak]:
    """``fit_peaks`` with the ``cumulative`` counts already at hand (``analyze`` shares it)."""
    bounds = _FREE_WIDTH if free_width else _PRESET_WIDTH
    rows = _fit(
        counts,
        candidates.centroid_ch,
        candidates.fwhm_ch,
        candidates.significance,
        iterations=1,
        window_fwhm=2.2,
        k_max=6,
        width_bounds=bounds,
        min_separation_fwhm=0.55,
    )
    if not rows:
        return []
    cols = list(zip(*rows, strict=True))  # the edge test's columns
    edge = _edge_like(cum, cols[0], cols[2], cols[5])
    n = counts.size
    keep = []
    for row, edge_like in zip(rows, edge, strict=True):
        cen_i, area, unc = row[0], row[3], row[4]
        significant = area > 0.0 and unc > 0.0 and area >= min_significance * unc
        if 0.0 <= cen_i < n and significant and not edge_like:
            keep.append(row)
    if not keep:
        return []
    x = np.array([row[0] for row in keep]) + 0.5
    energy = calibration.energy(x).tolist()
    slope = calibration.slope(x).tolist()
    # Positional: the frozen dataclass's __init__ takes ~9 k instructions more per peak with
    # twelve keywords. Order of the fields: energy, its uncertainty, FWHM (keV), net area, its
    # uncertainty, significance, centroid and FWHM (channels), height, background, χ²/dof,
    # multiplet.
    out = [
        FittedPeak(
            e,
            row[1] * g,
            row[2] * g,
            row[3],
            row[4],
            row[3] / row[4],
            row[0],
            row[2],
            row[5],
            row[6],
            row[7],
            int(row[8]),
        )
        for row, e, g in zip(keep, energy, slope, strict=True)
    ]
    out.sort(key=lambda p: p.energy_keV)
    return out
