"""Gradient estimators, filters and the cooperative Kalman filter."""

import math

import numpy as np
import pytest

from shared.swarm.filters import AngleMovingAverage, InformationAverage
from shared.swarm.gradient import circle_gradient, information, log_rate, plane_fit
from shared.swarm.kalman import CooperativeKalman
from shared.swarm.types import MemberReading


def _circle(n, r, phase=0.3):
    return [
        (r * math.cos(phase + 2 * math.pi * k / n), r * math.sin(phase + 2 * math.pi * k / n))
        for k in range(n)
    ]


@pytest.mark.parametrize("n", [3, 4, 5, 8])
@pytest.mark.parametrize("r", [0.5, 2.0, 7.0])
def test_circle_constant_is_exact_for_a_linear_field(n, r):
    g = (0.37, -1.25)
    offsets = _circle(n, r)
    values = [4.0 + g[0] * x + g[1] * y for x, y in offsets]
    gx, gy = circle_gradient(values, offsets, r)
    assert gx == pytest.approx(g[0], rel=1e-12, abs=1e-12)
    assert gy == pytest.approx(g[1], rel=1e-12, abs=1e-12)


def test_seed_printed_constant_is_off_by_a_length():
    # Eq. 2 as printed: (2/(π r²)) Σ T p Δs with Δs = 2πr/N gives (4/(N r)) Σ T p — not a gradient.
    r, n = 2.0, 3
    offsets = _circle(n, r)
    values = [x for x, _ in offsets]  # ∇T = (1, 0)
    gx, _ = circle_gradient(values, offsets, r)
    printed = (
        2
        / (math.pi * r * r)
        * sum(v * p[0] for v, p in zip(values, offsets, strict=True))
        * (2 * math.pi * r / n)
    )
    assert gx == pytest.approx(1.0)
    assert printed == pytest.approx(2 * r)  # off by the factor 2r: dimensionally wrong


def test_plane_fit_exact_for_uneven_positions_and_circle_is_not():
    rng = np.random.default_rng(1)
    offsets = [tuple(p) for p in rng.uniform(-3, 3, size=(5, 2))]
    g = (0.8, 0.1)
    values = [1.0 + g[0] * x + g[1] * y for x, y in offsets]
    _, gx, gy, rank = plane_fit(values, offsets, [1, 2, 3, 4, 5])
    assert rank == 3
    assert (gx, gy) == pytest.approx(g)
    cx, cy = circle_gradient(values, offsets, 2.0)
    assert math.hypot(cx - g[0], cy - g[1]) > 0.05


def test_plane_fit_with_a_lost_member():
    # Four members evenly spaced, one lost: the three left are not evenly spaced on the circle.
    offsets = _circle(4, 2.0)[:3]
    g = (-0.4, 0.9)
    values = [2.0 + g[0] * x + g[1] * y for x, y in offsets]
    _, gx, gy, rank = plane_fit(values, offsets, [1.0, 1.0, 1.0])
    assert rank == 3 and (gx, gy) == pytest.approx(g)
    # Two left: only the baseline component is observable.
    two = [(2.0, 0.0), (-2.0, 0.0)]
    _, gx, gy, rank = plane_fit([g[0] * 2, -g[0] * 2], two, [1.0, 1.0])
    assert rank == 2 and gx == pytest.approx(g[0]) and gy == pytest.approx(0.0)
    _, _, _, rank = plane_fit([1.0], [(0.0, 0.0)], [1.0])
    assert rank == 1


def test_log_rate_uses_counts_and_live_time():
    r = MemberReading("a", 0, 0, rate_cps=999.0, counts=99.5, live_time_s=0.5)
    v, w = log_rate(r)
    assert v == pytest.approx(math.log(200.0)) and w == pytest.approx(100.0)
    v0, _ = log_rate(MemberReading("a", 0, 0, rate_cps=0.0, counts=0.0, live_time_s=1.0))
    assert math.isfinite(v0)
    v1, w1 = log_rate(MemberReading("a", 0, 0, rate_cps=50.0, counts=0.0, live_time_s=0.0))
    assert v1 == pytest.approx(math.log(50.0)) and w1 == 1.0


def test_information_is_inverse_covariance_of_the_plane_fit():
    rng = np.random.default_rng(2)
    offsets = _circle(3, 2.0)
    weights = [400.0, 300.0, 500.0]
    g_true = np.array([0.1, -0.05])
    est = []
    for _ in range(4000):
        vals = [
            5 + g_true @ p + rng.normal(0, 1 / math.sqrt(w))
            for p, w in zip(offsets, weights, strict=True)
        ]
        est.append(plane_fit(vals, offsets, weights)[1:3])
    cov = np.cov(np.array(est).T)
    jxx, jxy, jyy = information(offsets, weights)
    predicted = np.linalg.inv([[jxx, jxy], [jxy, jyy]])
    assert np.allclose(cov, predicted, rtol=0.1, atol=1e-7)


def test_information_average_grows_window_when_information_is_low():
    avg = InformationAverage(min_window_s=0.5, max_window_s=4.0)
    for k in range(100):
        mean, sigma = avg.update_vector(k * 0.1, (1.0, 0.0), (10.0, 0.0, 10.0), 0.01, (1.0, 0.0))
    # 10 per tick: 40 ticks in the max window → σ_angle = 1/sqrt(400) = 0.05 > target
    assert mean == pytest.approx((1.0, 0.0))
    assert sigma == pytest.approx(1 / math.sqrt(41 * 10), rel=0.05)
    strong = InformationAverage(0.5, 4.0)
    for k in range(100):
        _, sigma = strong.update_vector(k * 0.1, (1.0, 0.0), (1e4, 0.0, 1e4), 0.01)
    assert sigma <= 0.01
    level = InformationAverage(0.0, 2.0)
    values = [level.update_scalar(k * 0.1, float(k % 2), 1.0, 0.001)[0] for k in range(50)]
    assert values[-1] == pytest.approx(0.5, abs=0.05)


def test_angle_average_wraps():
    avg = AngleMovingAverage(1.0)
    avg.update(0.0, math.radians(179))
    out = avg.update(0.1, math.radians(-179))
    assert abs(abs(out) - math.pi) < 1e-9


def test_kalman_learns_gradient_and_curvature_of_a_point_source():
    # ln T = ln S − 2 ln d: at distance 10 m the level curve is a circle of radius 10 m.
    src = np.array([0.0, 0.0])
    kf = CooperativeKalman()
    center = np.array([10.0, 0.0])
    prev = center.copy()
    rng = np.random.default_rng(3)
    for k in range(400):
        ang = 0.1 * k / 10  # the centre moves round the contour at 1 m/s
        center = 10.0 * np.array([math.cos(ang), math.sin(ang)])
        phase = 0.3 * k * 0.1
        offsets = _circle(3, 2.0, phase)
        vals = [
            math.log(1e5) - 2 * math.log(np.linalg.norm(center + p - src)) + rng.normal(0, 0.01)
            for p in offsets
        ]
        kf.predict(*(center - prev), 0.1)
        kf.update(vals, offsets, [1e-4] * 3)
        prev = center
    gx, gy = kf.gradient
    true = -2 * center / 100.0
    assert math.degrees(abs(math.atan2(gy, gx) - math.atan2(true[1], true[0]))) < 3
    assert 1 / abs(kf.curvature_per_m()) == pytest.approx(10.0, rel=0.2)
    assert kf.curvature_per_m() < 0  # around a maximum
