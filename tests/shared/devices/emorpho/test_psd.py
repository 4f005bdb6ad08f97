"""PSD: FOM estimate, neutron counting, boundary, gain self-calibration, incremental tracker."""

from __future__ import annotations

import math

import numpy as np
import pytest

from services.sim.emulators.emorpho.model import ClycModel
from shared.devices.emorpho.listmode import decode_buffers
from shared.devices.emorpho.psd import (
    NEUTRON_PEAK_KEVEE,
    PsdHistogram,
    PsdTracker,
    TwoGaussian,
    classify_neutrons,
    estimate,
    figure_of_merit,
    neutrons_in_histogram,
    otsu_split,
    psd_ratio,
)
from tests.clyc_helpers import capture


def _estimate(data: bytes, kev_per_bin: float | None = None):
    ev = decode_buffers(data)
    hist = PsdHistogram()
    hist.add(ev.energy, ev.short_sum)
    return ev, hist, estimate(hist, kev_per_bin)


@pytest.mark.parametrize("fom", [1.5, 2.0, 2.5, 3.0])
def test_fom_within_5_percent_of_truth(fom: float) -> None:
    data, truth = capture(fom=fom)
    assert truth.neutrons >= 2000
    _, _, est = _estimate(data, 1.25)
    assert est.status == "ok"
    assert est.fom == pytest.approx(fom, rel=0.05)
    assert 0 < est.fom_unc < 0.05 * fom


def test_neutron_count_within_1_percent_at_fom_2_3() -> None:
    data, truth = capture(fom=2.3)
    ev, hist, est = _estimate(data)
    is_n = classify_neutrons(ev.energy, ev.short_sum, est)
    assert int(is_n.sum()) == pytest.approx(truth.neutrons, rel=0.01)
    assert neutrons_in_histogram(hist, est) == pytest.approx(truth.neutrons, rel=0.01)


def test_boundary_lies_between_the_populations() -> None:
    data, _ = capture(fom=2.3)
    _, _, est = _estimate(data)
    m = ClycModel()
    assert est.fit is not None
    assert est.fit.mu_gamma == pytest.approx(m.mu_gamma, abs=0.01)
    assert est.fit.mu_neutron == pytest.approx(m.mu_neutron, abs=0.01)
    assert est.fit.mu_gamma + 4 * est.fit.sigma_gamma < est.boundary
    assert est.boundary < est.fit.mu_neutron - 4 * est.fit.sigma_neutron


@pytest.mark.parametrize("gain", [0.9, 1.7])
def test_gain_self_calibrates_from_the_neutron_peak(gain: float) -> None:
    data, _ = capture(kev_per_bin=gain)
    _, _, est = _estimate(data)
    assert est.gain_source == "self-calibrated"
    assert est.gain_keV_per_bin == pytest.approx(gain, rel=0.01)
    assert est.neutron_peak_keVee == pytest.approx(NEUTRON_PEAK_KEVEE)


def test_given_gain_reports_measured_peak() -> None:
    data, _ = capture(kev_per_bin=1.25)
    _, _, est = _estimate(data, kev_per_bin=1.25)
    assert est.gain_source == "given"
    assert est.neutron_peak_keVee == pytest.approx(3200, rel=0.01)
    fwhm_true = ClycModel().neutron_fwhm_frac * 3200
    assert est.neutron_fwhm_keVee == pytest.approx(fwhm_true, rel=0.1)


def test_gammas_only_gives_no_neutron_peak() -> None:
    data, _ = capture(neutron_cps=0.0)
    ev, _, est = _estimate(data)
    assert est.status == "no neutron peak"
    assert est.boundary is None and est.fom is None
    assert not classify_neutrons(ev.energy, ev.short_sum, est).any()


def test_tracker_converges_to_offline_estimate() -> None:
    data, truth = capture(fom=2.3)
    ev = decode_buffers(data)
    tracker = PsdTracker(kev_per_bin=1.25)
    n_found = 0
    step = 20 * 340
    for i in range(0, len(ev), step):
        n_found += int(tracker.update(ev.energy[i : i + step], ev.short_sum[i : i + step]).sum())
    assert tracker.estimate.status == "ok"
    assert tracker.estimate.fom == pytest.approx(2.3, rel=0.05)
    # early batches were classified before a model existed: a small shortfall only
    assert 0.9 * truth.neutrons < n_found <= truth.neutrons * 1.01


def test_psd_ratio_is_tail_over_total() -> None:
    r = psd_ratio(np.array([100, 400, 7], np.uint16), np.array([75, 100, 7], np.uint16))
    assert r.tolist() == pytest.approx([0.25, 0.75, 0.0])


def test_otsu_splits_two_clusters() -> None:
    h = np.zeros(100)
    h[20:25] = 50
    h[70:80] = 10
    t = otsu_split(h)
    assert 25 <= t <= 70


def test_fom_uncertainty_shrinks_with_counts() -> None:
    small = TwoGaussian(0.5, 0.25, 0.03, 100, 0.5, 0.55, 0.03, 100, 1)
    big = TwoGaussian(0.5, 0.25, 0.03, 10000, 0.5, 0.55, 0.03, 10000, 1)
    f1, u1 = figure_of_merit(small)
    f2, u2 = figure_of_merit(big)
    assert f1 == f2 == pytest.approx(0.30 / (2 * math.sqrt(2 * math.log(2)) * 0.06))
    assert u2 == pytest.approx(u1 / 10)


def test_estimate_validates_arguments() -> None:
    hist = PsdHistogram()
    with pytest.raises(ValueError, match="kev_per_bin"):
        estimate(hist, kev_per_bin=-1.0)
    with pytest.raises(ValueError, match="window_frac"):
        estimate(hist, window_frac=1.5)
    assert estimate(hist).status == "no neutron peak"


def test_saturated_neutron_peak_claims_no_gain() -> None:
    data, truth = capture(kev_per_bin=0.7)  # 3200 keVee lands beyond bin 4095
    ev, _, est = _estimate(data)
    assert est.saturated
    assert est.gain_keV_per_bin is None and est.gain_source == "none"
    assert est.neutron_peak_keVee is None
    n = int(classify_neutrons(ev.energy, ev.short_sum, est).sum())
    assert n == pytest.approx(truth.neutrons, rel=0.01)  # still counted


def test_histogram_small_and_large_adds_agree() -> None:
    """Scatter-add (live windows) and dense bincount (whole captures) fill the same cells."""
    ev = decode_buffers(capture(gamma_cps=100_000.0, neutron_cps=5_000.0, duration_s=4.0)[0])
    assert len(ev) >= 1024 * 1024 // 4  # large enough for the dense path in one call
    dense, sparse = PsdHistogram(), PsdHistogram()
    dense.add(ev.energy, ev.short_sum)
    for i in range(0, len(ev), 2000):
        sparse.add(ev.energy[i : i + 2000], ev.short_sum[i : i + 2000])
    assert np.array_equal(dense.counts, sparse.counts) and dense.total == len(ev)
