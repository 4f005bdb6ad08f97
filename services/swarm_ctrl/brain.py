"""The swarm brain: the fleet's controller on the mesh (`radswarm swarm --fleet F`).

It follows the mission (`MissionWatch`), tracks membership from the agents' liveliness tokens
(`rs/{f}/uas/*/alive`), keeps each member's latest fused measurement of the followed sensor
kind, runs the pure `SwarmController` at 10 Hz and publishes `swarm/cmd` (centre, velocity,
heading, radius, spin phase and rate, a slot per member) and `swarm/state`.

A member's reading is used for the estimate only while it is fresh (≤ `FRESH_S`), RTK-fixed or
-float and not flagged stale; otherwise the member stays in formation but out of the estimate
("RTK lost on one drone: its measurements are not used for control, the formation holds").
A drone the mission lists in `recalled` (sent back by the operator), or that holds
`rs/{f}/uas/{u}/returning` (its agent sent it home: battery below the mission's reserve), gets
no slot and adds no reading: the formation re-spaces over the others, as for a lost drone.

Mission `refine` (a revision the ground issues to spend spare flight time on the least certain
source estimate): the flying members go onto a circle of `refine_radius_m` about
(`refine_east_m`, `refine_north_m`) radially, spread evenly along it, never across the target,
then turn on it at a safe fraction of the mission's speed (`refine_flight.py`, then
`shared.swarm.refine.OrbitFlight`; the speed from `shared.swarm.refine_leg`). The orbit is an
ordinary `SwarmCommand` (centre = target, radius, spin phase and rate, a slot per member), so
the agents advance their slots between commands and gate it as any other. A revision with
another target starts a new orbit; a survey interrupted by a refinement keeps its lanes.

Replicas: several brains (`--id brain-a`, `--id brain-b`) may run at once; exactly one is
active, chosen by `LeaderElection` over liveliness tokens (`shared/swarm/election.py`:
candidates `rs/{f}/swarm/candidate/{id}`, the active one holds `rs/{f}/swarm/leader/{id}`).
Only the active replica publishes. A standby runs the same controller on the same readings
without publishing, and adopts the active one's commanded centre and velocity from
`swarm/cmd`, so at a takeover the formation continues from where it is (re-spaced from the
members' positions) instead of restarting.

Secure profile (`--pki`, identity `brain-{id}`): every command is signed with the brain's key
(`shared.signing`); the mission, the other replicas' commands, and the candidate, leader and
member tokens are believed only from identities whose certificates are in the PKI directory
(brains for the election tokens, drones for `uas/*/alive`), each refusal counted.
"""

from __future__ import annotations

import asyncio
import logging
import math
import os
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import msgspec

from services.swarm_ctrl.config import BrainConfig
from services.swarm_ctrl.refine_flight import RefineFlight
from services.swarm_ctrl.survey_flight import SurveyFlight, SurveyStatus
from shared import keys
from shared.lifecycle import running
from shared.log import setup_logging
from shared.mesh.bridge import LivelinessWatch, Subscription, TypedPublisher
from shared.mesh.runtime import ServiceIdentity, ServiceRuntime, run_event_loop, serve
from shared.messages import (
    FusedMeasurement,
    HealthStatus,
    Mission,
    SourceEstimate,
    SwarmCommand,
    SwarmState,
)
from shared.messages import Slot as WireSlot
from shared.mission import MissionWatch
from shared.pki import PkiError
from shared.signing import SigningKey, TrustStore, from_environment, sign
from shared.swarm.config import ControllerConfig
from shared.swarm.controller import SwarmController
from shared.swarm.election import LeaderElection, candidate_key, leader_key, parse_token
from shared.swarm.refine import OrbitCommand, RefineTarget
from shared.swarm.refine_leg import orbit_speed_mps
from shared.swarm.types import MemberReading, Mode, SwarmDecision

log = logging.getLogger(__name__)

FRESH_S = 2.0
USABLE_FIXES = ("rtk_fixed", "rtk_float")
COMMAND_VALID_S = 1.0
ELECTION_SETTLE_S = 1.0
"""A replica decides after this long: the liveliness history has reached it by then."""


