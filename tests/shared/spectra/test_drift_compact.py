"""Tracker parts are kept as exact, narrow integers (`compact_counts`), not float64 copies."""

from __future__ import annotations

import numpy as np
import pytest

from shared.spectra import EnergyCalibration, GainDriftTracker
from shared.spectra.drift import compact_counts
from shared.spectra.presets import get_preset
from shared.spectra.synthetic import Line, synthesize

CZT = get_preset("czt").resolution


@pytest.mark.parametrize(
    ("top", "dtype"), [(0, np.uint8), (255, np.uint8), (256, np.uint16), (70_000, np.uint32)]
)
def test_compact_counts_are_exact_in_the_narrowest_type(top, dtype) -> None:
    counts = np.array([0.0, 3.0, float(top), 1.0])
    packed = compact_counts(counts)
    assert packed.dtype == dtype
    np.testing.assert_array_equal(packed.astype(np.float64), counts)


@pytest.mark.parametrize(
    "counts", [[0.5, 2.0], [-1.0, 2.0], [2.0**33, 1.0], [np.nan, 1.0], [np.inf, 1.0], []]
)
def test_counts_that_are_not_small_whole_numbers_stay_float64(counts) -> None:
    values = np.array(counts, dtype=np.float64)
    packed = compact_counts(values)
    assert packed.dtype == np.float64
    np.testing.assert_array_equal(packed, values)
    assert packed is not values


def test_the_window_sum_is_the_sum_of_its_last_parts() -> None:
    """Parts stored narrow and subtracted when they leave: the tracker's window is exactly
    the float sum of the spectra still in it (whole counts: no rounding anywhere)."""
    rng = np.random.default_rng(8)
    cal = EnergyCalibration.linear(0.75)
    tracker = GainDriftTracker(CZT, window_s=20.0)
    fed = []
    for k in range(12):
        sp = synthesize(
            rng, [Line(1460.8, 40 * (k + 1))], calibration=cal, resolution=CZT, live_time_s=5.0
        )
        fed.append(sp.counts)
        tracker.update(sp)
    assert tracker.live_time_s == pytest.approx(20.0)
    np.testing.assert_array_equal(tracker._sum, np.sum(fed[-4:], axis=0))
