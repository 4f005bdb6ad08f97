"""The identification's scoring in floats over the few nonzero (nuclide, peak) cells, its
missed-line sums and the fitted-peak model under the Currie windows, against the
straightforward formulas over full tables and spectra (issue 3)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from shared.spectra import analyze
from shared.spectra.currie import currie_geometry, currie_net_and_ld
from shared.spectra.fit import FittedPeak, cumulative
from shared.spectra.identify.missed import missed_sum, missed_sums, peak_model_at
from shared.spectra.identify.scoring import cell_terms, confidence
from shared.spectra.model import EnergyCalibration
from shared.spectra.synthetic import reference_czt_spectrum


def _table_scores(
    r_all: np.ndarray,
    close_all: np.ndarray,
    gamma_all: np.ndarray,
    kinds_all: np.ndarray,
    shield_all: np.ndarray,
    m_sum: np.ndarray,
    resid: np.ndarray,
    good: np.ndarray,
    pu: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Confidence, activity scale, ranking weight and accounted-for peaks of every nuclide
    by matrix products over (nuclides × peaks) tables, as identify scored before (missed
    response given), with the shield rule: the activity scale from the cells not flagged
    shieldable (all cells when every one is), and the unshown share of a shieldable cell's
    response at 0.1."""
    gp = good.astype(float)
    inv_pu2 = 1.0 / (pu * pu)
    r_np = r_all * gp
    close = close_all * gp
    window = np.where((r_np > 0) & (gamma_all * gp == 0), 10.0, 4.0)
    kinds = kinds_all @ gp
    r_fit = r_np * (1.0 - shield_all)
    r_fit = np.where((r_fit > 0).any(axis=1)[:, None], r_fit, r_np)
    den = (r_fit * r_fit) @ inv_pu2
    a = (r_fit @ (resid * inv_pu2)) / np.maximum(den, 1e-300)
    pred = a[:, None] * r_np
    has = pred > 0
    ratio = np.divide(resid, pred, out=np.zeros_like(pred), where=has)
    agree = np.minimum(ratio, 1.0 / np.maximum(ratio, 1e-12))
    wa = window * agree
    full = np.minimum(wa, 1.0)
    credit = (r_np * full).sum(axis=1)
    r_sum = (r_np * np.where(shield_all > 0, full + 0.1 * (1.0 - full), 1.0)).sum(axis=1)
    near_share = (close * full).sum(axis=1) / np.maximum(credit, 1e-300)
    accounted = wa >= 1.0
    part = np.minimum(np.minimum(pred, resid) * (0.2 / pu), 1.0)
    weight = (part * accounted).sum(axis=1) * near_share
    explained = credit / np.maximum(r_sum + m_sum, 1e-300)
    shown = np.minimum(pred, resid)
    s2 = (shown * shown) @ inv_pu2
    conf = explained * explained * (1.0 - np.exp(-s2 / 36.0))
    no_gamma = kinds[0] == 0
    f_ann = 0.2 + 0.3 * np.minimum(np.maximum((np.sqrt(s2) - 20.0) / 40.0, 0.0), 1.0)
    conf = conf * np.where(no_gamma, np.where(kinds[1] > 0, 0.5, f_ann), 1.0)
    return conf, a, weight, accounted


