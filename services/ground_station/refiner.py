"""The ground's automatic refiner: when the main mission is over, spend `refine_s` of spare
flight time orbiting the least certain source estimate, one leg at a time.

Pure (no I/O, no clock: times and messages come in; the station's wiring, `refine_pass.py`,
turns the decisions into mission revisions through the console's `MissionControl`):

* **when**: the main mission is over — a contour or seek `after_s` after it started, a survey
  once the brain's `SwarmState` reports every lane flown. "Started" is the later of the
  revision that put the plan's mode in force and the first fused measurement the station
  received, so a staged mission's time on the ground does not count, nor the time before the
  drones' services report;
* **where**: the station's live `SourceEstimates` — the reported sources of every channel, their
  gross-equivalent strength (`strength_cps_at_1m`, which sets the orbit radius through
  `orbit_cps`) and 95 % semi-major axis — into `shared.swarm.refine.choose_target`, with the
  legs already flown as its visited list;
* **how long**: a leg is one revolution of the orbit (at least `MIN_LEG_S`) plus the flight onto
  it from the formation's centre; then the target is chosen again on the estimate that leg
  improved. When `refine_s` is spent, or every estimate is settled, the refiner hands the
  mission back to the plan's mode, which ends as it does without a refinement (with no leg
  flown — nothing needed it — that revision only marks the end);
* **operators**: a leg an operator starts (with or without a target) counts as a leg; a pause
  holds the pass (its time runs on), an abort, or the plan's mode put back by an operator
  (resume, edit, `refine_end`), ends it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

from shared.messages import EstimatedSource, Mission, SourceEstimates, SwarmState
from shared.swarm.refine import (
    ORBIT_CPS,
    RefineCandidate,
    RefineTarget,
    choose_target,
    visits_of,
)
from shared.swarm.refine_leg import MIN_LEG_S, leg_duration_s

PLAN_MODES = ("seek", "contour", "survey")
RETRY_NS = 5_000_000_000
"""A leg asked for but not yet in force (refused, or not yet put) is asked again after this."""

Phase = Literal["waiting", "refining", "done"]


@dataclass(frozen=True)
class Leg:
    """One orbit flown: its target, radius, when it began and when it is due to end."""

    east_m: float
    north_m: float
    radius_m: float
    channel: str
    issued_by: str
    started_ns: int
    ends_ns: int


@dataclass(frozen=True)
class StartLeg:
    """Put a refine revision with this target."""

    target: RefineTarget
    reason: str


@dataclass(frozen=True)
class EndRefine:
    """Hand the mission back to the plan's mode (with no leg in force: a revision in the
    plan's mode all the same, which changes nothing in flight and marks the end)."""

    reason: str
    legs: int


Decision = StartLeg | EndRefine


def candidates(estimates: SourceEstimates | None) -> list[RefineCandidate]:
    """The reported sources of every channel, as the refiner ranks them (no estimate: none)."""
    if estimates is None:
        return []
    return [_candidate(s) for s in estimates.sources if s.reported]


def _candidate(source: EstimatedSource) -> RefineCandidate:
    major = source.ellipse_95.major_m
    return RefineCandidate(
        east_m=source.east_m,
        north_m=source.north_m,
        strength_cps_at_1m=source.strength_cps_at_1m,
        major_m=math.inf if major is None else major,
        open=source.open or major is None,
        channel=source.channel,
    )


def target_of(mission: Mission) -> RefineTarget | None:
    """The orbit a revision asks for (None unless its mode is `refine`)."""
    if mission.mode != "refine":
        return None
    return RefineTarget(
        mission.refine_east_m, mission.refine_north_m, mission.refine_radius_m,
        mission.refine_channel or "gross",
    )  # fmt: skip


