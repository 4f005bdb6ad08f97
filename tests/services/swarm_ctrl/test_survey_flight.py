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


class _BrainRig:
    """A brain with no runtime (no I/O) on a fake clock, fed fused positions by hand."""

    def __init__(self, **mission: object) -> None:
        from services.swarm_ctrl.brain import Brain
        from tests.dashboard import fixtures as fx

        self.fx = fx
        self.mission = msgspec.structs.replace(
            fx.mission(), mode="survey", area_min_m=(0.0, 0.0), area_max_m=(20.0, 60.0),
            line_spacing_m=5.0, max_speed_mps=4.0, **mission,
        )  # fmt: skip
        self.brain = Brain(None, fx.FLEET, "b1")  # type: ignore[arg-type]
        self.clock = [0.0]
        self.brain.now_s = lambda: self.clock[0]  # type: ignore[method-assign]
        self.revise()
        assert self.brain.survey is not None
        self.brain.survey.settle_s = 0.0
        self.where: dict[str, tuple[float, float]] = {}
        self.seq = 0

    def revise(self, **changes: object) -> None:
        """The next revision of the mission, as the console would put it."""
        self.mission = msgspec.structs.replace(
            self.mission, t_ns=self.mission.t_ns + 1, seq=self.mission.seq + 1, **changes
        )
        self.brain.apply_mission(self.mission)

    def tick(self, follow: bool = False):
        """One 0.1 s step: positions in, the command out (drones reach their slots if `follow`)."""
        self.seq += 1
        for uas, (east, north) in self.where.items():
            fused = self.fx.fused(uas, "czt-GR1A-0001", east, north, 10, self.seq)[1]
            self.brain.on_fused(fused)
        status = self.brain.survey_tick()
        assert status is not None
        command = self.brain.survey_command(status, self.seq, self.fx.T0_NS + self.seq)
        if follow:
            for slot in command.slots:
                self.where[slot.uas_id] = (slot.east_m, slot.north_m)
        self.clock[0] += 0.1
        return status, command


def test_the_brain_commands_a_late_member_along_its_own_lanes() -> None:
    """Through the brain's wiring: membership, fused positions, the command's slots."""
    rig = _BrainRig()
    brain = rig.brain
    rig.where.update({"uas0": (0.0, 0.0), "uas1": (0.0, 60.0)})
    brain.members |= set(rig.where)
    rig.tick()
    rig.tick()
    assert brain.survey is not None and brain.survey.plan is not None
    assert sorted(brain.survey.plan.members) == ["uas0", "uas1"]
    brain.members.add("uas2")
    rig.where["uas2"] = (10.0, 30.0)
    status, command = rig.tick()
    assert status.joined == {"uas2": 4}
    first = brain.survey.plan.assignment()["uas2"][0]
    entry_north = brain.survey.lanes[first].a_m[1]
    slots = []
    for _ in range(10):
        _, command = rig.tick()
        slots.append(next(s for s in command.slots if s.uas_id == "uas2"))
    assert {s.uas_id for s in command.slots} == {"uas0", "uas1", "uas2"}
    assert abs(slots[-1].north_m - entry_north) < abs(slots[0].north_m - entry_north)  # on its way


def test_a_pause_keeps_the_survey_and_it_goes_on_where_it_held() -> None:
    rig = _BrainRig()
    brain = rig.brain
    rig.where["uas0"] = (0.0, 0.0)
    brain.members.add("uas0")
    for _ in range(200):  # 20 s at 4 m/s: past the first 20 m lane
        status, _ = rig.tick(follow=True)
    assert brain.survey is not None and brain.survey.plan is not None
    plan, done = brain.survey.plan, status.lanes_done
    assert done >= 1
    rig.revise(mode="hold")  # the operator pauses: the agents hold where they are
    assert not brain.surveying and brain.survey.plan is plan
    decision = brain.tick()  # the controller's path in hold: the state still says how far
    assert decision is not None
    paused = brain.state(decision, 1, rig.fx.T0_NS)
    assert (paused.mode, paused.survey_lanes_done, paused.survey_lanes_total) == ("hold", done, 12)
    rig.clock[0] += 120.0  # a long pause
    rig.revise(mode="survey", max_speed_mps=2.0)  # resumed, slower
    assert brain.surveying and brain.survey.plan is plan and brain.survey.speed_mps == 2.0
    held = rig.where["uas0"]
    status, command = rig.tick(follow=True)
    assert status.lanes_done == done  # progress kept, not restarted
    slot = command.slots[0]
    assert math.dist((slot.east_m, slot.north_m), held) < 1e-9  # no jump after the pause
    _, command = rig.tick(follow=True)
    assert math.dist((command.slots[0].east_m, command.slots[0].north_m), held) <= 0.2 + 1e-9
    rig.revise(area_max_m=(20.0, 30.0))  # another area in flight: another survey
    assert brain.survey is not None and brain.survey.plan is None
    assert len(brain.survey.lanes) == 6
