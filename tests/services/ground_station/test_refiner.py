"""The ground's automatic refiner: when it triggers, which target it picks from a live
estimate, how long a leg lasts, the visited list, and how it ends; then through the console's
mission control, as the station wires it."""

from __future__ import annotations

import math
import time

import pytest

from services.ground_station.console.control import ControlError, MissionControl
from services.ground_station.refiner import EndRefine, Refiner, StartLeg, candidates
from shared.messages import (
    Ellipse95,
    EstimatedSource,
    Geofence,
    Mission,
    SourceEstimates,
    SwarmState,
)
from shared.swarm.refine import RefineTarget
from shared.swarm.refine_leg import AUTO_REFINER, leg_duration_s, orbit_speed_mps

S = 1_000_000_000
T0 = 1_700_000_000 * S
FENCE = Geofence(min_east_m=-100, min_north_m=-100, max_east_m=100, max_north_m=100)


def _plan(mode: str = "contour", **changes: object) -> Mission:
    data: dict[str, object] = dict(
        t_ns=T0, seq=0, fleet_id="f", mission_id="m1", mode=mode, datum_lat_deg=36.0,
        datum_lon_deg=-115.0, datum_alt_m=700.0, altitude_m=10.0, contour_cps=400.0,
        max_speed_mps=2.0, geofence=FENCE,
    )  # fmt: skip
    if mode == "survey":
        data.update(area_min_m=(0.0, 0.0), area_max_m=(50.0, 50.0), line_spacing_m=10.0)
    data.update(changes)
    return Mission(**data)  # type: ignore[arg-type]


def _source(e: float, n: float, major: float | None, s: float = 6e4, **kw: object):
    minor = None if major is None else major / 2
    base: dict[str, object] = dict(
        channel="gross", east_m=e, north_m=n, strength_cps_at_1m=s,
        channel_strength_cps_at_1m=s, ellipse_95=Ellipse95(major, minor, 0.0), reported=True,
    )  # fmt: skip
    base.update(kw)
    return EstimatedSource(**base)  # type: ignore[arg-type]


def _estimates(*sources: EstimatedSource) -> SourceEstimates:
    return SourceEstimates(
        t_ns=T0, seq=0, n_measurements=100, compute_ms=1.0, sources=list(sources)
    )


# the three_sources layout: the weakest, interior source has the widest ellipse
THREE = _estimates(
    _source(20.0, 20.0, 0.2, 1e5), _source(35.0, 28.0, 0.4, 8e4), _source(26.3, 37.1, 2.5, 6e4)
)


def test_candidates_are_the_reported_sources_of_every_channel() -> None:
    found = candidates(
        _estimates(
            _source(1.0, 2.0, 0.5),
            _source(5.0, 5.0, 0.3, channel="cs137_662", nuclide="Cs137"),
            _source(9.0, 9.0, 0.3, reported=False),
            _source(7.0, 7.0, None),
        )
    )
    assert [(c.east_m, c.channel) for c in found] == [
        (1.0, "gross"), (5.0, "cs137_662"), (7.0, "gross"),
    ]  # fmt: skip
    assert found[2].open and math.isinf(found[2].major_m)  # an unbounded region is open
    assert candidates(None) == []


def test_a_contour_refines_after_its_duration_from_the_first_measurement() -> None:
    refiner = Refiner(refine_s=60.0, after_s=100.0)
    plan = _plan()
    assert refiner.step(T0 + 500 * S, plan, plan, THREE) is None  # no measurement yet
    refiner.note_fused(T0 + 10 * S)  # the drones' services report 10 s after the start
    assert refiner.step(T0 + 109 * S, plan, plan, THREE) is None
    assert refiner.phase == "waiting"
    decision = refiner.step(T0 + 110 * S, plan, plan, THREE)
    assert isinstance(decision, StartLeg) and refiner.phase == "refining"
    assert (decision.target.east_m, decision.target.north_m) == (26.3, 37.1)
    assert decision.target.radius_m == pytest.approx(math.sqrt(6e4 / 5000.0))
    assert refiner.deadline_ns == T0 + 170 * S


def test_a_staged_or_paused_mission_does_not_count_its_time_on_the_ground() -> None:
    refiner = Refiner(refine_s=60.0, after_s=100.0)
    plan = _plan()
    refiner.note_fused(T0)
    staged = _plan("hold")
    assert refiner.step(T0 + 200 * S, plan, staged, THREE) is None  # not started yet
    started = _plan(t_ns=T0 + 300 * S)
    assert refiner.step(T0 + 399 * S, plan, started, THREE) is None
    assert isinstance(refiner.step(T0 + 400 * S, plan, started, THREE), StartLeg)