@dataclass
class Refiner:
    """One mission's refinement pass: fed what the station sees, asked once a second."""

    refine_s: float
    after_s: float | None
    """Contour or seek: the main mission's length. None: a survey, over once its lanes are."""
    orbit_cps: float = ORBIT_CPS
    min_leg_s: float = MIN_LEG_S
    phase: Phase = "waiting"
    legs: list[Leg] = field(default_factory=list)
    refused: list[tuple[float, float]] = field(default_factory=list)
    """Targets whose revision was refused (an orbit leaving the fence): not chosen again."""
    ended: str = ""
    """Why the pass ended ("" while it has not)."""
    started_ns: int | None = None
    """When the refinement began (the main mission was over)."""
    deadline_ns: int | None = None
    _plan_since_ns: int | None = None
    _first_fused_ns: int | None = None
    _survey_done: bool = False
    _centre_m: tuple[float, float] | None = None
    _asked: tuple[RefineTarget, int] | None = None
    _approach_from: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        if not (self.refine_s > 0 and self.orbit_cps > 0 and self.min_leg_s > 0):
            raise ValueError("refine_s, orbit_cps and min_leg_s must be > 0")
        if self.after_s is not None and self.after_s < 0:
            raise ValueError("after_s must be >= 0")

    # --- what the station sees --------------------------------------------------------------

    def note_fused(self, now_ns: int) -> None:
        if self._first_fused_ns is None:
            self._first_fused_ns = now_ns

    def note_state(self, state: SwarmState) -> None:
        """A survey is over once the brain reports every lane flown."""
        if state.survey_lanes_total > 0 and state.survey_lanes_done == state.survey_lanes_total:
            self._survey_done = True

    def note_centre(self, east_m: float, north_m: float) -> None:
        """The formation's commanded centre (`SwarmCommand`): where a leg's approach starts."""
        self._centre_m = (east_m, north_m)

    def note_revision(self, mission: Mission) -> None:
        """A mission revision put (ours or an operator's): a refine one is a leg from its
        `t_ns`, even when another replaces it before the next step."""
        target = target_of(mission)
        if self.phase == "refining" and target is not None:
            self._adopt(mission, target)

    def refused_target(self, target: RefineTarget) -> None:
        """The control refused this target: never choose it again, ask again at once."""
        self.refused.append((target.east_m, target.north_m))
        self._asked = None

    def flyable(self, found: list[RefineCandidate]) -> list[RefineCandidate]:
        """The candidates that are not a target the control refused."""
        return [c for c in found if visits_of(c, self.refused) == 0]

    @property
    def visited(self) -> list[tuple[float, float]]:
        return [(leg.east_m, leg.north_m) for leg in self.legs]

    # --- the decision -----------------------------------------------------------------------

    def step(
        self, now_ns: int, plan: Mission, current: Mission, estimates: SourceEstimates | None
    ) -> Decision | None:
        """What to do now, given the plan, the revision in force and the latest estimate."""
        if self.phase == "done":
            return None
        if self.phase == "waiting":
            if not self._main_over(now_ns, plan, current):
                return None
            self.phase, self.started_ns = "refining", now_ns
            self.deadline_ns = now_ns + round(self.refine_s * 1e9)
        return self._refining(now_ns, plan, current, estimates)

    def _main_over(self, now_ns: int, plan: Mission, current: Mission) -> bool:
        if current.mode != plan.mode or plan.mode not in PLAN_MODES:
            return False  # staged, paused, aborted: not flying the plan
        if self._plan_since_ns is None:
            self._plan_since_ns = current.t_ns
        if plan.mode == "survey" or self.after_s is None:
            return self._survey_done
        if self._first_fused_ns is None:
            return False
        start_ns = max(self._plan_since_ns, self._first_fused_ns)
        return now_ns >= start_ns + round(self.after_s * 1e9)

    def _refining(
        self, now_ns: int, plan: Mission, current: Mission, estimates: SourceEstimates | None
    ) -> Decision | None:
        assert self.deadline_ns is not None
        if current.mode == "abort":
            return self._end("the mission was aborted", issue=False)
        if current.mode == "hold":
            return None  # paused: the pass waits, its time runs on
        if current.mode == plan.mode and self.legs:
            return self._end("the plan's mode was put back", issue=False)
        if now_ns >= self.deadline_ns:
            return self._end("refine_s spent", issue=True)
        target = target_of(current)
        if target is not None:
            self._adopt(current, target)
        leg = self.legs[-1] if self.legs else None
        if leg is not None and target is not None and now_ns < leg.ends_ns:
            return None
        if self._asked is not None and now_ns < self._asked[1] + RETRY_NS:
            return None
        found = self.flyable(candidates(estimates))
        choice = choose_target(found, self.visited, orbit_cps=self.orbit_cps)
        if choice is None:
            if found:
                return self._end("every estimate settled", issue=True)
            return None  # no estimate yet: wait for one
        self._asked = (choice, now_ns)
        self._approach_from = self._centre_m
        chosen = next(c for c in found if (c.east_m, c.north_m) == (choice.east_m, choice.north_m))
        visits = visits_of(chosen, self.visited)
        return StartLeg(choice, f"least certain estimate ({visits} earlier legs on it)")

    def _adopt(self, current: Mission, target: RefineTarget) -> None:
        """A refine revision in force (ours or an operator's) is a leg from its `t_ns`."""
        last = self.legs[-1] if self.legs else None
        if last is not None and (last.east_m, last.north_m, last.radius_m) == (
            target.east_m, target.north_m, target.radius_m,
        ):  # fmt: skip
            return
        approach_m = 0.0
        start = self._approach_from if self._asked is not None else self._centre_m
        if start is not None:
            d = math.hypot(start[0] - target.east_m, start[1] - target.north_m)
            approach_m = abs(d - target.radius_m)
        length_s = leg_duration_s(current.max_speed_mps, target.radius_m, approach_m,
                                  self.min_leg_s)  # fmt: skip
        self.legs.append(
            Leg(target.east_m, target.north_m, target.radius_m, target.channel, current.issued_by,
                current.t_ns, current.t_ns + round(length_s * 1e9))
        )  # fmt: skip
        self._asked = None

    def _end(self, reason: str, *, issue: bool) -> Decision | None:
        self.phase, self.ended = "done", reason
        return EndRefine(reason, len(self.legs)) if issue else None
