"""The brain's survey flight: settling, carrots at the mission speed, lost drones' lanes."""

from __future__ import annotations

import math

from services.swarm_ctrl.survey_flight import LEAD_M, SurveyFlight


def _fly(flight: SurveyFlight, positions: dict, members: set, t_s: float, dt_s: float, steps: int):
    """Drones that reach their slot each step (a perfect vehicle), for `steps` steps."""
    status = None
    for _ in range(steps):
        status = flight.step(t_s, positions, members)
        for slot in status.slots:
            positions[slot.uas_id] = (slot.east_m, slot.north_m)
        t_s += dt_s
    return status, t_s


def test_plan_waits_for_the_members_to_settle() -> None:
    flight = SurveyFlight((0.0, 0.0), (20.0, 10.0), 5.0, speed_mps=2.0, settle_s=3.0)
    status = flight.step(0.0, {"uas0": (0.0, 0.0)}, {"uas0"})
    assert flight.plan is None and status.lanes_total == 2
    flight.step(2.0, {"uas0": (0.0, 0.0), "uas1": (1.0, 0.0)}, {"uas0", "uas1"})
    flight.step(4.0, {"uas0": (0.0, 0.0), "uas1": (1.0, 0.0)}, {"uas0", "uas1"})
    assert flight.plan is None  # the set changed at 2 s: 2 s of 3 only
    flight.step(5.5, {"uas0": (0.0, 0.0), "uas1": (1.0, 0.0)}, {"uas0", "uas1"})
    assert flight.plan is not None
    assert flight.plan.remaining("uas0") == 1 and flight.plan.remaining("uas1") == 1


def test_plan_waits_for_every_member_then_for_at_most_max_wait() -> None:
    flight = SurveyFlight((0.0, 0.0), (20.0, 10.0), 5.0, speed_mps=2.0, settle_s=3.0)
    members = {"uas0", "uas1"}
    for t_s in (0.0, 5.0, 20.0):  # uas1 is up (token) but reports no position yet
        flight.step(t_s, {"uas0": (0.0, 0.0)}, members)
    assert flight.plan is None
    flight.step(31.0, {"uas0": (0.0, 0.0)}, members)  # 30 s after the first position
    assert flight.plan is not None and flight.plan.remaining("uas0") == 2


def test_carrot_moves_at_the_mission_speed_and_waits_for_its_drone() -> None:
    flight = SurveyFlight((0.0, 0.0), (40.0, 5.0), 5.0, speed_mps=2.0, settle_s=0.0)
    flight.step(0.0, {"uas0": (0.0, 2.5)}, {"uas0"})  # plan made; lane entry is where it is
    s1 = flight.step(0.1, {"uas0": (0.0, 2.5)}, {"uas0"})
    s2 = flight.step(0.6, {"uas0": (0.0, 2.5)}, {"uas0"})
    advance = s2.slots[0].east_m - s1.slots[0].east_m
    assert math.isclose(advance, 1.0, abs_tol=1e-9)  # 2 m/s × 0.5 s
    for k in range(20):  # the drone does not move: the carrot stops LEAD_M ahead
        last = flight.step(1.0 + k, {"uas0": (0.0, 2.5)}, {"uas0"})
    assert last.slots[0].east_m <= LEAD_M + 2.0


def test_lost_drone_lanes_are_flown_by_the_others_and_the_survey_ends() -> None:
    flight = SurveyFlight((0.0, 0.0), (30.0, 15.0), 5.0, speed_mps=2.0, settle_s=0.0)
    positions = {"uas0": (0.0, 0.0), "uas1": (0.0, 1.0), "uas2": (0.0, 2.0)}
    members = set(positions)
    status, t_s = _fly(flight, positions, members, 0.0, 0.1, 50)
    assert not status.complete
    members.discard("uas2")
    del positions["uas2"]
    status, t_s = _fly(flight, positions, members, t_s, 0.1, 1500)
    assert status.complete and status.lanes_done == status.lanes_total == 3
    assert {s.uas_id for s in status.slots} == {"uas0", "uas1"}
