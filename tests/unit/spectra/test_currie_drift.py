"""Currie limits and the gain-drift estimator."""

from __future__ import annotations

import numpy as np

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
