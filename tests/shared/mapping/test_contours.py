"""`contour_metrics`: the centre's distance from the true contour, with gaps in the track.

The reference is analytic: a point source of S cps at 1 m, no air, no background, has its
level-L contour on the circle of radius sqrt(S / L).
"""

from __future__ import annotations

import math

import numpy as np

from shared.mapping.contours import contour_metrics
from shared.radiation_field import Field, PointSource

STRENGTH = 2.0e5
LEVEL = 500.0
RADIUS = math.sqrt(STRENGTH / LEVEL)


def _circle(n: int, radius: float) -> tuple[np.ndarray, np.ndarray]:
    t = np.arange(n) * 0.05
    a = np.linspace(0.0, 4 * math.pi, n)
    return t, np.column_stack([radius * np.cos(a), radius * np.sin(a)])


def test_rows_without_a_position_are_left_out_not_fatal() -> None:
    """A stretch where no member's fix was recorded (NaN centre) must not turn the RMS into
    NaN (a mission that flew the contour reported as never reaching it)."""
    field = Field(sources=(PointSource((0.0, 0.0), STRENGTH),), background_cps=0.0,
                  air_mu_per_m=0.0)  # fmt: skip
    t, centres = _circle(2000, RADIUS + 0.3)
    whole = contour_metrics(field, t, centres, LEVEL)
    gappy = centres.copy()
    gappy[700:780] = np.nan
    with_gap = contour_metrics(field, t, gappy, LEVEL)
    assert whole["contour_rmse_m"] is not None and with_gap["contour_rmse_m"] is not None
    assert abs(whole["contour_rmse_m"] - 0.3) < 0.05
    assert abs(with_gap["contour_rmse_m"] - 0.3) < 0.05
    assert with_gap["contour_max_error_m"] is not None
    assert math.isfinite(with_gap["contour_max_error_m"])
