"""The profiled continuum of an on/off window: the closed form against brute force.

Independent check: the on/off log-likelihood y ln(λ + c) − (λ + c) + B ln c − c/α is
maximised over c on a fine grid (no algebra shared with the closed form), and the profile's
derivatives in λ against finite differences of its value.
"""

from __future__ import annotations

import numpy as np
import pytest

from shared.localization.continuum import (
    median_ratio,
    profile_continuum,
    ratio_and_off,
    terms,
)

CASES = [  # λ, y, B, α
    (2.0, 7.0, 5.0, 1.0),
    (0.3, 0.0, 3.0, 1.0),
    (15.0, 2.0, 9.0, 0.5),
    (1e-3, 4.0, 4.0, 2.0),
    (4.0, 12.0, 0.0, 1.0),  # side windows empty: the excess over λ may be continuum
    (4.0, 3.0, 0.0, 1.0),  # ... or there is none
    (1e4, 1.2e4, 30.0, 1.0),  # large λ: the root's cancellation-free branch
]


def _loglik(lam, y, off, ratio, c):
    with np.errstate(divide="ignore", invalid="ignore"):
        term_b = np.where(off > 0, off * np.log(c), 0.0)
    return y * np.log(lam + c) - (lam + c) + term_b - c / ratio


@pytest.mark.parametrize(("lam", "y", "off", "ratio"), CASES)
def test_profile_is_the_maximum_over_the_continuum(lam, y, off, ratio):
    c_hat = profile_continuum(np.array([lam]), np.array([y]), np.array([off]), np.array([ratio]))
    top = max(3.0 * (y + off) + 10.0, 2.0 * c_hat[0] + 1.0)
    grid = np.linspace(1e-9, top, 400_001)
    best = grid[np.argmax(_loglik(lam, y, off, ratio, grid))]
    assert c_hat[0] == pytest.approx(best, abs=2.0 * top / 400_000 + 1e-9 * top)
    assert c_hat[0] >= 0.0


@pytest.mark.parametrize(("lam", "y", "off", "ratio"), CASES)
def test_derivatives_in_lambda_match_finite_differences(lam, y, off, ratio):
    def at(x):
        return terms(np.array([x]), np.array([y]), np.array([off]), np.array([ratio]))

    _, _, d1, d2 = at(lam)
    eps = 1e-6 * max(lam, 1.0)
    num1 = (at(lam + eps)[1][0] - at(lam - eps)[1][0]) / (2 * eps)
    num2 = (at(lam + eps)[2][0] - at(lam - eps)[2][0]) / (2 * eps)
    assert d1[0] == pytest.approx(num1, rel=1e-5, abs=1e-7)
    assert d2[0] == pytest.approx(num2, rel=1e-4, abs=1e-9)


def test_half_deviance_is_zero_when_both_windows_sit_on_their_means():
    # λ = 3, c = 5, α = 1: y = 8 and B = 5 are the means, so both Poisson terms vanish.
    c, half, d1, _ = terms(np.array([3.0]), np.array([8.0]), np.array([5.0]), np.array([1.0]))
    assert c[0] == pytest.approx(5.0) and half[0] == pytest.approx(0.0, abs=1e-12)
    assert d1[0] == pytest.approx(0.0, abs=1e-12)


def test_ratio_and_side_counts_from_the_sensors_offset_and_variance():
    # o = c_L N_L + c_R N_R, v = c_L² N_L + c_R² N_R with c_L = c_R = 0.8: α = 0.8, B = N_L + N_R.
    o = np.array([0.8 * 10, 0.0, 4.0])
    v = np.array([0.64 * 10, 0.0, 0.0])
    ratio, off = ratio_and_off(o, v, default_ratio=0.8)
    assert ratio.tolist() == pytest.approx([0.8, 0.8, 0.0])  # an exact offset is not profiled
    assert off.tolist() == pytest.approx([10.0, 0.0, 0.0])
    assert median_ratio(o, v) == pytest.approx(0.8)
    assert median_ratio(o, None) == 0.0 and median_ratio(np.zeros(3), np.zeros(3)) == 0.0