def test_a_survey_refines_once_every_lane_is_flown() -> None:
    refiner = Refiner(refine_s=60.0, after_s=None)
    plan = _plan("survey")
    refiner.note_fused(T0)
    state = dict(
        t_ns=T0, seq=0, brain_id="b", mode="survey", members=["u0"], t_avg_cps=0.0,
        grad_east_cps_per_m=0.0, grad_north_cps_per_m=0.0, theta_h_rad=0.0, heading_rad=0.0,
        error_cps=0.0, r_c=0.0, spin_rate_radps=0.0, survey_lanes_total=5,
    )  # fmt: skip
    refiner.note_state(SwarmState(**state, survey_lanes_done=4))  # type: ignore[arg-type]
    assert refiner.step(T0 + 10_000 * S, plan, plan, THREE) is None
    refiner.note_state(SwarmState(**state, survey_lanes_done=5))  # type: ignore[arg-type]
    assert isinstance(refiner.step(T0 + 10_001 * S, plan, plan, THREE), StartLeg)


def _fly(refiner: Refiner, control: MissionControl, now_ns: int, estimates) -> object:
    """One step, applied to the control as the station's wiring does."""
    decision = refiner.step(now_ns, control.plan, control.current, estimates)
    if isinstance(decision, StartLeg):
        refiner.note_revision(control.refine(AUTO_REFINER, now_ns, decision.target).mission)
    elif isinstance(decision, EndRefine):
        ended = control.refine_end(AUTO_REFINER, now_ns, require_leg=decision.legs > 0)
        refiner.note_revision(ended.mission)
    return decision


def test_legs_last_a_revolution_plus_the_approach_and_visits_share_the_time() -> None:
    refiner = Refiner(refine_s=600.0, after_s=0.0)
    control = MissionControl(_plan())
    refiner.note_fused(T0)
    refiner.note_centre(26.3, 20.0)  # the formation's centre on the contour
    assert isinstance(_fly(refiner, control, T0 + S, THREE), StartLeg)
    assert control.current.mode == "refine" and control.current.issued_by == AUTO_REFINER
    assert _fly(refiner, control, T0 + 2 * S, THREE) is None  # adopted as leg 1
    leg = refiner.legs[0]
    r = math.sqrt(6e4 / 5000.0)
    approach = 17.1 - r
    expected_s = leg_duration_s(2.0, r, approach)
    assert expected_s == pytest.approx(2 * math.pi * r / orbit_speed_mps(2.0, r) + approach / 2)
    assert leg.ends_ns - leg.started_ns == pytest.approx(expected_s * 1e9, abs=1)
    assert leg.issued_by == AUTO_REFINER and refiner.visited == [(26.3, 37.1)]
    assert _fly(refiner, control, leg.ends_ns - 1, THREE) is None  # the leg goes on
    # the leg improved the weak source (2.5 → 0.35 m): now the 0.4 m one is least certain
    better = _estimates(
        _source(20.0, 20.0, 0.2, 1e5), _source(35.0, 28.0, 0.4, 8e4),
        _source(26.1, 37.9, 0.35, 6e4),
    )  # fmt: skip
    second = _fly(refiner, control, leg.ends_ns, better)
    assert isinstance(second, StartLeg) and second.target.east_m == 35.0
    _fly(refiner, control, leg.ends_ns + S, better)
    assert refiner.visited == [(26.3, 37.1), (35.0, 28.0)]
    # one visit halves a score: 0.35 / 2 < 0.2 / 1, so the strongest comes next
    third = _fly(refiner, control, refiner.legs[-1].ends_ns, better)
    assert isinstance(third, StartLeg) and third.target.east_m == 20.0


def test_the_pass_ends_when_refine_s_is_spent_and_hands_back_the_plan() -> None:
    refiner = Refiner(refine_s=15.0, after_s=0.0)
    control = MissionControl(_plan())
    refiner.note_fused(T0)
    _fly(refiner, control, T0, THREE)
    _fly(refiner, control, T0 + S, THREE)
    assert refiner.legs[0].ends_ns > T0 + 15 * S  # the deadline cuts the leg short
    assert _fly(refiner, control, T0 + 15 * S - 1, THREE) is None
    end = _fly(refiner, control, T0 + 15 * S, THREE)
    assert isinstance(end, EndRefine) and end.reason == "refine_s spent" and end.legs == 1
    assert refiner.phase == "done" and control.current.mode == "contour"
    assert _fly(refiner, control, T0 + 100 * S, THREE) is None


