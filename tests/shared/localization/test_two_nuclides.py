"""A Cs-137 channel beside a Co-60 source: no false Cs-137 source, and a weak real one kept.

Data: `tests/roi_survey.py` — each window's spectrum from the emulators' GR1 response
model to the sources' lines at the simulator's field, Poisson-drawn, and the sensor's
side-window code for the 662 keV ROI's counts, continuum and its variance; nothing from the
estimator's model. The survey is the `two_nuclides` scenario's: 70 × 40 m, lanes 5 m apart,
Cs-137 at (20, 30) and Co-60 at (50, 30), 10⁵ cps at 1 m each.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from shared.localization import Channel, EstimatorConfig, Measurements, estimate_sources
from shared.localization.air import mu_per_m
from tests.roi_survey import RoiSurvey, draw_survey, lanes

CS = (20.0, 30.0)
CO = (50.0, 30.0)
PAIR = [("Cs137", CS, 1e5), ("Co60", CO, 1e5)]
ROI = "cs137_662"


def _survey():
    return lanes((0.0, 10.0), (70.0, 50.0), 5.0)


def _fit(s: RoiSurvey, with_variance: bool):
    meas = Measurements.from_arrays(
        s.east_m, s.north_m, s.live_time_s, s.counts[ROI],
        offset_counts=s.continuum[ROI],
        offset_var_counts=s.continuum_var[ROI] if with_variance else None,
    )  # fmt: skip
    return estimate_sources(meas, Channel(mu_per_m(661.657)), EstimatorConfig(k_max=4))


def _near(est, at, within_m):
    return [x for x in est.sources if math.hypot(x.east_m - at[0], x.north_m - at[1]) < within_m]


def test_the_continuum_is_noisy_as_the_sensor_says():
    # Beside the Co-60 source the continuum dominates the ROI, and the side windows' variance
    # about equals it: the noise the fixed offset ignores is as large as the Poisson part.
    e, n = _survey()
    s = draw_survey(PAIR, e, n, seed=0)
    near_co = np.hypot(e - CO[0], n - CO[1]) < 6.0
    o, v, y = (a[ROI][near_co] for a in (s.continuum, s.continuum_var, s.counts))
    assert o.sum() > 0.9 * y.sum()
    assert v.sum() == pytest.approx(o.sum(), rel=0.05)


def test_a_co60_source_alone_gives_no_cs137_source():
    # The fixed-offset likelihood reads the noisy continuum as Cs-137 sources at and around the
    # Co-60 source (its mean is not linear in a noisy offset); the profiled continuum does not.
    e, n = _survey()
    for seed in range(2):
        s = draw_survey([("Co60", CO, 1e5)], e, n, seed=seed)
        fixed = _fit(s, with_variance=False)
        assert _near(fixed, CO, 5.0), "the data no longer show the fixed offset's bias"
        profiled = _fit(s, with_variance=True)
        assert profiled.status == "ok" and profiled.sources == ()
        assert profiled.background_cps < 0.5  # no natural background in this data


@pytest.mark.parametrize("seed", range(5))
def test_no_false_cs137_source_beside_co60_and_the_real_one_found(seed):
    e, n = _survey()
    est = _fit(draw_survey(PAIR, e, n, seed=seed), with_variance=True)
    assert len(est.sources) == 1
    (cs,) = est.sources
    assert math.hypot(cs.east_m - CS[0], cs.north_m - CS[1]) < 0.2
    assert not cs.open


def test_the_fixed_offset_finds_false_sources_on_the_same_data():
    # The same draws, the continuum taken as known: seed 3 gives two false Cs-137 sources
    # 6–8 m from the Co-60 source (as the mesh demo did), so the data exercise the failure.
    e, n = _survey()
    est = _fit(draw_survey(PAIR, e, n, seed=3), with_variance=False)
    false = _near(est, CO, 10.0)
    assert len(false) >= 1 and all(x.significance >= 25.0 for x in false)


@pytest.mark.parametrize("seed", range(3))
def test_a_weak_real_cs137_source_beside_co60_is_not_swallowed(seed):
    # 1.5 % of the main source, 6 m from the Co-60 one, 1 m beside a lane.
    weak = (44.0, 31.5)
    e, n = _survey()
    s = draw_survey([*PAIR, ("Cs137", weak, 1.5e3)], e, n, seed=seed)
    est = _fit(s, with_variance=True)
    assert len(est.sources) == 2
    found = _near(est, weak, 0.5)
    assert len(found) == 1 and found[0].significance > 100.0
    main = _near(est, CS, 0.2)
    assert len(main) == 1
    # The channel strengths keep the two sources' ratio (1.5 %) within the weak one's noise.
    ratio = found[0].strength_cps_at_1m / main[0].strength_cps_at_1m
    assert ratio == pytest.approx(0.015, rel=0.35)
