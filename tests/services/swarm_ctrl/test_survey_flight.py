"""The brain's survey flight: settling, carrots at the mission speed, lost drones' lanes."""

from __future__ import annotations

import math

import msgspec

from services.swarm_ctrl.survey_flight import LEAD_M, REACH_M, SurveyFlight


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


def _fly_tracks(flight: SurveyFlight, positions: dict, members: set, t_s: float, steps: int):
    """`_fly` at 0.1 s steps until the survey completes; every drone's track as well."""
    tracks: dict[str, list[tuple[float, float]]] = {uid: [] for uid in positions}
    status = None
    for _ in range(steps):
        status = flight.step(t_s, positions, members)
        for slot in status.slots:
            positions[slot.uas_id] = (slot.east_m, slot.north_m)
            tracks.setdefault(slot.uas_id, []).append(positions[slot.uas_id])
        t_s += 0.1
        if status.complete:
            break
    return status, t_s, tracks


def _swept(track: list[tuple[float, float]], flight: SurveyFlight, lane: int) -> bool:
    """The track ran along the lane from end to end, within the reach (`REACH_M`) and a step."""
    a, b = flight.lanes[lane].a_m, flight.lanes[lane].b_m
    on = [e for e, n in track if abs(n - a[1]) <= REACH_M]
    return bool(on) and min(on) <= a[0] + REACH_M + 0.5 and max(on) >= b[0] - REACH_M - 0.5


def test_a_drone_that_joins_late_flies_a_fair_share_of_the_lanes() -> None:
    flight = SurveyFlight((0.0, 0.0), (20.0, 60.0), 5.0, speed_mps=4.0, settle_s=0.0)
    positions = {"uas0": (0.0, 0.0), "uas1": (0.0, 60.0)}
    members = set(positions)
    status, t_s, _ = _fly_tracks(flight, positions, members, 0.0, 20)
    assert flight.plan is not None and status.lanes_done == 0  # both on their first lane
    members.add("uas2")
    positions["uas2"] = (10.0, 30.0)
    status = flight.step(t_s, positions, members)
    assert status.joined == {"uas2": 4}  # 12 lanes, 2 started: 4 each from now
    assert [flight.plan.remaining(u) for u in ("uas0", "uas1", "uas2")] == [4, 4, 4]
    lanes = flight.plan.assignment()["uas2"]
    status, _, tracks = _fly_tracks(flight, positions, members, t_s + 0.1, 3000)
    assert status.complete and status.lanes_done == status.lanes_total == 12
    assert all(_swept(tracks["uas2"], flight, lane) for lane in lanes)  # flew them, no hover
    assert not any(_swept(tracks["uas0"], flight, lane) for lane in lanes)  # taken, not shared


def test_a_lost_drone_that_comes_back_rejoins_from_where_it_is() -> None:
    flight = SurveyFlight((0.0, 0.0), (20.0, 40.0), 5.0, speed_mps=4.0, settle_s=0.0)
    positions = {"uas0": (0.0, 0.0), "uas1": (0.0, 40.0)}
    members = set(positions)
    _, t_s, _ = _fly_tracks(flight, positions, members, 0.0, 10)
    members.discard("uas1")  # its token went: its lanes go to uas0
    away = positions.pop("uas1")
    status = flight.step(t_s, positions, members)
    assert status.lost == ("uas1",) and flight.lost == {"uas1"}
    assert flight.plan is not None and flight.plan.remaining("uas0") == 8
    _, t_s, _ = _fly_tracks(flight, positions, members, t_s + 0.1, 30)
    members.add("uas1")  # the token is back; the drone drifted 5 m meanwhile
    positions["uas1"] = (away[0] + 5.0, away[1])
    status = flight.step(t_s, positions, members)
    assert status.joined["uas1"] == flight.plan.remaining("uas1") >= 3 and flight.lost == set()
    slot = next(s for s in status.slots if s.uas_id == "uas1")
    assert math.dist((slot.east_m, slot.north_m), positions["uas1"]) < 1.0  # not its old carrot
    lanes = flight.plan.assignment()["uas1"]
    status, _, tracks = _fly_tracks(flight, positions, members, t_s + 0.1, 3000)
    assert status.complete and status.lanes_done == status.lanes_total == 8
    assert all(_swept(tracks["uas1"], flight, lane) for lane in lanes)


def test_the_brain_commands_a_late_member_along_its_own_lanes() -> None:
    """Through the brain's wiring: membership, fused positions, the command's slots."""
    from services.swarm_ctrl.brain import Brain
    from tests.dashboard import fixtures as fx

    mission = msgspec.structs.replace(
        fx.mission(), mode="survey", area_min_m=(0.0, 0.0), area_max_m=(20.0, 60.0),
        line_spacing_m=5.0, max_speed_mps=4.0,
    )  # fmt: skip
    brain = Brain(None, fx.FLEET, "b1")  # type: ignore[arg-type]  # no runtime: no I/O here
    clock = [0.0]
    brain.now_s = lambda: clock[0]  # type: ignore[method-assign]
    brain.apply_mission(mission)
    assert brain.survey is not None
    brain.survey.settle_s = 0.0
    where = {"uas0": (0.0, 0.0), "uas1": (0.0, 60.0)}

    def tick(seq: int):
        for uas, (east, north) in where.items():
            brain.on_fused(fx.fused(uas, "czt-GR1A-0001", east, north, 10, seq)[1])
        status = brain.survey_tick()
        assert status is not None
        clock[0] += 0.1
        return status, brain.survey_command(status, seq, fx.T0_NS + seq)

    brain.members |= set(where)
    tick(1)
    status, _ = tick(2)
    assert sorted(brain.survey.plan.members) == ["uas0", "uas1"]
    brain.members.add("uas2")
    where["uas2"] = (10.0, 30.0)
    status, command = tick(3)
    assert status.joined == {"uas2": 4}
    first = brain.survey.plan.assignment()["uas2"][0]
    entry_north = brain.survey.lanes[first].a_m[1]
    slots = []
    for seq in range(4, 14):
        _, command = tick(seq)
        slots.append(next(s for s in command.slots if s.uas_id == "uas2"))
    assert {s.uas_id for s in command.slots} == {"uas0", "uas1", "uas2"}
    assert abs(slots[-1].north_m - entry_north) < abs(slots[0].north_m - entry_north)  # on its way