def first_command_seq(t_ns: int) -> int:
    """The first `seq` of a brain's commands: the wall clock in ms, so that a restarted brain
    (same id) continues above the seqs it used before — the agents reject a command whose seq
    does not increase for its brain (replay protection), and a brain restarted from 0 would be
    ignored for good. At ≤ 100 Hz the seqs advance slower than the clock's ms, so this holds
    as long as the ground's clock does not step back by more than the brain's uptime."""
    return t_ns // 1_000_000


def controller_config(
    mission: Mission, estimator: str, overrides: dict[str, object]
) -> ControllerConfig:
    """The controller tuning a mission asks for (hold and abort keep the swarm in place)."""
    mode: Mode = mission.mode if mission.mode in ("seek", "contour") else "hold"
    fence = mission.geofence
    data: dict[str, object] = {
        "mode": mode,
        "contour_cps": mission.contour_cps if mission.mode == "contour" else None,
        "radius_m": mission.radius_m,
        "max_speed_mps": mission.max_speed_mps,
        "spin_min_radps": mission.spin_min_radps,
        "spin_max_radps": mission.spin_max_radps,
        "estimator": estimator,
        "geofence_min_m": (fence.min_east_m, fence.min_north_m),
        "geofence_max_m": (fence.max_east_m, fence.max_north_m),
        **overrides,
    }
    return msgspec.convert(data, ControllerConfig)


def reading_of(
    measurement: FusedMeasurement, roi: str, received_s: float, now_s: float
) -> MemberReading:
    """A member reading from its latest fused measurement: the followed rate and its counts."""
    rate, counts = measurement.gross_rate_cps, float(measurement.gross_counts)
    if roi != "gross":
        match = next((r for r in measurement.rois if r.name == roi), None)
        rate, counts = (match.rate_cps, float(match.counts)) if match else (0.0, 0.0)
    usable = (
        measurement.fix in USABLE_FIXES
        and not measurement.stale
        and now_s - received_s <= FRESH_S
        and (roi == "gross" or any(r.name == roi for r in measurement.rois))
    )
    return MemberReading(
        uas_id=measurement.uas_id,
        east_m=measurement.east_m,
        north_m=measurement.north_m,
        rate_cps=rate,
        counts=counts,
        live_time_s=measurement.live_time_s,
        usable=usable,
    )


