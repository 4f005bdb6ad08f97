"""Currie limits and the gain-drift estimator."""

from __future__ import annotations

import numpy as np
import pytest

from shared.spectra import EnergyCalibration, GainDriftTracker, currie_limits, estimate_gain
from shared.spectra.presets import get_preset
from shared.spectra.synthetic import Line, synthesize

CZT = get_preset("czt").resolution


def test_currie_no_peak_vs_peak() -> None:
    rng = np.random.default_rng(2)
    cal = EnergyCalibration.linear(0.75)
    bg = synthesize(rng, [], calibration=cal, resolution=CZT)
    r = currie_limits(bg.counts, cal, 661.7, 12.6, live_time_s=300.0)
    assert not r.detected and r.detection_limit > 2 * r.critical_level > 0
    pk = synthesize(
        rng, [Line(661.7, 3.0 * r.detection_limit_area)], calibration=cal, resolution=CZT
    )
    assert currie_limits(pk.counts, cal, 661.7, 12.6).detected


def test_gain_drift_recovered() -> None:
    rng = np.random.default_rng(4)
    true_cal = EnergyCalibration.linear(0.75)
    lines = [Line(609.3, 3000), Line(1460.8, 4000), Line(2614.5, 2000)]
    sp = synthesize(rng, lines, calibration=true_cal, resolution=CZT)
    drifted = sp.with_calibration(EnergyCalibration.linear(0.75 * 1.02))  # device thinks 2 % more
    est = estimate_gain(drifted, CZT)
    assert est is not None and len(est.lines_keV) == 3
    assert abs(est.gain - 1 / 1.02) < 3 * est.gain_unc + 1e-3


def test_tracker_accumulates_until_lines_show() -> None:
    rng = np.random.default_rng(6)
    cal = EnergyCalibration.linear(0.75)
    tracker = GainDriftTracker(CZT, window_s=60.0)
    results = []
    for _ in range(20):
        sp = synthesize(
            rng,
            [Line(1460.8, 12)],
            calibration=cal,
            resolution=CZT,
            live_time_s=5.0,
            background_per_keV=20.0,
        )
        results.append(tracker.update(sp))
    assert results[0] is None and results[-1] is not None
    assert abs(results[-1].gain - 1.0) < 0.01
    assert tracker.live_time_s <= 60.0 + 5.0


def test_currie_explicit_roi_and_bad_input() -> None:
    cal = EnergyCalibration.linear(1.0)
    counts = np.full(2000, 100.0)
    r = currie_limits(counts, cal, 661.7, 12.0, roi_keV=(650.0, 674.0), live_time_s=10.0)
    assert r.roi_keV == (650.0, 674.0)
    assert r.gross_counts == 2400.0 and abs(r.net_counts) < 1e-9 and not r.detected
    # Paired background: sigma0 = sqrt(B (1 + n_roi / n_side)), L_D = k^2 + 2 k sigma0.
    sigma0 = np.sqrt(2400.0 * (1.0 + 24.0 / 36.0))
    assert abs(r.detection_limit - (1.6449**2 + 2 * 1.6449 * sigma0)) < 0.05
    assert abs(r.detection_limit_cps - r.detection_limit_area / 10.0) < 1e-9
    with pytest.raises(ValueError):
        currie_limits(counts, cal, 661.7, -1.0)
    with pytest.raises(ValueError):
        currie_limits(counts, cal, 661.7, 12.0, roi_keV=(700.0, 650.0))
