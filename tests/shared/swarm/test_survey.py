"""Survey lanes: coverage of the area, lanes shared among drones, re-shared on loss."""

from __future__ import annotations

import pytest

from shared.swarm.survey import SurveyError, SurveyPlan, assign_lanes, plan_lanes


def test_lanes_cover_the_area_at_the_spacing():
    lanes = plan_lanes((0.0, 0.0), (80.0, 60.0), 5.0)
    rows = [lane.a_m[1] for lane in lanes]
    assert len(lanes) == 12
    assert rows[0] == pytest.approx(2.5) and rows[-1] == pytest.approx(57.5)
    assert all(lane.a_m[0] == 0.0 and lane.b_m[0] == 80.0 for lane in lanes)


def test_narrow_area_gets_one_centre_lane_and_bad_areas_are_refused():
    assert [ln.a_m[1] for ln in plan_lanes((0, 0), (10, 3), 5.0)] == [1.5]
    with pytest.raises(SurveyError, match="area_min_m"):
        plan_lanes((10, 0), (0, 10), 5.0)
    with pytest.raises(SurveyError, match="line_spacing_m"):
        plan_lanes((0, 0), (10, 10), 0.0)


def test_blocks_are_contiguous_and_even():
    out = assign_lanes(11, ["a", "b", "c"])
    assert out == {"a": [0, 1, 2, 3], "b": [4, 5, 6, 7], "c": [8, 9, 10]}


def fly(plan: SurveyPlan, pos: dict, lost_at: int | None = None, lost: str | None = None):
    """Teleport each drone to its waypoint each tick (the plan's bookkeeping only)."""
    for tick in range(1000):
        if tick == lost_at and lost is not None:
            plan.lose(lost)
            pos.pop(lost)
        if plan.complete:
            return tick
        for uid, wp in plan.update(pos).items():
            if wp is not None:
                pos[uid] = (wp.east_m, wp.north_m)
    raise AssertionError("survey never completed")


def test_all_lanes_done_and_lost_drone_lanes_taken_over():
    lanes = plan_lanes((0.0, 0.0), (20.0, 30.0), 5.0)
    plan = SurveyPlan(lanes, ["a", "b"])
    pos = {"a": (0.0, 0.0), "b": (0.0, 30.0)}
    fly(plan, pos, lost_at=3, lost="b")
    assert plan.complete and plan.done == set(range(len(lanes)))
    assert plan.remaining("a") == 0


def test_a_drone_enters_each_lane_at_its_nearer_end():
    plan = SurveyPlan(plan_lanes((0.0, 0.0), (20.0, 10.0), 5.0), ["a"])
    wp = plan.update({"a": (19.0, 0.0)})["a"]
    assert wp is not None and (wp.east_m, wp.north_m) == (20.0, 2.5) and not wp.sweeping