@dataclass
class Brain:
    runtime: ServiceRuntime
    fleet: str
    brain_id: str
    sensor_kind: str = "czt"
    estimator: str = "lsq"
    rate_hz: float = 10.0
    tuning: dict[str, object] = field(default_factory=dict)
    members: set[str] = field(default_factory=set)
    latest: dict[str, tuple[FusedMeasurement, float]] = field(default_factory=dict)
    returning: set[str] = field(default_factory=set)
    """Members whose agents left the formation on their own (the `returning` tokens)."""
    key: SigningKey | None = None
    """Signs every command (the secure profile); None on the insecure mesh."""
    trust: TrustStore | None = None
    """Verifies the mission, other replicas' commands and tokens; None: everything believed."""

    def __post_init__(self) -> None:
        self.controller: SwarmController | None = None
        self.mission: Mission | None = None
        self.last_decision: SwarmDecision | None = None
        self.election = LeaderElection(self.brain_id, settle_s=ELECTION_SETTLE_S)
        self.adopted = 0
        self.survey: SurveyFlight | None = None
        self.last_survey: SurveyStatus | None = None
        self.orbit: RefineFlight | None = None
        self.last_orbit: OrbitCommand | None = None
        self._t0 = time.monotonic()

    def now_s(self) -> float:
        return time.monotonic() - self._t0

    def apply_mission(self, mission: Mission) -> None:
        """Start or re-tune the controller for a (new) mission; mode changes keep continuity."""
        config = controller_config(mission, self.estimator, self.tuning)
        if (
            self.controller is None
            or self.mission is None
            or (self.mission.mission_id != mission.mission_id)
        ):
            self.controller = SwarmController(config)
        else:
            self.controller.set_mission(config.mode, config.contour_cps)
        same_mission = self.mission is not None and self.mission.mission_id == mission.mission_id
        self.orbit = self._orbit_for(mission, self.orbit if same_mission else None)
        self._follow_survey(mission)
        self.mission = mission
        log.info(
            "mission applied", extra={"fields": {"mode": config.mode, "id": mission.mission_id}}
        )

    @staticmethod
    def _orbit_for(mission: Mission, current: RefineFlight | None) -> RefineFlight | None:
        """The orbit a refine mission asks for: the current one while the target is the same
        (a recall, say, re-spaces it), a new one for a new target; None in other modes."""
        if mission.mode != "refine":
            return None
        target = RefineTarget(
            mission.refine_east_m, mission.refine_north_m, mission.refine_radius_m,
            mission.refine_channel or "gross",
        )  # fmt: skip
        if current is not None and current.target == target:
            return current
        speed = orbit_speed_mps(mission.max_speed_mps, mission.refine_radius_m)
        log.info(
            "refine orbit",
            extra={"fields": {"east_m": target.east_m, "north_m": target.north_m,
                              "radius_m": target.radius_m, "speed_mps": speed}},
        )  # fmt: skip
        return RefineFlight(target, speed)

    def _follow_survey(self, mission: Mission) -> None:
        """Keep the survey's progress across a pause, an abort (mode hold / abort) or a
        refinement (mode refine) of the same mission; a new mission, another area or spacing,
        or another flying mode ends it."""
        geometry = (mission.area_min_m, mission.area_max_m, mission.line_spacing_m)
        flight = self.survey
        if flight is not None and (
            self.mission is None
            or self.mission.mission_id != mission.mission_id
            or mission.mode not in ("survey", "hold", "abort", "refine")
            or (mission.mode == "survey" and flight.geometry != geometry)
        ):
            self.survey = self.last_survey = flight = None
        if flight is None:
            if mission.mode == "survey":
                self.survey = SurveyFlight(*geometry, speed_mps=mission.max_speed_mps)
        elif mission.mode == "survey":
            flight.speed_mps = mission.max_speed_mps  # a speed edit applies in flight
        else:
            flight.suspend()  # the agents hold or orbit: no carrot runs ahead meanwhile

    @property
    def surveying(self) -> bool:
        """A survey flies now (its progress may be kept while the mission is paused)."""
        mission = self.mission
        return self.survey is not None and mission is not None and mission.mode == "survey"

    def on_fused(self, measurement: FusedMeasurement) -> None:
        if measurement.sensor_id.split("-", 1)[0] != self.sensor_kind:
            return
        held = self.latest.get(measurement.uas_id)
        if held is None or measurement.t_ns >= held[0].t_ns:
            self.latest[measurement.uas_id] = (measurement, self.now_s())

    def readings(self, now_s: float) -> list[MemberReading]:
        assert self.mission is not None
        return [
            reading_of(m, self.mission.roi, received, now_s)
            for uas, (m, received) in sorted(self.latest.items())
            if uas in self.members
            and uas not in self.returning
            and self.mission.recall_of(uas) is None
        ]

    def survey_tick(self) -> SurveyStatus | None:
        """One survey step: slots from the flying members' fresh positions (None: no one yet)."""
        assert self.survey is not None and self.mission is not None
        now = self.now_s()
        flying = self.flying()
        positions = {
            uas: (m.east_m, m.north_m)
            for uas, (m, received) in sorted(self.latest.items())
            if uas in flying and now - received <= FRESH_S
        }
        if not positions and self.survey.plan is None:
            return None
        was_complete = self.last_survey is not None and self.last_survey.complete
        status = self.survey.step(now, positions, flying)
        for uas, lanes in status.joined.items():
            log.info("survey: joined", extra={"fields": {"uas": uas, "lanes": lanes}})
        for uas in status.lost:
            log.info("survey: lost, its lanes re-shared", extra={"fields": {"uas": uas}})
        if status.complete and not was_complete:
            log.info("survey complete", extra={"fields": {"lanes": status.lanes_total}})
        self.last_survey = status
        return status

    def flying(self) -> set[str]:
        """Members with a slot: neither recalled by the operator nor returning on their own."""
        assert self.mission is not None
        return {
            u for u in self.members if self.mission.recall_of(u) is None and u not in self.returning
        }

    def refine_tick(self) -> OrbitCommand | None:
        """One orbit step over the flying members' last positions (None: no one yet).

        Last positions, not only fresh ones: a member whose reading is late for a moment
        keeps its place on the circle instead of making the others re-space twice."""
        assert self.orbit is not None and self.mission is not None
        flying = self.flying()
        positions = {
            uas: (m.east_m, m.north_m)
            for uas, (m, _received) in sorted(self.latest.items())
            if uas in flying
        }
        if not positions:
            return None
        self.last_orbit = self.orbit.step(self.now_s(), positions)
        return self.last_orbit

    def refine_command(self, orbit: OrbitCommand, seq: int, t_ns: int) -> SwarmCommand:
        """The orbit as a formation command: the agents turn their slots at the spin rate."""
        return self._command(
            seq,
            t_ns,
            mode="refine",
            center_east_m=orbit.east_m,
            center_north_m=orbit.north_m,
            vel_east_mps=0.0,
            vel_north_mps=0.0,
            heading_rad=0.0,
            radius_m=orbit.radius_m,
            spin_phase_rad=math.remainder(orbit.spin_phase_rad, 2.0 * math.pi),
            spin_rate_radps=orbit.spin_rate_radps,
            slots=[WireSlot(s.uas_id, s.index, s.east_m, s.north_m) for s in orbit.slots],
        )

    def refine_state(self, orbit: OrbitCommand, seq: int, t_ns: int) -> SwarmState:
        """The orbit for operators and the recorder; T_avg over the usable readings."""
        usable = [r.rate_cps for r in self.readings(self.now_s()) if r.usable]
        return SwarmState(
            t_ns=t_ns,
            seq=seq,
            brain_id=self.brain_id,
            mode="refine",
            members=sorted(self.members),
            t_avg_cps=sum(usable) / len(usable) if usable else 0.0,
            grad_east_cps_per_m=0.0,
            grad_north_cps_per_m=0.0,
            theta_h_rad=0.0,
            heading_rad=0.0,
            error_cps=0.0,
            r_c=0.0,
            spin_rate_radps=orbit.spin_rate_radps,
            estimator="refine",
            survey_lanes_done=self.last_survey.lanes_done if self.last_survey else 0,
            survey_lanes_total=self.last_survey.lanes_total if self.last_survey else 0,
        )

    def survey_command(self, status: SurveyStatus, seq: int, t_ns: int) -> SwarmCommand:
        """Every flying member's carrot as its slot; no velocity, no spin (docs/swarm.md)."""
        n = max(len(status.slots), 1)
        return self._command(
            seq,
            t_ns,
            mode="survey",
            center_east_m=sum(s.east_m for s in status.slots) / n,
            center_north_m=sum(s.north_m for s in status.slots) / n,
            vel_east_mps=0.0,
            vel_north_mps=0.0,
            heading_rad=0.0,
            radius_m=0.0,
            spin_phase_rad=0.0,
            spin_rate_radps=0.0,
            slots=[
                WireSlot(slot.uas_id, index, slot.east_m, slot.north_m)
                for index, slot in enumerate(status.slots)
            ],
        )

    def survey_state(self, status: SurveyStatus, seq: int, t_ns: int) -> SwarmState:
        return SwarmState(
            t_ns=t_ns,
            seq=seq,
            brain_id=self.brain_id,
            mode="survey",
            members=sorted(self.members),
            t_avg_cps=0.0,
            grad_east_cps_per_m=0.0,
            grad_north_cps_per_m=0.0,
            theta_h_rad=0.0,
            heading_rad=0.0,
            error_cps=0.0,
            r_c=0.0,
            spin_rate_radps=0.0,
            estimator="survey",
            survey_lanes_done=status.lanes_done,
            survey_lanes_total=status.lanes_total,
        )

    def on_command(self, command: SwarmCommand) -> None:
        """A standby follows the active replica's centre, so a takeover continues from it."""
        if command.brain_id == self.brain_id or self.election.active:
            return
        if self.controller is None or self.mission is None:
            return
        if command.mission_id != self.mission.mission_id:
            return
        self.controller.adopt(
            (command.center_east_m, command.center_north_m),
            (command.vel_east_mps, command.vel_north_mps),
        )
        self.adopted += 1

    def tick(self) -> SwarmDecision | None:
        """One control step, or None while no member has reported yet."""
        if self.controller is None:
            return None
        now = self.now_s()
        readings = self.readings(now)
        if not readings and self.controller.center_m is None:
            return None
        decision = self.controller.step(now, readings)
        self.last_decision = decision
        return decision

    def _command(self, seq: int, t_ns: int, **formation: Any) -> SwarmCommand:
        """A command of this brain for the current mission: the header here, the formation
        (mode, centre, velocity, heading, radius, spin, slots) from the caller."""
        assert self.mission is not None
        return SwarmCommand(
            t_ns=t_ns,
            seq=seq,
            brain_id=self.brain_id,
            mission_id=self.mission.mission_id,
            altitude_m=self.mission.altitude_m,
            valid_for_s=COMMAND_VALID_S,
            **formation,
        )

    def command(self, decision: SwarmDecision, seq: int, t_ns: int) -> SwarmCommand:
        assert self.mission is not None
        return self._command(
            seq,
            t_ns,
            mode=self.mission.mode,
            center_east_m=decision.center_east_m,
            center_north_m=decision.center_north_m,
            vel_east_mps=decision.vel_east_mps,
            vel_north_mps=decision.vel_north_mps,
            heading_rad=decision.heading_rad,
            radius_m=decision.radius_m,
            spin_phase_rad=decision.spin_phase_rad,
            spin_rate_radps=decision.spin_rate_radps,
            slots=[
                WireSlot(slot.uas_id, index, slot.east_m, slot.north_m)
                for index, slot in enumerate(decision.slots)
            ],
        )

    def state(self, decision: SwarmDecision, seq: int, t_ns: int) -> SwarmState:
        assert self.mission is not None
        source = None
        if decision.source_east_m is not None and decision.source_north_m is not None:
            source = SourceEstimate(decision.source_east_m, decision.source_north_m, 0.0)
        return SwarmState(
            t_ns=t_ns,
            seq=seq,
            brain_id=self.brain_id,
            mode=self.mission.mode,
            members=sorted(self.members),
            t_avg_cps=decision.t_avg_cps,
            grad_east_cps_per_m=decision.gradient_east_cps_per_m,
            grad_north_cps_per_m=decision.gradient_north_cps_per_m,
            theta_h_rad=decision.theta_h_rad,
            heading_rad=decision.heading_rad,
            error_cps=decision.e_s,
            r_c=decision.r_c,
            spin_rate_radps=decision.spin_rate_radps,
            estimator=decision.estimator,
            curvature_per_m=decision.curvature_per_m or 0.0,
            source=source,
            on_contour=decision.phase == "track",
            **self._paused_survey(),
        )

    def _paused_survey(self) -> dict[str, int]:
        """A paused survey's progress, so the console still shows it while the agents hold."""
        sv = self.last_survey if self.survey is not None else None
        if sv is None:
            return {}
        return {"survey_lanes_done": sv.lanes_done, "survey_lanes_total": sv.lanes_total}

    # --- wiring --------------------------------------------------------------------------

    async def run(self) -> None:
        rt = self.runtime
        watch = MissionWatch(rt, self.fleet, self.trust)
        self.apply_mission(await watch.current())
        fused = rt.subscribe(keys.fused(self.fleet, keys.ANY), FusedMeasurement, maxsize=4096)
        agents = rt.watch_liveliness(keys.uas_alive(self.fleet, keys.ANY))
        leaving = rt.watch_liveliness(keys.uas_returning(self.fleet, keys.ANY))
        others = rt.subscribe(keys.swarm_cmd(self.fleet), SwarmCommand)
        replicas = [
            rt.watch_liveliness(candidate_key(self.fleet, keys.ANY)),
            rt.watch_liveliness(leader_key(self.fleet, keys.ANY)),
        ]
        first = first_command_seq(time.time_ns())
        commands = rt.publisher(keys.swarm_cmd(self.fleet), SwarmCommand, first_seq=first)
        states = rt.publisher(keys.swarm_state(self.fleet), SwarmState, first_seq=first)
        rt.add_health_check(self.health)
        rt.declare_token(candidate_key(self.fleet, self.brain_id))
        self.election.start(self.now_s())
        async with asyncio.TaskGroup() as group:
            group.create_task(self._follow_mission(watch))
            group.create_task(self._take_fused(fused))
            group.create_task(self._track_members(agents))
            group.create_task(self._track_returning(leaving))
            group.create_task(self._follow_commands(others))
            for replica_watch in replicas:
                group.create_task(self._track_replicas(replica_watch))
            group.create_task(self._control(commands, states))

    async def _follow_mission(self, watch: MissionWatch) -> None:
        async with running(watch.follow()):
            while True:
                self.apply_mission(await watch.changed())

    async def _take_fused(self, fused: Subscription[FusedMeasurement]) -> None:
        async for received in fused:
            self.on_fused(received.message)

    def _known(self, role: str, ident: str, what: str) -> bool:
        """Whether a token's owner may hold it: any id on the insecure mesh; in the secure
        profile only an identity of `role` with a certificate in the PKI directory."""
        if self.trust is None or ident in self.trust.identities(role):
            return True
        self.runtime.count(f"tokens_rejected_{what}")
        log.warning("token of an unknown identity ignored", extra={"fields": {"id": ident}})
        return False

    async def _track_members(self, agents: LivelinessWatch) -> None:
        """The members' tokens; losing sight of every member holds the election.

        Why: when the ground router restarts, every token vanishes at once, the leader's and
        the agents' alike. A standby would see no leader and take over for a moment, and the
        real leader would still be there once the mesh is back. So while no member is in
        sight each replica keeps its role, and it settles again (`ELECTION_SETTLE_S`) once
        the members come back, so that the leader's token is seen first, as at a start.
        """
        cut_off = False
        async for change in agents:
            uas = keys.parse_key(change.key).uas
            if not self._known("drone", uas, "member"):
                continue
            (self.members.add if change.alive else self.members.discard)(uas)
            log.info("member", extra={"fields": {"uas": uas, "alive": change.alive}})
            if not self.members:
                cut_off = True
                self.election.hold()
            elif cut_off:
                cut_off = False
                self.election.start(self.now_s())

    async def _track_returning(self, tokens: LivelinessWatch) -> None:
        async for change in tokens:
            uas = keys.parse_key(change.key).uas
            (self.returning.add if change.alive else self.returning.discard)(uas)
            log.info("returning on its own", extra={"fields": {"uas": uas, "out": change.alive}})

    async def _follow_commands(self, commands: Subscription[SwarmCommand]) -> None:
        async for received in commands:
            if self.trust is not None and received.message.brain_id != self.brain_id:
                reason = self.trust.verify(received.message, received.payload, time.time_ns())
                if reason is not None:
                    self.runtime.count(f"commands_rejected_{reason}")
                    continue
            self.on_command(received.message)

    async def _track_replicas(self, replicas: LivelinessWatch) -> None:
        async for change in replicas:
            token = parse_token(self.fleet, change.key)
            if token is None or not self._known("brain", token[1], token[0]):
                continue
            self.election.on_token(token[0], token[1], change.alive)
            log.info(
                "replica",
                extra={"fields": {"kind": token[0], "id": token[1], "alive": change.alive}},
            )

    def _elect(self) -> bool:
        """Run the election; declare or withdraw our leader token on a change."""
        was = self.election.active
        active = self.election.decide(self.now_s())
        if active != was:
            token = leader_key(self.fleet, self.brain_id)
            if active:
                if self.controller is not None:
                    self.controller.respace()  # the formation continues from where it is
                self.runtime.declare_token(token)
            else:
                self.runtime.undeclare_token(token)
            self.runtime.count("leader_changes")
            log.info(
                "leader" if active else "standby",
                extra={"fields": {"id": self.brain_id, "others": sorted(self.election.leaders)}},
            )
        return active

    async def _control(
        self, commands: TypedPublisher[SwarmCommand], states: TypedPublisher[SwarmState]
    ) -> None:
        period = 1.0 / self.rate_hz
        next_tick = time.monotonic()
        while True:
            active = self._elect()
            make = self._this_tick()  # a standby ticks too (warm filters), without publishing
            if make is not None and active:
                t_ns = time.time_ns()
                command, state = make(commands.next_seq(), states.next_seq(), t_ns)
                commands.put(command if self.key is None else sign(command, self.key))
                states.put(state)
            next_tick += period
            await asyncio.sleep(max(0.0, next_tick - time.monotonic()))

    def _this_tick(self) -> Callable[[int, int, int], tuple[SwarmCommand, SwarmState]] | None:
        """Step the flight the mission calls for (orbit, survey lanes or the controller) and
        say how to make this tick's command and state from their seqs and time (None: nothing
        to send: no member yet, or no slot)."""
        mode = self.mission.mode if self.mission is not None else None
        if mode == "refine" and self.orbit is not None:
            orbit = self.refine_tick()
            if orbit is None or not orbit.slots:
                return None
            return lambda c, s, t: (
                self.refine_command(orbit, c, t),
                self.refine_state(orbit, s, t),
            )
        if self.surveying:
            status = self.survey_tick()
            if status is None or not status.slots:
                return None
            return lambda c, s, t: (
                self.survey_command(status, c, t),
                self.survey_state(status, s, t),
            )
        decision = self.tick()
        if decision is None:
            return None
        return lambda c, s, t: (self.command(decision, c, t), self.state(decision, s, t))

    def health(self) -> tuple[HealthStatus, str]:
        if self.mission is None:
            return "starting", "waiting for the mission"
        role = "active" if self.election.active else f"standby (leader {self.election.leader()})"
        d = self.last_decision
        if not self.election.active:
            return "ok", role
        if self.mission.mode == "refine" and self.orbit is not None:
            t = self.orbit.target
            flying = len(self.last_orbit.slots) if self.last_orbit is not None else 0
            return "ok", (
                f"{role}: refine ({self.orbit.phase}): orbit of {t.radius_m:.1f} m about "
                f"({t.east_m:.1f}, {t.north_m:.1f}), {flying} flying"
            )
        if self.surveying:
            sv = self.last_survey
            if sv is None:
                return "ok", f"{role}: survey: waiting for members"
            return "ok", f"{role}: survey: {sv.lanes_done}/{sv.lanes_total} lanes"
        if d is None:
            return "ok", f"waiting for members ({len(self.members)} agents up)"
        status: HealthStatus = "ok" if d.n_usable >= 3 or d.mode == "hold" else "degraded"
        away = sorted(self.returning & self.members)
        return status, (
            f"{role}: {d.mode}/{d.phase}: {d.n_usable} usable of {len(self.members)} members, "
            f"T_avg {d.t_avg_cps:.0f} cps"
            + (f"; returning on their own: {', '.join(away)}" if away else "")
        )


def run(config: BrainConfig) -> int:
    """Run one brain replica until SIGTERM/SIGINT; exit code 0 on a clean stop."""
    setup_logging("brain", level=config.log_level)
    tuning = config.tuning_values()
    try:
        security = from_environment(os.environ)
    except PkiError as error:
        print(f"radswarm swarm: {error}", file=sys.stderr)
        return 2
    if security is not None and security[0].common_name != f"brain-{config.id}":
        print(
            f"radswarm swarm: --identity {security[0].common_name} cannot sign the commands of "
            f"brain {config.id!r}: use --identity brain-{config.id}",
            file=sys.stderr,
        )
        return 2
    key, trust = security if security is not None else (None, None)

    async def main(runtime: ServiceRuntime) -> None:
        brain = Brain(
            runtime, config.fleet, config.id, config.sensor, config.estimator, config.rate_hz,
            tuning, key=key, trust=trust,
        )  # fmt: skip
        await brain.run()

    identity = ServiceIdentity(config.id, config.fleet)
    return run_event_loop(serve(identity, main, router=config.router))
