"""The fast batched fit gives exactly what the straightforward array code gives.

``_fit`` lays its arrays out (parameter, region, channel), writes them in place, runs ``exp``
on the used peak slots only, sorts the regions by their number of peaks and calls the LAPACK
gufuncs under ``np.linalg`` directly. None of that may change a value: the reference below is
the fit as it was written before (regions padded to one length, (region, parameter, channel)
layout, ``np.linalg.solve``/``inv``), and every output must be bit-identical to it.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from shared.spectra import fit
from shared.spectra.analysis import band_plan_for
from shared.spectra.presets import get_preset
from shared.spectra.search import search_channels, search_floor
from shared.spectra.synthetic import Line, norm_background, reference_czt_spectrum, synthesize

_F = fit._FWHM_PER_SIGMA
_ROOT_2PI = math.sqrt(2.0 * math.pi)


def _box3(y: np.ndarray) -> np.ndarray:
    out = y.copy()
    out[:, 1:-1] += y[:, :-2] + y[:, 2:]
    out[:, 1:-1] /= 3.0
    return out


def _reference_fit(counts, c0, f0, rank, *, iterations, window_fwhm, k_max, bounds, min_sep):
    """The fit in plain batched array code: one row per peak, values in ``fit._KEYS`` order."""
    counts = np.asarray(counts, dtype=float)
    n = counts.size
    groups = fit._regions(c0, f0, rank, window_fwhm, n, k_max, min_sep)
    if not groups:
        return []
    r = len(groups)
    k = max(len(g[2]) for g in groups)
    length = max(g[1] - g[0] for g in groups)
    los = np.array([float(g[0]) for g in groups])
    his = np.array([float(g[1]) for g in groups])
    c = np.array([g[2] + [fit._FAR] * (k - len(g[2])) for g in groups])
    sig = np.array([g[3] + [_F] * (k - len(g[3])) for g in groups]) / _F
    pk_mask = np.array([[1.0] * len(g[2]) + [0.0] * (k - len(g[2])) for g in groups])
    x = los[:, None] + np.arange(length)
    m = (x < his[:, None]).astype(float)
    y = counts[np.minimum(x, n - 1).astype(np.intp)] * m
    x0 = 0.5 * (los + his - 1)
    c_lo, c_hi = c - sig * _F, c + sig * _F
    if k > 1:  # multiplet neighbours on their side of the midpoint between their starts
        mid = 0.5 * (c[:, :-1] + c[:, 1:])
        pair = pk_mask[:, 1:] > 0
        c_hi[:, :-1] = np.where(pair, np.minimum(c_hi[:, :-1], mid), c_hi[:, :-1])
        c_lo[:, 1:] = np.where(pair, np.maximum(c_lo[:, 1:], mid), c_lo[:, 1:])
    # Multiplets' width scale within the preset bounds, singlets within ``bounds``.
    multi = pk_mask.sum(axis=1) > 1
    lo_s = np.where(multi, max(bounds[0], fit._PRESET_WIDTH[0]), bounds[0])
    hi_s = np.where(multi, min(bounds[1], fit._PRESET_WIDTH[1]), bounds[1])
    s = np.ones(r)
    p, i_s = 3 + 2 * k, 2 + k
    jac = np.empty((r, p + 1, length))
    jac[:, 0, :] = 1.0
    jac[:, 1, :] = x - x0[:, None]
    xk = x[:, None, :]
    d = (xk - c[:, :, None]) / sig[:, :, None]
    g = np.exp(-0.5 * d * d)
    jac[:, 2:i_s, :] = g
    jac[:, i_s, :] = y
    lin = jac[:, : i_s + 1, :]
    ata = np.matmul(lin * (m / np.maximum(_box3(y), 1.0))[:, None, :], lin.transpose(0, 2, 1))
    diag = ata.reshape(r, -1)[:, : i_s * (i_s + 2) : i_s + 2]
    diag += 1e-9 * np.maximum(diag, 1e-12) + 1e-12
    lin_p = np.linalg.solve(ata[:, :i_s, :i_s], ata[:, :i_s, i_s:])[:, :, 0]
    lin_p[:, 2:] = np.maximum(lin_p[:, 2:], 0.0)
    ss = sig
    for it in range(iterations + 1):
        if it:
            ss = s[:, None] * sig
            d = (xk - c[:, :, None]) / ss[:, :, None]
            g = np.exp(-0.5 * d * d)
            jac[:, 2:i_s, :] = g
        mu = np.matmul(lin_p[:, None, :], jac[:, :i_s, :])[:, 0, :]
        wgt = m / np.maximum(mu, 1.0)
        hgd = lin_p[:, 2:, None] * g * d
        jac[:, i_s, :] = (hgd * d).sum(axis=1) / s[:, None]
        jac[:, i_s + 1 : p, :] = hgd / ss[:, :, None]
        jac[:, p, :] = y - mu
        full = np.matmul(jac * wgt[:, None, :], jac.transpose(0, 2, 1))
        jtj = full[:, :p, :p]
        if it == iterations:
            break
        damped = jtj.copy()
        damped.reshape(r, -1)[:, :: p + 1] += 1e-3 * jtj.diagonal(axis1=1, axis2=2) + 1e-9
        step = np.linalg.solve(damped, full[:, :p, p:])[:, :, 0]
        lin_p = lin_p + step[:, :i_s]
        lin_p[:, 2:] = np.maximum(lin_p[:, 2:], 0.0)
        s = np.minimum(np.maximum(s + step[:, i_s], lo_s), hi_s)
        c = np.minimum(np.maximum(c + step[:, i_s + 1 :], c_lo), c_hi)
    unused = 1.0 - pk_mask
    diag = full.reshape(r, -1)[:, : p * (p + 2) : p + 2]
    fill = 1e-9 * (diag + 1.0)
    fill[:, 2:i_s] += unused
    fill[:, i_s + 1 :] += unused
    diag += fill
    cov = np.linalg.inv(jtj)
    dof = np.maximum(m.sum(axis=1) - (3 + 2 * pk_mask.sum(axis=1)), 1.0)
    chi2 = full[:, p, p] / dof
    inflate = np.maximum(chi2, 1.0)
    rows = []
    for gi, group in enumerate(groups):
        for j in range(len(group[2])):
            hh, sw, sg, cc = lin_p[gi, 2 + j], ss[gi, j], sig[gi, j], c[gi, j]
            da_dh, da_ds = _ROOT_2PI * sw, _ROOT_2PI * hh * sg
            var_a = (
                da_dh**2 * (cov[gi, 2 + j, 2 + j] * inflate[gi])
                + da_ds**2 * (cov[gi, i_s, i_s] * inflate[gi])
                + 2.0 * da_dh * da_ds * (cov[gi, 2 + j, i_s] * inflate[gi])
            )
            rows.append(
                (
                    cc,
                    math.sqrt(max(cov[gi, i_s + 1 + j, i_s + 1 + j] * inflate[gi], 0.0)),
                    sw * _F,
                    _ROOT_2PI * hh * sw,
                    math.sqrt(max(var_a, 0.0)),
                    hh,
                    lin_p[gi, 0] + lin_p[gi, 1] * (cc - x0[gi]),
                    chi2[gi],
                    len(group[2]),
                )
            )
    return [tuple(float(v) for v in row) for row in rows]


def _candidates(counts: np.ndarray, preset_name: str):
    sp_cal = reference_czt_spectrum()[0].calibration
    plan = band_plan_for(counts.size, sp_cal, get_preset(preset_name).resolution)
    floor = search_floor(counts, plan.fwhm_ch)
    return search_channels(counts, plan.fwhm_ch, floor=floor, plan=plan)


def _spectra() -> list[tuple[str, np.ndarray, str]]:
    """The bench spectrum and NaI/CZT spectra with close lines (multiplets of 2–4 peaks)."""
    sp, _ = reference_czt_spectrum()
    out = [("bench", sp.counts, "czt")]
    rng = np.random.default_rng(5)
    for det in ("nai", "czt"):
        preset = get_preset(det)
        lines = norm_background(300.0, 200.0, 120.0, preset.efficiency)
        lines += [Line(e, float(a)) for e, a in ((583.2, 3000), (609.3, 2500), (661.7, 4000))]
        lines += [Line(1173.2, 2000.0), Line(1332.5, 1800.0), Line(351.9, 900.0)]
        lines += [Line(338.3, 700.0), Line(328.0, 500.0), Line(30.0, 400.0)]
        res = preset.resolution
        out.append((det, synthesize(rng, lines, resolution=res).counts, det))
    # Three lines 2 FWHM apart in CZT: their cores overlap, so one region of three peaks.
    preset = get_preset("czt")
    lines = [Line(e, 4000.0) for e in (612.0, 637.0, 662.0)]
    lines += norm_background(300.0, 200.0, 120.0, preset.efficiency)
    out.append(("triplet", synthesize(rng, lines, resolution=preset.resolution).counts, "czt"))
    return out


@pytest.mark.parametrize("name,counts,det", _spectra())
@pytest.mark.parametrize(
    "iterations,bounds", [(1, (0.5, 2.0)), (1, (0.9, 1.1)), (0, (0.5, 2.0)), (3, (0.5, 2.0))]
)
def test_fast_fit_is_bit_identical_to_the_array_code(name, counts, det, iterations, bounds) -> None:
    cand = _candidates(counts, det)
    kw = {"iterations": iterations, "window_fwhm": 2.2, "k_max": 6, "min_sep": 0.55}
    want = _reference_fit(
        counts, cand.centroid_ch, cand.fwhm_ch, cand.significance, bounds=bounds, **kw
    )
    got = fit._fit(
        counts,
        cand.centroid_ch,
        cand.fwhm_ch,
        cand.significance,
        iterations=iterations,
        window_fwhm=2.2,
        k_max=6,
        width_bounds=bounds,
        min_separation_fwhm=0.55,
    )
    assert len(want) >= 5
    assert got == want  # exact, float by float


def test_multiplets_of_several_sizes_are_covered() -> None:
    """The test spectra exercise regions of 1 to ≥ 3 peaks (unused slots in some regions)."""
    sizes = set()
    for _, counts, det in _spectra():
        cand = _candidates(counts, det)
        groups = fit._regions(
            cand.centroid_ch, cand.fwhm_ch, cand.significance, 2.2, counts.size, 6, 0.55
        )
        sizes |= {len(g[2]) for g in groups}
    assert {1, 2, 3} <= sizes


def test_linalg_gufuncs_match_numpy_and_raise_on_singular() -> None:
    rng = np.random.default_rng(1)
    a = rng.random((4, 5, 5))
    a = a @ a.transpose(0, 2, 1) + np.eye(5)
    b = rng.random((4, 5, 1))
    assert np.array_equal(fit._solve(a, b), np.linalg.solve(a, b))
    assert np.array_equal(fit._inv(a), np.linalg.inv(a))
    with pytest.raises(np.linalg.LinAlgError):
        fit._solve(np.zeros((2, 3, 3)), np.ones((2, 3, 1)))
    with pytest.raises(np.linalg.LinAlgError):
        fit._inv(np.zeros((2, 3, 3)))


@pytest.mark.parametrize("k", [1, 2, 3, 5])
def test_slot_sum_is_numpys_sum(k: int) -> None:
    terms = np.random.default_rng(k).normal(size=(k, 4, 37)) * 1e3
    out = np.empty((4, 37))
    fit._sum_slots(terms, out)
    assert np.array_equal(out, np.sum(terms, axis=0))
