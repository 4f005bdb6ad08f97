"""Survey lanes: coverage of the area, lanes shared among drones, re-shared on loss."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from shared.swarm.survey import (
    SurveyError,
    SurveyPlan,
    Waypoint,
    assign_lanes,
    check_in_fence,
    plan_lanes,
)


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


def _partition_holds(plan: SurveyPlan) -> None:
    """Every lane in exactly one place: done, or some member's (or the pool's) lanes."""
    places = [*plan.done] + [lane for lanes in plan.assignment().values() for lane in lanes]
    assert sorted(places) == list(range(len(plan.lanes))), plan.assignment()


def test_refusals_name_the_field_at_fault():
    cases = [
        (((0, 0), (10, 10), 0.05), "line_spacing_m"),
        (((0, 0), (10, 1e6), 1.0), "line_spacing_m"),  # 10⁶ lanes: over MAX_LANES
        (((0, 10), (10, 0), 5.0), "area_max_m"),  # north inverted
        (((0, 0), (float("nan"), 10), 5.0), "area_max_m"),
        (((float("inf"), 0), (10, 10), 5.0), "area_min_m"),
    ]
    for args, field in cases:
        with pytest.raises(SurveyError) as refused:
            plan_lanes(*args)
        assert refused.value.field == field and field in str(refused.value)
    with pytest.raises(SurveyError, match=r"area_max_m \(60, 10\) is outside") as refused:
        check_in_fence((0, 0), (60, 10), (-50, -50), (50, 50))
    assert refused.value.field == "area_max_m"
    with pytest.raises(SurveyError) as refused:
        check_in_fence((-60, 0), (10, 10), (-50, -50), (50, 50))
    assert refused.value.field == "area_min_m"
    check_in_fence((-50, -50), (50, 50), (-50, -50), (50, 50))  # the fence's own edge is in


def test_joiner_takes_a_fair_share_of_unstarted_lanes_never_a_flown_one():
    plan = SurveyPlan(plan_lanes((0.0, 0.0), (20.0, 60.0), 5.0), ["a", "b"])  # 12 lanes
    plan.update({"a": (0.0, 0.0), "b": (0.0, 60.0)})  # both on their way to their first lane
    assert plan.assignment() == {"a": [0, 1, 2, 3, 4, 5], "b": [6, 7, 8, 9, 10, 11]}
    taken = plan.join("c", at_m=(0.0, 30.0))
    assert sorted(taken) == [4, 5, 10, 11]  # the tails of both blocks
    out = plan.assignment()
    assert out["a"] == [0, 1, 2, 3] and out["b"] == [6, 7, 8, 9]  # lanes 0 and 6 are flown on
    assert [plan.remaining(u) for u in "abc"] == [4, 4, 4]
    assert plan.join("c") == [] and plan.remaining("c") == 4  # joining twice changes nothing
    _partition_holds(plan)


def test_joiner_starts_at_the_end_of_its_lanes_nearer_to_it():
    plan = SurveyPlan(plan_lanes((0.0, 0.0), (20.0, 40.0), 5.0), ["a"])  # 8 lanes
    plan.update({"a": (0.0, 0.0)})
    assert plan.join("b", at_m=(0.0, 40.0)) == [7, 6, 5, 4]  # b is up north: top lane first
    plan2 = SurveyPlan(plan_lanes((0.0, 0.0), (20.0, 40.0), 5.0), ["a"])
    plan2.update({"a": (0.0, 0.0)})
    assert plan2.join("b", at_m=(0.0, 0.0)) == [4, 5, 6, 7]


def test_joiner_gets_nothing_when_nothing_is_left_to_share():
    plan = SurveyPlan(plan_lanes((0.0, 0.0), (20.0, 10.0), 5.0), ["a", "b"])  # a lane each
    plan.update({"a": (0.0, 0.0), "b": (0.0, 10.0)})
    assert plan.join("c") == [] and "c" in plan.members
    assert plan.update({"c": (5.0, 5.0)}) == {"c": None}  # it hovers


def test_the_last_drone_lost_leaves_its_lanes_for_the_next_joiner():
    plan = SurveyPlan(plan_lanes((0.0, 0.0), (20.0, 30.0), 5.0), ["a"])
    pos = {"a": (0.0, 0.0)}
    for _ in range(4):  # a is mid-way through the survey
        for uid, wp in plan.update(pos).items():
            if wp is not None:
                pos[uid] = (wp.east_m, wp.north_m)
    plan.lose("a")
    assert plan.members == frozenset() and plan.assignment()[""]  # pooled, not dropped
    _partition_holds(plan)
    assert plan.join("a", at_m=pos["a"])  # it came back: it takes the pool
    fly(plan, pos)
    assert plan.complete


@settings(max_examples=200, deadline=None)
@given(
    n_lanes=st.integers(1, 14),
    n_start=st.integers(1, 4),
    events=st.lists(
        st.tuples(st.integers(0, 40), st.sampled_from(["join", "lose"]), st.integers(0, 5)),
        max_size=8,
    ),
)
def test_every_lane_is_flown_exactly_once_whoever_joins_or_is_lost(n_lanes, n_start, events):
    """Random joins (new drones and lost ones coming back) and losses during a flight."""
    lanes = plan_lanes((0.0, 0.0), (20.0, 5.0 * n_lanes), 5.0)
    ids = [f"u{k}" for k in range(n_start)]
    plan = SurveyPlan(lanes, ids)
    pos = {uid: (0.0, 5.0 * k) for k, uid in enumerate(ids)}
    sweeps: list[int] = []  # a drone at the exit of the lane it swept: one completion each
    last: dict[str, Waypoint] = {}
    at = {tick: [] for tick, _, _ in events}
    for tick, kind, who in events:
        at[tick].append((kind, f"u{who}"))
    for tick in range(400):
        for kind, uid in at.get(tick, []):
            if kind == "lose" and uid in plan.members:
                plan.lose(uid)
                pos.pop(uid)
                last.pop(uid, None)
            elif kind == "join" and uid not in plan.members:
                pos[uid] = (10.0, 2.5)
                plan.join(uid, at_m=pos[uid])
        _partition_holds(plan)
        if plan.complete:
            break
        if not plan.members and tick > max(at, default=0):
            return  # everybody lost for good: the pool waits for a joiner
        sweeps += [wp.lane for uid, wp in last.items() if wp.sweeping]  # reached: done now
        last = {}
        for uid, wp in plan.update(pos).items():
            if wp is not None:
                pos[uid] = (wp.east_m, wp.north_m)
                last[uid] = wp
    assert plan.complete, plan.assignment()
    assert sorted(sweeps) == list(range(len(lanes)))  # each lane completed once, none lost
