"""Source estimates of the fast simulator: calibration over seeds, survey missions, nuclides."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from services.sim.localize import sim_metrics
from services.sim.runner import run
from shared.scenario import ScenarioError, build_field, controller_config, parse_scenario

TRUE_M = (11.3, 9.1)


def small_survey(seed: int, **mission) -> dict:
    return {
        "seed": seed,
        "duration_s": 200.0,
        "field": {
            "background_cps": 2.0,
            "sources": [{"position_m": list(TRUE_M), "strength_cps_at_1m": 3.0e3}],
        },
        "swarm": {"n_uas": 2, "radius_m": 2.0, "start_center_m": [0.0, 0.0]},
        "mission": {
            "mode": "survey",
            "area_min_m": [0.0, 0.0],
            "area_max_m": [20.0, 20.0],
            "line_spacing_m": 4.0,
            **mission,
        },
    }


def metrics_of(doc: dict) -> dict:
    sc = parse_scenario(doc)
    field = build_field(sc, Path("."))
    return sim_metrics(sc, field, run(sc, field, controller_config(sc)))


def inside(entry: dict, truth: tuple[float, float]) -> bool:
    ell = entry["ellipse_95"]
    a = math.radians(ell["angle_deg"])
    de, dn = truth[0] - entry["east_m"], truth[1] - entry["north_m"]
    u = de * math.cos(a) + dn * math.sin(a)
    v = -de * math.sin(a) + dn * math.cos(a)
    return (u / ell["major_m"]) ** 2 + (v / ell["minor_m"]) ** 2 <= 1.0


@pytest.mark.slow
def test_ellipses_cover_the_truth_in_90_percent_of_seeds():
    seeds = range(40)
    covered, found = 0, 0
    for seed in seeds:
        m = metrics_of(small_survey(seed))
        entries = m["sources_estimated"]
        found += len(entries) == 1
        covered += bool(entries) and inside(entries[0], TRUE_M)
    assert found == len(seeds)  # one source, never split, never missed
    assert covered >= 0.9 * len(seeds)


def test_survey_covers_the_area_and_ends():
    m = metrics_of(small_survey(0))
    assert m["survey"]["covered"] and m["survey"]["lanes_done"] == m["survey"]["lanes_total"] == 5
    assert m["survey"]["time_to_cover_s"] < 200.0
    entry = m["sources_estimated"][0]
    assert set(entry) >= {"east_m", "north_m", "strength_cps_at_1m", "ellipse_95", "nuclide",
                          "channel"}  # fmt: skip
    assert entry["nuclide"] is None and entry["channel"] == "gross"
    assert m["source_estimate_error_m"] == pytest.approx(
        math.hypot(entry["east_m"] - TRUE_M[0], entry["north_m"] - TRUE_M[1])
    )


def test_lost_drone_lanes_are_flown_by_the_other():
    doc = small_survey(1)
    doc["swarm"]["lose_uas_at_s"] = 10.0
    m = metrics_of(doc)
    assert m["survey"]["covered"]


def test_two_nuclides_each_in_its_own_channel():
    doc = small_survey(2)
    doc["mission"]["area_max_m"] = [40.0, 20.0]
    doc["field"]["sources"] = [
        {"position_m": [8.0, 10.0], "strength_cps_at_1m": 2.0e4},
        {"position_m": [30.0, 10.0], "strength_cps_at_1m": 2.0e4, "nuclide": "Co60"},
    ]
    m = metrics_of(doc)
    by = {e["nuclide"]: e for e in m["sources_estimated"]}
    assert set(by) == {"Cs137", "Co60"}
    assert math.hypot(by["Cs137"]["east_m"] - 8.0, by["Cs137"]["north_m"] - 10.0) < 1.0
    assert math.hypot(by["Co60"]["east_m"] - 30.0, by["Co60"]["north_m"] - 10.0) < 1.0
    for nuc in ("Cs137", "Co60"):  # the channel's strength converted back to the gross rate
        assert by[nuc]["strength_cps_at_1m"] == pytest.approx(2.0e4, rel=0.15)
        assert by[nuc]["activity_MBq"] > 0 and by[nuc]["dose_uSv_h_at_1m"] > 0


def test_nuclide_defaults_to_cs137_and_unknown_ones_are_refused():
    sc = parse_scenario(small_survey(0))
    assert sc.field.sources[0].nuclide == "Cs137"
    doc = small_survey(0)
    doc["field"]["sources"][0]["nuclide"] = "Xx999"
    with pytest.raises(ScenarioError, match="Xx999"):
        parse_scenario(doc)


def test_survey_needs_its_area():
    doc = small_survey(0)
    del doc["mission"]["line_spacing_m"]
    with pytest.raises(ScenarioError, match="line_spacing_m"):
        parse_scenario(doc)


def test_radius_jitter_model_reports_no_estimate_not_a_crash():
    doc = small_survey(0)
    doc["sensor"] = {"model": "radius_jitter"}
    m = metrics_of(doc)
    assert m["sources_estimated"] == [] and m["source_estimate_m"] is None
