"""Survey joins in the fast simulator: a drone that joins late, and one lost and back, fly
their share of lanes with the double-integrator vehicles (`[swarm] join_uas_at_s`)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from services.sim.result import SimResult
from services.sim.runner import run
from shared.scenario import ScenarioError, build_field, controller_config, parse_scenario

AREA_MAX_M = (40.0, 40.0)
SPACING_M = 5.0


def _survey(n_uas: int, **swarm: float) -> SimResult:
    doc = {
        "seed": 0,
        "duration_s": 400.0,
        "field": {"background_cps": 2.0},
        "swarm": {"n_uas": n_uas, "radius_m": 2.0, "start_center_m": [0.0, 0.0], **swarm},
        "mission": {"mode": "survey", "area_min_m": [0.0, 0.0], "area_max_m": list(AREA_MAX_M),
                    "line_spacing_m": SPACING_M},
    }  # fmt: skip
    sc = parse_scenario(doc)
    field = build_field(sc, Path("."))
    return run(sc, field, controller_config(sc))


def _lanes_swept(result: SimResult, k: int, after_s: float) -> set[int]:
    """Lanes (by row) that drone k ran along from end to end (within 2 m) after `after_s`."""
    track = result.members_m[result.t_s >= after_s, k]
    track = track[np.isfinite(track[:, 0])]
    swept = set()
    for lane in range(round(AREA_MAX_M[1] / SPACING_M)):
        row = SPACING_M / 2 + lane * SPACING_M
        east = track[np.abs(track[:, 1] - row) < 0.5, 0]
        if east.size and east.min() < 2.0 and east.max() > AREA_MAX_M[0] - 2.0:
            swept.add(lane)
    return swept


def test_a_late_drone_flies_lanes_and_the_survey_ends_sooner() -> None:
    two = _survey(2)
    joined = _survey(3, join_uas_at_s=20.0)
    assert two.survey["covered"] and joined.survey["covered"]
    assert np.isnan(joined.members_m[joined.t_s < 20.0, 2]).all()  # not flying before it joins
    lanes = _lanes_swept(joined, 2, 20.0)
    assert len(lanes) >= 2  # a fair share of 8 lanes with two drones well into theirs
    assert joined.survey["time_to_cover_s"] < 0.9 * two.survey["time_to_cover_s"]


def test_a_lost_drone_that_comes_back_flies_lanes_again() -> None:
    result = _survey(3, lose_uas_at_s=15.0, join_uas_at_s=45.0)
    assert result.survey["covered"]
    t = result.t_s
    assert np.isnan(result.members_m[(t > 15.1) & (t < 45.0), 2]).all()
    assert np.isfinite(result.members_m[t > 45.1, 2]).all()
    assert _lanes_swept(result, 2, 45.0)  # back in the survey, not hovering


def test_join_must_follow_a_loss_and_needs_company() -> None:
    with pytest.raises(ScenarioError, match=r"join_uas_at_s 10\.0 must come after"):
        _survey(3, lose_uas_at_s=20.0, join_uas_at_s=10.0)
    with pytest.raises(ScenarioError, match="n_uas >= 2"):
        _survey(1, join_uas_at_s=10.0)
