"""Detector response model: peak position and FWHM, Compton edge, backscatter, escape, sampler."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from services.sim.gamma_response import (
    Background,
    EventSampler,
    GammaLine,
    SpectrumBasis,
    backscatter_keV,
    compton_edge_keV,
    expected_spectrum,
    gr1_czt,
)

CS137 = 661.657
DET = gr1_czt()
ENERGY = DET.energy_keV(np.arange(DET.n_channels))


def _fwhm_channels(y: np.ndarray) -> float:
    """Full width at half maximum of a single peak, by linear interpolation of the crossings."""
    i = int(np.argmax(y))
    half = y[i] / 2.0
    lo = i
    while y[lo] > half:
        lo -= 1
    hi = i
    while y[hi] > half:
        hi += 1
    left = lo + (half - y[lo]) / (y[lo + 1] - y[lo])
    right = hi - 1 + (y[hi - 1] - half) / (y[hi - 1] - y[hi])
    return right - left


@pytest.mark.parametrize("energy_keV", [122.06, CS137, 1332.49])
def test_gaussian_photopeak_at_the_right_channel_with_the_right_fwhm(energy_keV: float) -> None:
    det = dataclasses.replace(DET, tail_fraction_662=0.0)
    peak = expected_spectrum(det, [GammaLine(energy_keV, 1000.0)]).components["photopeak"]
    keV_per_ch = 0.75
    assert abs(np.argmax(peak) - energy_keV / keV_per_ch) <= 0.5
    centroid = (peak * np.arange(det.n_channels)).sum() / peak.sum()
    assert centroid == pytest.approx(energy_keV / keV_per_ch, abs=0.02)
    fwhm_ch = float(det.fwhm_keV(energy_keV)) / keV_per_ch
    # Binning a Gaussian widens the measured FWHM by ~1/12 ch² in quadrature: allow 2 %.
    assert _fwhm_channels(peak) == pytest.approx(fwhm_ch, rel=0.02)


def test_gr1_resolution_is_below_2_percent_at_662() -> None:
    assert float(DET.fwhm_keV(CS137)) / CS137 < 0.02


def test_czt_tail_keeps_the_peak_but_adds_counts_below_it() -> None:
    no_tail = dataclasses.replace(DET, tail_fraction_662=0.0)
    with_tail = expected_spectrum(DET, [GammaLine(CS137, 1000.0)]).components["photopeak"]
    plain = expected_spectrum(no_tail, [GammaLine(CS137, 1000.0)]).components["photopeak"]
    assert abs(np.argmax(with_tail) - np.argmax(plain)) <= 1
    assert with_tail.sum() == pytest.approx(plain.sum(), rel=1e-3)  # same area, moved down
    below = (ENERGY > CS137 - 60) & (ENERGY < CS137 - 20)
    above = (ENERGY > CS137 + 20) & (ENERGY < CS137 + 60)
    assert with_tail[below].sum() > 20 * max(with_tail[above].sum(), 1e-12)
    assert with_tail[below].sum() > 10 * plain[below].sum()


@pytest.mark.parametrize("energy_keV", [CS137, 1173.23, 1460.82])
def test_compton_edge_at_the_klein_nishina_energy(energy_keV: float) -> None:
    compton = expected_spectrum(DET, [GammaLine(energy_keV, 1000.0)]).components["compton"]
    edge = compton_edge_keV(energy_keV)
    steepest = ENERGY[np.argmin(np.diff(compton))] + 0.375
    assert steepest == pytest.approx(edge, abs=0.5 * float(DET.fwhm_keV(edge)))
    assert compton_edge_keV(CS137) == pytest.approx(477.3, abs=0.1)
    beyond = ENERGY - 5 * float(DET.fwhm_keV(edge)) > edge
    assert compton[beyond].sum() < 1e-6 * compton.sum()


def test_backscatter_hump_is_between_180_and_250_keV() -> None:
    back = expected_spectrum(DET, [GammaLine(CS137, 1000.0)]).components["backscatter"]
    assert 180.0 <= ENERGY[np.argmax(back)] <= 250.0
    assert backscatter_keV(CS137) == pytest.approx(184.3, abs=0.1)


def test_cdte_escape_peaks_for_low_energy_lines() -> None:
    sharp = dataclasses.replace(DET, fwhm_model_keV=(1.0, 0.0, 0.0))  # resolve the two peaks
    escape = expected_spectrum(sharp, [GammaLine(59.54, 1000.0)]).components["escape"]
    from scipy.signal import find_peaks

    peaks, _ = find_peaks(escape, height=escape.max() * 0.2)
    found = sorted(ENERGY[peaks])
    assert found == pytest.approx([59.54 - 27.47, 59.54 - 23.17], abs=0.75)
    high = expected_spectrum(DET, [GammaLine(CS137, 1000.0)]).components
    assert high["escape"].sum() < 1e-4 * high["photopeak"].sum()


def test_components_add_up_to_the_detected_rate() -> None:
    rate = 1000.0
    s = expected_spectrum(DET, [GammaLine(CS137, rate)])
    detected = rate * DET.efficiency_at(CS137)
    main = s.components["photopeak"] + s.components["escape"] + s.components["compton"]
    # Exact up to the few tenths of a count the resolution smears below channel 0 (E < 0).
    assert main.sum() == pytest.approx(detected, rel=2e-3)
    assert main.sum() <= detected
    assert s.components["photopeak"].sum() / main.sum() == pytest.approx(
        DET.peak_to_total_at(CS137), rel=1e-3
    )
    assert s.components["backscatter"].sum() == pytest.approx(
        detected * DET.backscatter_fraction, rel=1e-3
    )
    assert s.total_rate_cps == pytest.approx(sum(c.sum() for c in s.components.values()))


def test_design_rate_check_1ci_cs137_at_10m() -> None:
    # docs/design.md §6: ~800 cps in a 1 cm³ CZT at 10 m from 1 Ci Cs-137.
    photons = 3.7e10 * 0.851 / (4 * np.pi * 1000.0**2) * np.exp(-0.0093 * 10)  # per cm²
    s = expected_spectrum(DET, [GammaLine(CS137, photons)])
    main = s.total_rate_cps - s.components["backscatter"].sum()
    assert 700.0 < main < 900.0


def test_background_continuum_and_k40_line() -> None:
    bg = Background(continuum_cps=3.0, e_fold_keV=200.0, min_keV=30.0, k40_incident_cps=2.0)
    s = expected_spectrum(DET, [], bg)
    assert s.components["background"].sum() == pytest.approx(3.0, rel=1e-3)
    assert s.components["background"][ENERGY < 29.0].sum() == 0.0
    k40 = s.components["photopeak"]
    # The CZT tail pulls the maximum down by a little (~1.3 keV here, < 0.1 FWHM).
    assert abs(ENERGY[np.argmax(k40)] - 1460.82) <= 0.1 * float(DET.fwhm_keV(1460.82))


def test_basis_matches_the_direct_model() -> None:
    lines = [GammaLine(CS137, 300.0), GammaLine(1332.49, 50.0)]
    basis = SpectrumBasis(DET, [line.energy_keV for line in lines], Background())
    direct = expected_spectrum(DET, lines, Background()).total_cps
    np.testing.assert_allclose(basis.spectrum([300.0, 50.0]), direct, rtol=1e-9, atol=1e-12)
    with pytest.raises(ValueError, match="non-negative"):
        basis.spectrum([1.0])


def test_sampler_is_seeded_poisson_and_follows_the_shape() -> None:
    s = expected_spectrum(DET, [GammaLine(CS137, 1000.0)], Background())
    a = EventSampler(s.total_cps, np.random.default_rng(42))
    b = EventSampler(s.total_cps, np.random.default_rng(42))
    ta, ca = a.sample(5.0)
    tb, cb = b.sample(5.0)
    np.testing.assert_array_equal(ca, cb)
    np.testing.assert_array_equal(ta, tb)
    expected = s.total_rate_cps * 5.0
    assert abs(ca.size - expected) < 5 * np.sqrt(expected)
    assert np.all(np.diff(ta) >= 0) and ta.min() >= 0 and ta.max() < 5.0
    # Fraction of events in the photopeak region matches the model within 5 binomial sigma.
    region = (ENERGY > 640) & (ENERGY < 680)
    p = s.total_cps[region].sum() / s.total_rate_cps
    observed = np.count_nonzero(region[ca]) / ca.size
    assert abs(observed - p) < 5 * np.sqrt(p * (1 - p) / ca.size)


def test_sampler_validates_input() -> None:
    with pytest.raises(ValueError, match="finite"):
        EventSampler(np.array([1.0, np.nan]), np.random.default_rng(0))
    sampler = EventSampler(np.zeros(16), np.random.default_rng(0))
    assert sampler.sample(1.0)[1].size == 0
    with pytest.raises(ValueError, match=">= 0"):
        sampler.sample(-1.0)


def test_invalid_lines_and_detectors_are_refused() -> None:
    with pytest.raises(ValueError, match="energy"):
        GammaLine(-1.0, 1.0)
    with pytest.raises(ValueError, match="rate"):
        GammaLine(662.0, -5.0)
    with pytest.raises(ValueError, match="increase"):
        dataclasses.replace(DET, energy_cal_keV=(0.0, -0.75))
