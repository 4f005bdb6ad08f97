"""The map estimated from the measurements: its contour against the known field."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from shared.mapping.rate_map import MapOptions, Samples, contour_enu, rate_map, samples
from tests.services.ground_station.synthetic import (
    LEVEL_CPS,
    SOURCE_M,
    spiral_recording,
    true_radius_m,
)


def _radii(lines: list[np.ndarray]) -> np.ndarray:
    return np.hypot(*(np.concatenate(lines) - np.array(SOURCE_M)).T)


@pytest.mark.parametrize("turns", [6.0, 4.0])
def test_estimated_contour_lies_on_the_true_one(turns: float) -> None:
    rec = spiral_recording(turns=turns, clyc=False, spectra=False)
    data = samples(rec.sorted_fused(), "gross")
    assert len(data) == 3 * 1500
    lines = contour_enu(rate_map(data), LEVEL_CPS)
    assert len(lines) == 1
    assert np.allclose(lines[0][0], lines[0][-1])  # closed about the source
    radius = _radii(lines)
    r_true = true_radius_m()
    rel = radius / r_true - 1
    assert abs(rel.mean()) < 0.015
    assert np.sqrt(np.mean(rel**2)) < 0.03
    assert np.abs(rel).max() < 0.08


def test_roi_stale_and_other_sensors_are_selected() -> None:
    rec = spiral_recording(duration_s=5.0, n_uas=1, clyc=True, spectra=False)
    gross = samples(rec.sorted_fused(), "gross")
    roi = samples(rec.sorted_fused(), "cs137_662")
    assert len(gross) == len(roi) == 50  # the CLYC windows are not the followed sensor
    assert roi.counts.sum() < gross.counts.sum()
    assert len(samples(rec.sorted_fused(), "no_such_roi")) == 0
    held = rec.fused["uas0"][0]
    rec.fused["uas0"][0] = type(held)(
        **{**{f: getattr(held, f) for f in held.__struct_fields__}, "stale": True}
    )
    assert len(samples(rec.sorted_fused(), "gross")) == 49


def test_cells_far_from_every_measurement_are_not_mapped() -> None:
    east = np.concatenate([np.linspace(0, 10, 101), np.linspace(0, 10, 101)])
    north = np.concatenate([np.zeros(101), np.full(101, 30.0)])
    data = Samples(east, north, np.full(202, 10.0), np.full(202, 0.1), "gross")
    m = rate_map(data, MapOptions(mask_radius_m=3.0))
    row_mid = np.argmin(np.abs(m.north_m - 15.0))
    assert np.isnan(m.rate_cps[row_mid]).all()
    row_line = np.argmin(np.abs(m.north_m - 0.0))
    col = np.argmin(np.abs(m.east_m - 5.0))
    assert m.rate_cps[row_line, col] == pytest.approx(100.0, rel=1e-6)  # uniform field: exact
    assert np.isnan(m.rate_cps[0, 0])


def test_zero_count_windows_and_empty_input() -> None:
    data = Samples(np.linspace(0, 5, 51), np.zeros(51), np.zeros(51), np.full(51, 0.1), "gross")
    m = rate_map(data)
    assert np.nanmax(m.rate_cps) <= MapOptions().floor_cps * 1.0001
    empty = Samples(np.zeros(0), np.zeros(0), np.zeros(0), np.zeros(0), "gross")
    with pytest.raises(ValueError, match="no measurements"):
        rate_map(empty)
    with pytest.raises(ValueError, match="level"):
        contour_enu(m, 0.0)


def test_a_wide_area_gives_coarse_cells_and_a_bounded_map() -> None:
    rng = np.random.default_rng(3)
    east = np.concatenate([np.linspace(0, 50, 200), np.linspace(5000, 5050, 200)])
    north = np.zeros(400)
    counts = rng.poisson(np.where(east < 100, 5.0, 50.0)).astype(float)
    data = Samples(east, north, counts, np.full(400, 0.1), "gross")
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no overflow, no division by zero
        m = rate_map(data)
    assert m.cell_m == pytest.approx((5050 + 8) / 400)
    mapped = m.rate_cps[np.isfinite(m.rate_cps)]
    assert mapped.size > 0
    assert mapped.min() >= MapOptions().floor_cps
    assert mapped.max() <= (counts / 0.1).max()