@pytest.mark.parametrize("seed", range(20))
def test_cell_scores_match_the_table_formula(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n_nuc, n_pk = 9, int(rng.integers(1, 12))
    resid = rng.uniform(0.0, 5000.0, n_pk) * (rng.random(n_pk) > 0.15)  # some claimed away
    pu = rng.uniform(5.0, 80.0, n_pk)
    good = (rng.random(n_pk) > 0.2) & (resid >= 2.0 * pu)
    # r, r × closeness, gamma r, gamma, x-ray counts, shieldable
    tables = np.zeros((6, n_nuc, n_pk))
    cells: list[list[list[float]]] = []
    for n in range(n_nuc):
        cells_n = []
        for p in rng.choice(n_pk, int(rng.integers(0, min(n_pk, 4) + 1)), replace=False):
            kind = rng.choice(["g", "x", "a"]) if n % 3 else "x"  # every third: x-rays only
            r = float(rng.uniform(1e-3, 0.2))
            close = 1.0 if kind == "x" else float(rng.uniform(0.2, 1.0))
            cell = [int(p), r, r * close, 0.0 if kind == "x" else r]
            cell += [float(kind == "g"), float(kind == "x"), float(rng.random() < 0.3)]
            tables[:, n, p] = cell[1:]
            cells_n.append(cell)
        cells.append(cells_n)
    m_sum = rng.uniform(0.0, 0.3, n_nuc)
    conf_t, a_t, weight_t, accounted_t = _table_scores(
        tables[0], tables[1], tables[2], tables[3:5], tables[5], m_sum, resid, good, pu
    )
    inv_var = (1.0 / (pu * pu)).tolist()
    rw = [x * w for x, w in zip(resid.tolist(), inv_var, strict=True)]
    part_scale = (0.2 / pu).tolist()
    for n in range(n_nuc):
        a, credit, r_sum, s2, n_g, n_x, weight, accounted = cell_terms(
            cells[n], resid.tolist(), good.tolist(), rw, inv_var, bool(good.all()), part_scale
        )
        conf = confidence(credit, r_sum, float(m_sum[n]), s2, n_g, n_x)
        assert a == pytest.approx(a_t[n], rel=1e-12, abs=1e-300)
        assert conf == pytest.approx(conf_t[n], rel=1e-12, abs=1e-300)
        assert weight == pytest.approx(weight_t[n], rel=1e-12, abs=1e-300)
        assert sorted(accounted) == accounted_t[n].nonzero()[0].tolist()
        assert all(isinstance(v, float) for v in (a, conf, weight))
        # A rescoring (no ranking) gives the same scores.
        again = cell_terms(cells[n], resid.tolist(), good.tolist(), rw, inv_var)
        assert again[:6] == (a, credit, r_sum, s2, n_g, n_x) and again[6:] == (0.0, [])


@pytest.mark.parametrize("seed", range(20))
def test_missed_sums_at_once_equal_per_nuclide(seed: int) -> None:
    """The first scoring's vectorized missed response and a rescoring's float loop agree
    exactly (same operations, same order), whatever the activity scales."""
    rng = np.random.default_rng(100 + seed)
    n_nuc = 6
    nuclide = np.sort(rng.integers(0, n_nuc, 40))
    k = nuclide.size
    slope = rng.uniform(0.0, 0.05, k)
    ln_r = rng.uniform(1e-4, 0.3, k)
    hide2 = np.where(rng.random(k) < 0.3, rng.uniform(0.0, 300.0, k), -math.inf)
    net = np.maximum(rng.normal(5.0, 20.0, k), 0.0)
    miss_r = ln_r * rng.choice([0.3, 1.0], k)
    act = rng.uniform(0.0, 400.0, n_nuc) * (rng.random(n_nuc) > 0.2)  # some exactly 0
    sums = missed_sums(act[nuclide], slope, ln_r, hide2, net, miss_r, nuclide, n_nuc)
    lines = np.array((slope, ln_r, hide2, net, miss_r))
    for n in range(n_nuc):
        own = lines[:, nuclide == n].T.tolist()
        assert missed_sum(own, float(act[n])) == sums[n]
    assert any(v > 0 for v in sums)  # the draw reaches the penalty


def _peak_model(peaks: list[FittedPeak], n_ch: int) -> np.ndarray:
    """The fitted Gaussians as counts per channel, ±4 FWHM each, peak by peak."""
    model = np.zeros(n_ch)
    for p in peaks:
        if p.height <= 0.0:
            continue
        ch = np.arange(n_ch)
        d = (ch - p.centroid_ch) / (p.fwhm_ch / (2.0 * math.sqrt(2.0 * math.log(2.0))))
        model += np.where(np.abs(ch - p.centroid_ch) <= 4.0 * p.fwhm_ch, p.height, 0.0) * np.exp(
            -0.5 * d * d
        )
    return model


def _peak(centroid: float, fwhm: float, height: float) -> FittedPeak:
    area = height * fwhm * 1.0645
    return FittedPeak(
        0.75 * centroid, 0.1, 0.75 * fwhm, area, 10.0, 5.0, centroid, fwhm, height, 1.0, 1.0, 1
    )


@pytest.mark.parametrize("seed", range(10))
def test_currie_net_less_the_peak_model(seed: int) -> None:
    """Net counts with the fitted peaks taken from the cumulative counts at the ROI points
    equal those from the cumulative of the counts less the whole-spectrum model."""
    rng = np.random.default_rng(200 + seed)
    n_ch = 1024
    counts = rng.poisson(rng.uniform(5.0, 60.0, n_ch)).astype(float)
    peaks = [
        _peak(float(rng.uniform(-5.0, n_ch + 5.0)), float(rng.uniform(2.0, 30.0)), float(h))
        for h in rng.uniform(-20.0, 900.0, int(rng.integers(1, 12)))
    ]
    e = np.sort(rng.uniform(10.0, 0.75 * n_ch, 60))
    roi, n_roi, n_sides, one_plus = currie_geometry(
        EnergyCalibration.linear(0.75), n_ch, e, 0.04 * e + 3.0
    )
    cum = cumulative(counts)
    want = currie_net_and_ld(
        cumulative(counts - _peak_model(peaks, n_ch)), roi, n_roi, n_sides, one_plus
    )[0]
    got, ld = currie_net_and_ld(
        cum, roi, n_roi, n_sides, one_plus, model_at=peak_model_at(peaks, roi)
    )
    assert got == pytest.approx(want, rel=1e-9, abs=1e-6)  # sums in another order
    assert np.array_equal(ld, currie_net_and_ld(cum, roi, n_roi, n_sides, one_plus)[1])
    assert peak_model_at([_peak(100.0, 5.0, -1.0)], roi) is None


def test_bench_spectrum_result_unchanged() -> None:
    """The bench spectrum (Cs-137, Co-60 on K/U/Th), made and read with the generated
    line table, as identification gives it (a change here is a change of behaviour)."""
    spectrum, preset = reference_czt_spectrum()
    got = [
        (n.name, round(n.confidence, 2), n.lines_keV) for n in analyze(spectrum, preset).nuclides
    ]
    assert got == [
        ("Co60", 1.0, (1173.23, 1332.49)),
        ("Cs137", 1.0, (661.66,)),
        ("K40", 1.0, (1460.82,)),
        ("Ra226", 0.73, (53.23, 242.0, 295.22, 351.93, 665.45)),
    ]
