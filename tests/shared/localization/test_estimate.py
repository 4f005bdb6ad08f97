"""The estimator on counts drawn from the simulator's field model (shared/radiation_field.py).

The field is the simulator's own implementation of the counting physics, written apart from
the estimator's model; Poisson draws from it are the test data.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from shared.localization import (
    Channel,
    EstimatorConfig,
    MeasurementError,
    Measurements,
    estimate_sources,
)
from shared.radiation_field import Field, PointSource

MU = 0.0093
DT = 0.05


def lawnmower(e_max: float, n_max: float, spacing: float, step: float = 0.1):
    xs, ys = [], []
    for i, row in enumerate(np.arange(spacing / 2, n_max, spacing)):
        x = np.arange(0.0, e_max, step)
        xs.append(x if i % 2 == 0 else x[::-1])
        ys.append(np.full(x.size, row))
    return np.concatenate(xs), np.concatenate(ys)


def draw(sources, e, n, seed=0, background=2.0):
    field = Field(
        sources=tuple(PointSource(p, s) for p, s in sources), background_cps=background,
        air_mu_per_m=MU,
    )  # fmt: skip
    rng = np.random.default_rng(seed)
    return rng.poisson(field.rate_cps(e, n) * DT).astype(float)


def fit(e, n, counts, **kw):
    meas = Measurements.from_arrays(
        e, n, np.full(e.size, DT), counts, usable=kw.pop("usable", None)
    )
    return estimate_sources(meas, Channel(MU), EstimatorConfig(k_max=4), **kw)


def test_one_source_found_once_not_split():
    e, n = lawnmower(40, 40, 5.0)
    est = fit(e, n, draw([((21.3, 18.7), 5e4)], e, n, seed=1))
    assert est.status == "ok"
    assert len(est.sources) == 1
    s = est.sources[0]
    assert math.hypot(s.east_m - 21.3, s.north_m - 18.7) < 0.2
    assert s.strength_cps_at_1m == pytest.approx(5e4, rel=0.05)
    assert not s.open
    # Next to a 5e4 cps source, 2 cps of background is weakly determined: within 3 σ.
    assert est.background_unc_cps is not None
    assert abs(est.background_cps - 2.0) < 3.0 * est.background_unc_cps


def test_weak_second_source_not_swallowed():
    e, n = lawnmower(50, 40, 5.0)
    sources = [((15.0, 20.0), 8e4), ((33.0, 21.0), 8e3)]  # 18 m apart, ten times weaker
    est = fit(e, n, draw(sources, e, n, seed=2))
    assert len(est.sources) == 2
    weak = est.sources[1]
    assert math.hypot(weak.east_m - 33.0, weak.north_m - 21.0) < 1.0
    assert weak.strength_cps_at_1m == pytest.approx(8e3, rel=0.25)


def test_unusable_measurements_are_left_out():
    e, n = lawnmower(40, 40, 5.0)
    counts = draw([((20.0, 20.0), 5e4)], e, n, seed=3)
    bad = np.zeros(e.size, bool)
    bad[::3] = True
    counts[bad] = 5000.0  # garbage where RTK was lost: must not be used
    est = fit(e, n, counts, usable=~bad)
    assert est.n_excluded == int(bad.sum())
    assert len(est.sources) == 1
    assert math.hypot(est.sources[0].east_m - 20.0, est.sources[0].north_m - 20.0) < 0.3


def test_source_outside_the_survey_is_flagged_open():
    e, n = lawnmower(30, 30, 5.0)
    est = fit(e, n, draw([((45.0, 15.0), 2e5)], e, n, seed=4))
    assert len(est.sources) == 1
    s = est.sources[0]
    assert "outside_hull" in s.flags and s.open


@pytest.mark.parametrize(
    ("e", "n", "counts", "why"),
    [
        (np.zeros(0), np.zeros(0), np.zeros(0), "usable measurements"),
        (np.full(50, 3.0), np.full(50, 4.0), np.ones(50), "span"),
        (np.linspace(0, 20, 50), np.zeros(50), np.zeros(50), "no counts"),
    ],
)
def test_degenerate_surveys_say_not_enough_data(e, n, counts, why):
    est = fit(e, n, counts)
    assert est.status == "not_enough_data"
    assert why in est.message
    assert est.sources == ()


def test_bad_arrays_are_rejected_with_their_name():
    with pytest.raises(MeasurementError, match="counts"):
        Measurements.from_arrays([0.0, 1.0], [0.0, 1.0], [1.0, 1.0], [1.0])


def _continuum_case(seed: int):
    """A photopeak channel of nuclide A beside a stronger source B of another nuclide.

    Drawn from the simulator's field (`Field`), each term Poisson on its own, as a detector
    counts them: A's full-energy peak (5e3 cps at 1 m in the ROI), B's Compton continuum in A's
    ROI (3e3 cps at 1 m) and a flat background; the sensor's continuum estimate is an
    independent Poisson draw of the same continuum (side windows as wide as the ROI in all).
    """
    e, n = lawnmower(70, 45, 5.0)
    n = n + 10.0
    rng = np.random.default_rng(seed)
    peak = Field(sources=(PointSource((20.0, 31.0), 5e3),), background_cps=0.5, air_mu_per_m=MU)
    under = Field(sources=(PointSource((50.0, 31.0), 3e3),), background_cps=0.0, air_mu_per_m=MU)
    continuum = under.rate_cps(e, n) * DT
    counts = rng.poisson(peak.rate_cps(e, n) * DT) + rng.poisson(continuum)
    offset = rng.poisson(continuum).astype(float)
    return e, n, counts.astype(float), offset


@pytest.mark.parametrize("seed", [4, 5])
@pytest.mark.parametrize("profiled", [False, True])
def test_continuum_offset_leaves_only_the_channels_own_source(seed, profiled):
    e, n, counts, offset = _continuum_case(seed)
    # Side windows as wide as the ROI: α = 1, the estimate's variance is its own counts.
    var = offset.copy() if profiled else None
    meas = Measurements.from_arrays(
        e, n, np.full(e.size, DT), counts, offset_counts=offset, offset_var_counts=var
    )
    est = estimate_sources(meas, Channel(MU), EstimatorConfig(k_max=4))
    assert est.status == "ok"
    assert len(est.sources) == 1
    s = est.sources[0]
    assert math.hypot(s.east_m - 20.0, s.north_m - 31.0) < 1.0
    assert s.strength_cps_at_1m == pytest.approx(5e3, rel=0.15)
    # The control: the same counts without the offset see B's continuum as a source of A.
    gross = Measurements.from_arrays(e, n, np.full(e.size, DT), counts)
    spurious = estimate_sources(gross, Channel(MU), EstimatorConfig(k_max=4))
    assert any(math.hypot(x.east_m - 50.0, x.north_m - 31.0) < 3.0 for x in spurious.sources)


@pytest.mark.parametrize(
    ("offset", "match"),
    [([1.0, -0.5, 0.0], r"offset_counts`\[1\]"), ([1.0, np.nan, 0.0], "offset_counts"),
     ([1.0, 2.0], "offset_counts` has 2")],
)  # fmt: skip
def test_bad_offsets_are_rejected_by_name(offset, match):
    with pytest.raises(MeasurementError, match=match):
        Measurements.from_arrays([0, 1, 2], [0, 0, 0], [1, 1, 1], [3, 4, 5], offset_counts=offset)


@pytest.mark.parametrize(
    ("var", "offset", "match"),
    [([1.0, -0.5, 0.0], [1.0, 1.0, 1.0], r"offset_var_counts`\[1\]"),
     ([1.0, np.inf, 0.0], [1.0, 1.0, 1.0], "offset_var_counts"),
     ([1.0, 2.0], [1.0, 1.0, 1.0], "offset_var_counts` has 2"),
     ([1.0, 1.0, 1.0], None, "without `offset_counts`")],
)  # fmt: skip
def test_bad_offset_variances_are_rejected_by_name(var, offset, match):
    with pytest.raises(MeasurementError, match=match):
        Measurements.from_arrays(
            [0, 1, 2], [0, 0, 0], [1, 1, 1], [3, 4, 5], offset_counts=offset, offset_var_counts=var
        )
