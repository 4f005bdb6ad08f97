"""Survey coverage from tracks: cells of the line spacing that a track point falls in."""

from __future__ import annotations

import numpy as np
import pytest

from shared.swarm.coverage import area_coverage


def _lanes(rows_m: list[float]) -> np.ndarray:
    east = np.linspace(0.0, 30.0, 301)
    return np.concatenate([np.column_stack([east, np.full_like(east, r)]) for r in rows_m])


def test_every_lane_flown_covers_all_and_a_skipped_lane_its_row() -> None:
    assert area_coverage(_lanes([2.5, 7.5, 12.5]), (0.0, 0.0), (30.0, 15.0), 5.0) == 1.0
    assert area_coverage(_lanes([2.5, 12.5]), (0.0, 0.0), (30.0, 15.0), 5.0) == pytest.approx(2 / 3)


def test_points_outside_or_not_finite_count_nothing() -> None:
    points = np.array([[-5.0, 2.0], [np.nan, 3.0], [40.0, 7.0]])
    assert area_coverage(points, (0.0, 0.0), (30.0, 15.0), 5.0) == 0.0
    with pytest.raises(ValueError):
        area_coverage(points, (0.0, 0.0), (0.0, 15.0), 5.0)
