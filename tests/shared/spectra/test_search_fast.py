"""The search's fast paths give, bit for bit, what the straightforward formulas give: S by
running sums and taps against the band-by-band convolution, and the whole search on counts
that take the fast path against the same counts forced through the convolution."""

from __future__ import annotations

import numpy as np
import pytest

from shared.spectra import EnergyCalibration, get_preset, search
from shared.spectra.analysis import fwhm_channels
from shared.spectra.search import (
    _LEAD,
    BandPlan,
    _exact_counts,
    _padded,
    _second_difference,
    _second_difference_taps,
    band_plan,
    mariscotti,
    search_channels,
)
from shared.spectra.synthetic import Line, norm_background, synthesize


def _convolved(counts: np.ndarray, plan: BandPlan) -> np.ndarray:
    """S as the definition has it: each band's padded counts convolved with its C."""
    padded = _padded(np.asarray(counts, dtype=float), plan.half_max)
    s = np.empty(counts.size)
    for lo, hi, a, b, k, _ in plan.bands:
        s[lo:hi] = np.convolve(padded[a:b], k, "valid")
    return s


def _plans() -> list[BandPlan]:
    cal = EnergyCalibration.linear(0.75)
    plans = [band_plan(fwhm_channels(4096, cal, get_preset(d).resolution)) for d in ("czt", "nai")]
    ch = np.arange(1024.0)
    plans.append(band_plan(np.full(1024, 9.0)))  # one band: its kernel is the longest
    plans.append(band_plan(6.0 + 4.0 * np.sin(ch / 90.0) ** 2))  # FWHM not monotonic
    plans.append(band_plan(np.full(40, 2.0)))  # shorter than the padding
    return plans


@pytest.mark.parametrize("scale", [0.3, 5.0, 300.0, 2.0e3])
def test_taps_equal_convolution(scale: float) -> None:
    rng = np.random.default_rng(int(scale * 10))
    for plan in _plans():
        n = plan.fwhm_ch.size
        shape = 1.0 + np.exp(-np.arange(n) / (0.2 * n)) + np.sin(np.arange(n) / 37.0) ** 2
        counts = rng.poisson(scale * shape).astype(float)
        counts[: n // 50] = 0.0  # an LLD cut-off: runs of zeros
        taps = _second_difference_taps(counts, plan)
        assert taps is not None
        s, padded, t1 = taps
        np.testing.assert_array_equal(s[:-1], _convolved(counts, plan))
        assert s[-1] == -np.inf
        np.testing.assert_array_equal(padded, _padded(counts, plan.half_max))
        np.testing.assert_array_equal(t1[_LEAD:], np.cumsum(padded))
        # The screen's bound never exceeds F² = Σ C² N (here at every channel).
        ends = t1[plan.screen_idx]
        bound = plan.screen_m * (ends[:, 1] - ends[:, 0])
        var = mariscotti(counts, plan.fwhm_ch, plan=plan)[1] ** 2
        assert np.all(bound <= var * (1.0 + 1e-12) + 1e-9)
        assert np.all(plan.screen_m > 0.0)


def test_only_exact_counts_take_the_taps() -> None:
    plan = _plans()[0]
    counts = np.random.default_rng(5).poisson(40.0, 4096).astype(float)
    assert _exact_counts(counts)
    for bad in (counts + 0.25, counts - 50.0, np.where(counts > 60, np.nan, counts)):
        assert not _exact_counts(bad)
    # Integers, but a third running sum too large to be exact (or a count too large for the
    # convolution to be): the convolution, whose result the taps would have to equal.
    for big in (np.full(4096, 1.0e9), np.where(np.arange(4096) == 4000, 1.0e13, counts)):
        assert _exact_counts(big)
        assert _second_difference_taps(big, plan) is None
    # Whichever way S is computed, it is the convolution's.
    for c in (counts + 0.25, counts - 50.0, np.full(4096, 1.0e9)):
        np.testing.assert_array_equal(_second_difference(c, plan)[0][:-1], _convolved(c, plan))


def test_search_on_taps_equals_search_by_convolution(monkeypatch: pytest.MonkeyPatch) -> None:
    """The same spectrum searched with S by taps and, taps disabled, by convolution: the
    candidates agree exactly, for the default search and the resolution estimate's."""
    preset = get_preset("czt")
    cal = EnergyCalibration.linear(0.75)
    rng = np.random.default_rng(8)
    lines = norm_background(500.0, 300.0, 200.0, preset.efficiency)
    lines += [Line(661.7, 3000.0), Line(1173.2, 900.0), Line(1332.5, 800.0)]
    sp = synthesize(rng, lines, calibration=cal, resolution=preset.resolution)
    plan = band_plan(fwhm_channels(sp.n_channels, cal, preset.resolution))
    assert _exact_counts(sp.counts)
    kinds = ({}, {"threshold": 4.0, "allow_doublet_lobes": False})
    fast = [search_channels(sp.counts, plan.fwhm_ch, plan=plan, **kw) for kw in kinds]
    monkeypatch.setattr(search, "_second_difference_taps", lambda counts, plan: None)
    slow = [search_channels(sp.counts, plan.fwhm_ch, plan=plan, **kw) for kw in kinds]
    for a, b in zip(fast, slow, strict=True):
        assert len(a) >= 3
        for f in ("index", "centroid_ch", "significance", "fwhm_ch"):
            x, y = getattr(a, f), getattr(b, f)
            assert x.dtype == y.dtype
            np.testing.assert_array_equal(x, y)