def test_settled_estimates_end_the_pass_and_no_estimate_waits() -> None:
    refiner = Refiner(refine_s=300.0, after_s=0.0)
    control = MissionControl(_plan())
    refiner.note_fused(T0)
    assert _fly(refiner, control, T0, None) is None and refiner.phase == "refining"
    settled = _estimates(_source(20.0, 20.0, 0.05))
    end = _fly(refiner, control, T0 + S, settled)
    assert isinstance(end, EndRefine) and end.legs == 0  # nothing flown: the end is marked
    assert refiner.phase == "done" and refiner.ended == "every estimate settled"
    assert control.current.mode == "contour" and control.current.issued_by == AUTO_REFINER
    assert control.current.seq == 1  # one revision, in the plan's mode


def test_an_operator_leg_counts_and_an_abort_or_resume_ends_the_pass() -> None:
    refiner = Refiner(refine_s=300.0, after_s=0.0)
    control = MissionControl(_plan())
    refiner.note_fused(T0)
    assert isinstance(_fly(refiner, control, T0, THREE), StartLeg)
    refiner.note_revision(control.refine("alice", T0 + S, RefineTarget(35.0, 28.0, 4.0)).mission)
    assert _fly(refiner, control, T0 + 2 * S, THREE) is None
    assert refiner.legs[-1].issued_by == "alice"
    assert refiner.visited == [(26.3, 37.1), (35.0, 28.0)]
    control.pause("alice", T0 + 2 * S)
    assert _fly(refiner, control, T0 + 1000 * S, THREE) is None  # paused: waits
    assert refiner.phase == "refining"
    control.resume("alice", T0 + 1001 * S)
    assert _fly(refiner, control, T0 + 1002 * S, THREE) is None
    assert refiner.phase == "done" and refiner.ended == "the plan's mode was put back"


def test_a_target_the_control_refuses_is_not_chosen_again() -> None:
    refiner = Refiner(refine_s=300.0, after_s=0.0)
    control = MissionControl(_plan())
    refiner.note_fused(T0)
    edge = _estimates(_source(99.0, 0.0, 3.0), _source(10.0, 10.0, 1.0))
    first = refiner.step(T0, control.plan, control.current, edge)
    assert isinstance(first, StartLeg) and first.target.east_m == 99.0
    with pytest.raises(ControlError, match="leaves the geofence"):
        control.refine(AUTO_REFINER, T0, first.target)
    assert control.current.mode == "contour" and control.refining is None
    refiner.refused_target(first.target)
    again = refiner.step(T0 + S, control.plan, control.current, edge)
    assert isinstance(again, StartLeg) and again.target.east_m == 10.0


def test_control_refine_keeps_the_orbit_through_a_recall_and_records_the_target() -> None:
    control = MissionControl(_plan())
    now = time.time_ns()
    outcome = control.refine(AUTO_REFINER, now, RefineTarget(26.0, 38.0, 3.5, "cs137_662"))
    assert outcome.event["action"] == "refine" and outcome.event["operator"] == AUTO_REFINER
    assert outcome.event["refine"] == {
        "east_m": 26.0, "north_m": 38.0, "radius_m": 3.5, "channel": "cs137_662",
    }  # fmt: skip
    recalled = control.recall("alice", now + 1, "u1", "rtl").mission
    assert recalled.mode == "refine" and recalled.refine_radius_m == 3.5
    assert control.snapshot()["refine"]["east_m"] == 26.0
    back = control.refine_end(AUTO_REFINER, now + 2).mission
    assert back.mode == "contour" and back.refine_radius_m == 0.0
    with pytest.raises(ControlError, match="no refine leg"):
        control.refine_end(AUTO_REFINER, now + 3)
    assert control.refine_end(AUTO_REFINER, now + 3, require_leg=False).mission.mode == "contour"
    control.pause("alice", now + 4)
    with pytest.raises(ControlError, match="cannot refine: the mission is paused"):
        control.refine("alice", now + 5, RefineTarget(0.0, 0.0, 3.0))
