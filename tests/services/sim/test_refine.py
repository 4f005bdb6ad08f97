"""The refinement pass in the fast simulator: it flies after the mission, orbits the least
certain source, and what it flies tightens that source's estimate.

The counts are the simulator's Poisson draws of the radiation field (inverse square, air
attenuation), the same physics the estimator assumes but not its code; the claims tested are
about flight (where the orbit goes, what the mission part keeps) and about information (the
weak source's ellipse shrinks), not about a fitted number.
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from services.sim.localize import estimate_run, sim_metrics
from services.sim.runner import run
from shared.scenario import ScenarioError, build_field, controller_config, parse_scenario

STRONG_M = (20.0, 20.0)
WEAK_M = (27.0, 25.0)


def two_sources(refine_s: float = 0.0, sensor: str = "poisson") -> dict:
    return {
        "seed": 5,
        "duration_s": 120.0,
        "field": {
            "background_cps": 2.0,
            "sources": [
                {"position_m": list(STRONG_M), "strength_cps_at_1m": 1.0e5},
                {"position_m": list(WEAK_M), "strength_cps_at_1m": 3.0e4},
            ],
        },
        "swarm": {"n_uas": 3, "radius_m": 2.0, "start_center_m": [0.0, 0.0]},
        "mission": {"mode": "contour", "contour_cps": 400.0, "refine_s": refine_s},
        "sensor": {"model": sensor},
    }


def flown(doc: dict):
    sc = parse_scenario(doc)
    field = build_field(sc, Path("."))
    result = run(sc, field, controller_config(sc))
    return sc, field, result


def entry_near(entries: list[dict], where: tuple[float, float]) -> dict:
    return min(entries, key=lambda e: math.hypot(e["east_m"] - where[0], e["north_m"] - where[1]))


@pytest.fixture(scope="module")
def runs():
    return flown(two_sources()), flown(two_sources(refine_s=40.0))


def test_the_mission_part_is_the_same_flight_and_scored_alone(runs) -> None:
    (sc0, f0, plain), (sc1, f1, refined) = runs
    n = len(plain.t_s)
    assert len(refined.t_s) == n + round(40.0 / sc1.dt_s)
    assert (refined.members_m[:n] == plain.members_m).all()
    m0, m1 = sim_metrics(sc0, f0, plain), sim_metrics(sc1, f1, refined)
    for key in ("time_to_contour_s", "contour_rmse_m", "contour_rel_rmse"):
        assert m1[key] == m0[key]
    assert "refine" not in m0 and m1["refine"]["t_start_s"] == pytest.approx(120.0)


def test_the_first_leg_orbits_the_least_certain_source(runs) -> None:
    (sc0, f0, plain), (_, _, refined) = runs
    before = estimate_run(sc0, f0, plain)["sources_estimated"]
    widest = max(before, key=lambda e: e["ellipse_95"]["major_m"] or math.inf)
    leg = refined.refine["legs"][0]
    assert (leg["east_m"], leg["north_m"]) == pytest.approx((widest["east_m"], widest["north_m"]))
    # the members fly on the leg's circle once there (checked 10 s into the orbit)
    i = round((leg["t_s"] + 20.0) / 0.05)
    d = [math.hypot(p[0] - leg["east_m"], p[1] - leg["north_m"]) for p in refined.members_m[i]]
    assert d == pytest.approx([leg["radius_m"]] * 3, abs=0.5)


def test_refinement_tightens_the_weak_source(runs) -> None:
    (sc0, f0, plain), (sc1, f1, refined) = runs
    weak0 = entry_near(sim_metrics(sc0, f0, plain)["sources_estimated"], WEAK_M)
    weak1 = entry_near(sim_metrics(sc1, f1, refined)["sources_estimated"], WEAK_M)
    assert weak1["ellipse_95"]["major_m"] < 0.5 * weak0["ellipse_95"]["major_m"]
    assert math.dist((weak1["east_m"], weak1["north_m"]), WEAK_M) < 0.2


def test_refinement_needs_counts() -> None:
    with pytest.raises(ScenarioError, match="refine_s needs"):
        parse_scenario(two_sources(refine_s=10.0, sensor="radius_jitter"))
