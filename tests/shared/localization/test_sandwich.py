"""Ellipses grow with the scatter the data really have, not below what Poisson gives.

Counts: the simulator's field (`shared/radiation_field.py`, inverse square and air) on a
lawnmower, drawn Poisson, or Poisson about a mean that itself wanders by 15 % from one metre of
track to the next (a gamma factor per 1 m of track: how a jittering window clock or a position
error looks in the counts). Neither the estimator's model code nor its likelihood makes them.
"""

from __future__ import annotations

import numpy as np

from shared.radiation_field import Field, PointSource
from tests.shared.localization.test_estimate import DT, fit, lawnmower

SOURCE = ((20.0, 12.0), 3.0e4)
JITTER = 0.15


def rates(e: np.ndarray, n: np.ndarray) -> np.ndarray:
    field = Field(sources=(PointSource(*SOURCE),), background_cps=2.0, air_mu_per_m=0.0093)
    return field.rate_cps(e, n) * DT


def major_m(e, n, counts) -> float:
    """The 95 % semi-major axis of the estimate nearest the true source."""
    est = fit(e, n, counts)
    assert est.status == "ok" and est.sources
    (x, y), _ = SOURCE
    near = min(est.sources, key=lambda s: np.hypot(s.east_m - x, s.north_m - y))
    return near.ellipse_95.major_m


def test_extra_scatter_widens_the_ellipse_and_poisson_keeps_it() -> None:
    e, n = lawnmower(40.0, 24.0, 4.0)
    mean = rates(e, n)
    poisson, wandering = [], []
    for seed in range(3):
        rng = np.random.default_rng(seed)
        poisson.append(major_m(e, n, rng.poisson(mean).astype(float)))
        metre = np.floor(np.cumsum(np.hypot(np.diff(e, prepend=e[0]), np.diff(n, prepend=n[0]))))
        factor = rng.gamma(1 / JITTER**2, JITTER**2, int(metre.max()) + 1)[metre.astype(int)]
        wandering.append(major_m(e, n, rng.poisson(mean * factor).astype(float)))
    assert np.median(wandering) > 1.5 * np.median(poisson), (wandering, poisson)


def test_the_scale_is_near_one_on_poisson_counts() -> None:
    from shared.localization.estimate import _prepare  # noqa: F401 — the module wires it
    from shared.localization.fit import Bounds, maximize_likelihood
    from shared.localization.model import Channel, Data, nll_grad_hess
    from shared.localization.sandwich import dispersion_scales

    e, n = lawnmower(40.0, 24.0, 4.0)
    counts = np.random.default_rng(7).poisson(rates(e, n)).astype(float)
    data = Data(e, n, np.zeros(e.size), np.full(e.size, DT), counts)
    channel = Channel(0.0093)
    start = np.array([19.0, 13.0, np.log(2.0e4), np.log(2.0)])
    best = maximize_likelihood(data, start, 1, channel, None, Bounds((-20, 60), (-20, 50)))
    _, _, hess = nll_grad_hess(data, best.theta, 1, channel, None)
    ((position, strength),) = dispersion_scales(
        data, best.theta, 1, np.linalg.inv(hess), channel, None
    )
    assert 1.0 <= position < 1.6 and 1.0 <= strength < 1.6
