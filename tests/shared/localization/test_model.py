"""The likelihood's analytic gradient and Hessian against central finite differences."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from shared.localization.model import Channel, Data, mean_counts, nll, nll_grad_hess
from shared.localization.obstacles import box_path_length_m


def _data(rng: np.random.Generator, height_m: float) -> Data:
    n = 400
    e = rng.uniform(0, 40, n)
    no = rng.uniform(0, 40, n)
    return Data(e, no, np.full(n, height_m), np.full(n, 0.5), rng.poisson(20, n).astype(float))


@pytest.mark.parametrize("height_m", [0.0, 5.0])
@pytest.mark.parametrize("fit_background", [True, False])
@pytest.mark.parametrize("with_offset", [False, True, "profiled"])
def test_gradient_and_hessian_match_finite_differences(height_m, fit_background, with_offset):
    rng = np.random.default_rng(3)
    data = _data(rng, height_m)
    if with_offset:  # a continuum of the order of the counts themselves
        data = replace(data, offset_counts=rng.uniform(0.0, 15.0, data.n))
    if with_offset == "profiled":  # measured in side windows: some saw nothing (o = v = 0)
        off = np.where(rng.random(data.n) < 0.2, 0.0, rng.poisson(8.0, data.n).astype(float))
        data = replace(data, offset_counts=off, offset_var_counts=off.copy(), default_ratio=1.0)
    ch = Channel(0.0093)
    theta = np.array([18.3, 21.7, np.log(2e4), 9.1, 31.2, np.log(7e3)])
    bg = None
    if fit_background:
        theta = np.append(theta, np.log(3.0))
    else:
        bg = 3.0
    _, grad, hess = nll_grad_hess(data, theta, 2, ch, bg)
    eps = 1e-5
    eye = np.eye(theta.size)
    num_g = np.array(
        [(nll(data, theta + eps * u, 2, ch, bg) - nll(data, theta - eps * u, 2, ch, bg)) / (2 * eps)
         for u in eye]
    )  # fmt: skip
    num_h = np.array(
        [(nll_grad_hess(data, theta + eps * u, 2, ch, bg)[1]
          - nll_grad_hess(data, theta - eps * u, 2, ch, bg)[1]) / (2 * eps) for u in eye]
    )  # fmt: skip
    assert np.allclose(grad, num_g, rtol=1e-5, atol=1e-4 * np.abs(grad).max())
    assert np.allclose(hess, num_h, rtol=1e-4, atol=1e-5 * np.abs(hess).max())


def test_mean_counts_is_inverse_square_with_air():
    # One detector 10 m from a 1e4 cps@1m source, 2 s live, 1 cps background: by hand.
    data = Data(np.array([10.0]), np.array([0.0]), np.array([0.0]), np.array([2.0]), np.zeros(1))
    m = mean_counts(data, np.array([0.0, 0.0, np.log(1e4)]), 1, Channel(0.01), 1.0)
    assert m[0] == pytest.approx(2.0 * (1.0 + 1e4 * np.exp(-0.1) / 100.0))


def test_offset_adds_to_the_mean_and_bins_sum_it():
    # The same detector with 7 known continuum counts: m = 7 + the value by hand above.
    data = Data(
        np.array([10.0]), np.array([0.0]), np.array([0.0]), np.array([2.0]), np.zeros(1),
        offset_counts=np.array([7.0]),
    )  # fmt: skip
    m = mean_counts(data, np.array([0.0, 0.0, np.log(1e4)]), 1, Channel(0.01), 1.0)
    assert m[0] == pytest.approx(7.0 + 2.0 * (1.0 + 1e4 * np.exp(-0.1) / 100.0))
    four = Data(
        np.array([0.1, 0.2, 5.1, 5.2]), np.zeros(4), np.zeros(4), np.ones(4), np.arange(4.0),
        offset_counts=np.array([1.0, 2.0, 3.0, 4.0]),
    )  # fmt: skip
    cells = four.binned(1.0)
    assert cells.offset_counts is not None
    assert sorted(cells.offset_counts.tolist()) == [3.0, 7.0]
    assert (
        Data(four.east_m, four.north_m, four.height_m, four.live_time_s, four.counts)
        .binned(1.0)
        .offset_counts
        is None
    )


def test_box_path_length_by_hand():
    # A ray along y = 5 through the box [2, 4] × [0, 10] crosses 2 m of it; a ray above misses.
    px, py = np.array([10.0, 10.0]), np.array([5.0, 12.0])
    z = box_path_length_m((2.0, 0.0), (4.0, 10.0), 0.0, 5.0, px, py)
    assert z[0] == pytest.approx(2.0)
    # (0, 5) → (10, 12): y = 5 + 0.7 x, inside x ∈ [2, 4] while y ≤ 10 → chord over x ∈ [2, 4]
    assert z[1] == pytest.approx(2.0 * np.hypot(1.0, 0.7))
