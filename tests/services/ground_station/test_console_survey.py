"""Survey plans edited from the console: accepted within the fence, every refusal naming the
field at fault, before anything is put on the mission path; and a mission file's survey
outside its fence refused at load."""

from __future__ import annotations

from pathlib import Path

import pytest

from services.ground_station.console.control import ControlError, MissionControl
from services.ground_station.console.survey_check import check_survey
from shared.config import ConfigError
from shared.mission import load_mission
from tests.dashboard import fixtures as fx

SURVEY = {"mode": "survey", "area_min_m": [0.0, 0.0], "area_max_m": [80.0, 60.0],
          "line_spacing_m": 5.0}  # fmt: skip
"""Inside the fixture's geofence (-50, -50)..(100, 100): twelve lanes."""


def test_a_survey_inside_the_fence_becomes_the_plan() -> None:
    control = MissionControl(fx.mission(), staged=True)
    outcome = control.edit("alice", fx.T0_NS, SURVEY)
    plan = control.plan
    assert plan.mode == "survey" and plan.line_spacing_m == 5.0
    assert (plan.area_min_m, plan.area_max_m) == ((0.0, 0.0), (80.0, 60.0))
    assert outcome.mission.mode == "hold"  # staged: served in hold until a start
    assert outcome.event["changed"] == ["area_max_m", "area_min_m", "line_spacing_m", "mode"]
    snapshot = control.snapshot()["plan"]  # what the editor is prefilled from
    assert list(snapshot["area_min_m"]) == [0.0, 0.0] and snapshot["line_spacing_m"] == 5.0


@pytest.mark.parametrize(
    ("change", "field", "words"),
    [
        ({"area_max_m": [80.0, -10.0]}, "area_max_m", "north -10.0 must be above"),
        ({"area_max_m": [0.0, 60.0]}, "area_max_m", "east 0.0 must be above"),
        ({"area_min_m": [0.0]}, "area_min_m", "must be [east, north]"),
        ({"area_min_m": "0,0"}, "area_min_m", "must be [east, north]"),
        ({"area_max_m": [80.0, True]}, "area_max_m", "must be [east, north]"),
        ({"line_spacing_m": 0.0}, "line_spacing_m", "at least 0.1"),
        ({"line_spacing_m": -5.0}, "line_spacing_m", "at least 0.1"),
        ({"line_spacing_m": "5"}, "line_spacing_m", "must be a number"),
        ({"line_spacing_m": 0.1, "area_max_m": [80.0, 2000.0],
          "geofence": {"max_north_m": 5000.0}}, "line_spacing_m", "20000 lanes"),
        ({"area_max_m": [120.0, 60.0]}, "area_max_m", "outside the geofence"),
        ({"area_min_m": [-60.0, 0.0]}, "area_min_m", "outside the geofence"),
    ],
)  # fmt: skip
def test_a_bad_survey_is_refused_naming_its_field(change: dict, field: str, words: str) -> None:
    control = MissionControl(fx.mission(), staged=True)
    before = control.current
    with pytest.raises(ControlError) as refused:
        control.edit("alice", fx.T0_NS, {**SURVEY, **change})
    assert refused.value.status == 400 and refused.value.detail == {"field": field}
    assert str(refused.value).startswith(field) and words in str(refused.value)
    assert control.current is before and control.plan.mode == "contour"  # nothing changed


def test_shrinking_the_fence_under_a_survey_is_refused() -> None:
    control = MissionControl(fx.mission(), staged=True)
    control.edit("alice", fx.T0_NS, SURVEY)
    with pytest.raises(ControlError) as refused:
        control.edit("alice", fx.T0_NS + 1, {"geofence": {"max_east_m": 50.0}})
    assert refused.value.detail == {"field": "area_max_m"}
    assert "outside the geofence (-50, -50)..(50, 100)" in str(refused.value)
    assert control.plan.geofence.max_east_m == 100.0


def test_survey_fields_are_not_checked_for_other_modes() -> None:
    control = MissionControl(fx.mission(), staged=True)
    control.edit("alice", fx.T0_NS, {"area_max_m": [-10.0, -10.0], "max_speed_mps": 1.0})
    assert control.plan.mode == "contour" and control.plan.max_speed_mps == 1.0


def test_lane_count_of_a_good_survey() -> None:
    fence = {"min_east_m": -50.0, "min_north_m": -50.0, "max_east_m": 100.0, "max_north_m": 100.0}
    assert check_survey({**SURVEY, "geofence": fence}) == 12
    assert check_survey({**SURVEY, "geofence": {"min_east_m": "?"}}) == 12  # the struct's to refuse


def test_a_mission_file_whose_survey_leaves_the_fence_is_refused(tmp_path: Path) -> None:
    text = (
        'fleet_id = "t"\nmission_id = "m1"\nmode = "survey"\ndatum_lat_deg = 36.0\n'
        "datum_lon_deg = -115.0\ndatum_alt_m = 700.0\naltitude_m = 10.0\n"
        "area_min_m = [0.0, 0.0]\narea_max_m = [80.0, {north}]\nline_spacing_m = 5.0\n"
        "[geofence]\nmin_east_m = -50.0\nmin_north_m = -50.0\nmax_east_m = 100.0\n"
        "max_north_m = 100.0\n"
    )
    path = tmp_path / "mission.toml"
    path.write_text(text.format(north=60.0))
    assert load_mission(path).area_max_m == (80.0, 60.0)
    path.write_text(text.format(north=160.0))
    with pytest.raises(ConfigError, match=r"mission\.toml: mission: area_max_m \(80, 160\) is out"):
        load_mission(path)
