"""The per-setup caches (search band plan, identification line tables, Currie windows) give
what the uncached code gives, and a cached table is not reused for a different setup."""

from __future__ import annotations

import numpy as np

from shared.spectra import EnergyCalibration, analyze, get_preset, load_library
from shared.spectra.analysis import band_plan_for, fwhm_channels
from shared.spectra.currie import currie_arrays, currie_geometry, currie_net_and_ld
from shared.spectra.fit import cumulative
from shared.spectra.identify import _LAST_TABLE, _TABLES
from shared.spectra.search import band_plan, mariscotti, search_channels
from shared.spectra.synthetic import Line, norm_background, synthesize


def _spectrum(seed: int = 3, det: str = "czt"):
    preset = get_preset(det)
    rng = np.random.default_rng(seed)
    lines = norm_background(400.0, 250.0, 150.0, preset.efficiency)
    lines += [Line(661.7, 4000.0), Line(1332.5, 1200.0)]
    cal = EnergyCalibration.linear(0.75)
    return synthesize(rng, lines, calibration=cal, resolution=preset.resolution), preset


def test_search_with_cached_plan_equals_search_without() -> None:
    sp, preset = _spectrum()
    fw = fwhm_channels(sp.n_channels, sp.calibration, preset.resolution)
    plain = search_channels(sp.counts, fw)
    plan = band_plan_for(sp.n_channels, sp.calibration, preset.resolution)
    assert plan is band_plan_for(sp.n_channels, sp.calibration, preset.resolution)
    cached = search_channels(sp.counts, plan.fwhm_ch, plan=plan)
    assert len(plain) >= 3
    for a, b in zip(
        (plain.index, plain.centroid_ch, plain.significance, plain.fwhm_ch),
        (cached.index, cached.centroid_ch, cached.significance, cached.fwhm_ch),
        strict=True,
    ):
        np.testing.assert_array_equal(a, b)
    assert not plan.fwhm_ch.flags.writeable


def test_mariscotti_matches_a_direct_convolution_per_channel() -> None:
    sp, preset = _spectrum()
    fw = fwhm_channels(sp.n_channels, sp.calibration, preset.resolution)
    s, f, widths = mariscotti(sp.counts, fw)
    plan = band_plan(fw)
    pad = plan.half_max
    padded = np.concatenate((np.full(pad, sp.counts[0]), sp.counts, np.full(pad, sp.counts[-1])))
    for i in (100, 1000, 2500, 3500):
        k = np.array([1.0, -2.0, 1.0])
        for _ in range(5):
            k = np.convolve(k, np.ones(int(widths[i])))
        h = (k.size - 1) // 2
        window = padded[i + pad - h : i + pad + h + 1]
        assert abs(s[i] - window @ k) <= 1e-9 * (window @ np.abs(k))
        assert window.sum() > 0
        assert abs(f[i] - np.sqrt(window @ (k * k))) <= 1e-9 * f[i]


def test_currie_from_geometry_equals_currie_arrays() -> None:
    sp, preset = _spectrum()
    e = load_library().line_energy_keV
    e = e[(e > 30.0) & (e < 2900.0)]
    f = preset.resolution.fwhm_keV(e)
    ref = currie_arrays(sp.counts, sp.calibration, e, f)["L_D_area"]
    roi, n_roi, n_sides, one_plus = currie_geometry(sp.calibration, sp.n_channels, e, f)
    _, got = currie_net_and_ld(cumulative(sp.counts), roi, n_roi, n_sides, one_plus)
    np.testing.assert_allclose(got, ref, rtol=1e-12)


def _clear_tables() -> None:
    _TABLES.clear()
    _LAST_TABLE[0] = None


def test_identification_tables_follow_the_detector_setup() -> None:
    # Each result is the same analysed fresh (tables cleared) and right after the other
    # detector's analysis: a table built for CZT (narrow windows, CZT efficiency) is never
    # used for NaI, nor the other way round.
    spectra = {"czt": _spectrum()[0], "nai": _spectrum(det="nai")[0]}
    fresh = {}
    for det in spectra:
        _clear_tables()
        fresh[det] = analyze(spectra[det], det).to_dict()
        assert "Cs137" in [n["name"] for n in fresh[det]["nuclides"]]
    for det, other in (("czt", "nai"), ("nai", "czt")):
        _clear_tables()
        analyze(spectra[det], det)
        assert analyze(spectra[other], other).to_dict() == fresh[other]
