"""The brain's survey flight: lawnmower lanes shared among the drones, flown by moving slots.

Pure (positions and time in, slots out). The lane bookkeeping — which drone flies which lane,
in which direction, and who takes a lost drone's lanes — is `shared.swarm.survey.SurveyPlan`,
the same as in the fast simulator. This module adds what flying it over the mesh needs:

* the plan is made once every member (agent liveliness token) reports a position and the set
  has been the same for `settle_s` — the drones come up one by one, and a plan made at the
  first one gives it every lane (seen in a loaded fleet: one drone flew all eight lanes) — or,
  should a member never report, `max_wait_s` after the first position, over those that do;
* a flying member with a fresh position that the plan does not count on — it came up after
  the plan was made, or it was lost and its token is back — joins it (`SurveyPlan.join`): it
  takes a fair share of the lanes nobody has started, and its carrot starts where it is;
* each drone's slot is a carrot that moves towards its waypoint at the mission's speed, but
  never more than `lead_m` ahead of the drone: the agents fly to their slot (the command's
  velocity and spin are zero), so the drone flies the lane at about the mission speed, and a
  drone held back (wind, a slow link) is waited for instead of cut loose;
* a member whose liveliness token is gone, whom the operator recalled, or who returns on its
  own (battery below the reserve) is lost to the plan: its unfinished lane and its queue go
  to the others at once;
* a drone with no lane left, or whose position is stale, hovers at its last position;
* a pause (`suspend`) keeps the plan and its progress: after it each drone goes on with its
  lane from where it held.

The agents still gate every command (freshness, fence, replay): a survey slot is an ordinary
slot of a `SwarmCommand`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Set
from dataclasses import dataclass, field

from shared.swarm.survey import SurveyPlan, plan_lanes

REACH_M = 1.0
"""A lane end counts as reached within this distance (the vehicle's tracking error is ~0.3 m)."""
LEAD_M = 3.0
SETTLE_S = 3.0
MAX_WAIT_S = 30.0


@dataclass(frozen=True)
class SurveySlot:
    uas_id: str
    east_m: float
    north_m: float


@dataclass(frozen=True)
class SurveyStatus:
    """One step's outcome: a slot per flying member, and the plan's progress."""

    slots: list[SurveySlot]
    lanes_done: int
    lanes_total: int
    joined: dict[str, int] = field(default_factory=dict)
    """Drones that joined the plan at this step, with the number of lanes each took."""
    lost: tuple[str, ...] = ()
    """Drones the plan lost at this step (their lanes went to the others)."""

    @property
    def complete(self) -> bool:
        return self.lanes_total > 0 and self.lanes_done == self.lanes_total


@dataclass
class SurveyFlight:
    area_min_m: tuple[float, float]
    area_max_m: tuple[float, float]
    line_spacing_m: float
    speed_mps: float
    settle_s: float = SETTLE_S
    max_wait_s: float = MAX_WAIT_S
    lead_m: float = LEAD_M
    plan: SurveyPlan | None = None
    carrots: dict[str, tuple[float, float]] = field(default_factory=dict)
    lost: set[str] = field(default_factory=set)
    """Drones lost to the plan and not back (yet)."""
    _candidates: frozenset[str] = frozenset()
    _since_s: float = 0.0
    _first_s: float | None = None
    _last_s: float | None = None

    def __post_init__(self) -> None:
        self.lanes = plan_lanes(self.area_min_m, self.area_max_m, self.line_spacing_m)

    @property
    def geometry(self) -> tuple[tuple[float, float], tuple[float, float], float]:
        """What the lanes are made of: another area or spacing is another survey."""
        return self.area_min_m, self.area_max_m, self.line_spacing_m

    def suspend(self) -> None:
        """The survey is paused (the agents hold): the next step moves no carrot, however long
        the pause, instead of jumping it by speed × pause towards the waypoint."""
        self._last_s = None

    def step(
        self, now_s: float, positions: Mapping[str, tuple[float, float]], members: Set[str]
    ) -> SurveyStatus:
        """Slots for `positions` (fresh positions of flying members) at time `now_s`."""
        dt = 0.0 if self._last_s is None else max(0.0, now_s - self._last_s)
        self._last_s = now_s
        if self.plan is None and not self._settled(now_s, frozenset(positions), members):
            return self._hover(positions)
        if self.plan is None:
            self.plan = SurveyPlan(self.lanes, sorted(positions), reach_m=REACH_M)
            self.carrots = dict(positions)
        plan = self.plan
        gone = tuple(sorted(plan.members - set(members)))
        for uid in gone:
            plan.lose(uid)
            self.lost.add(uid)
        joined = {}
        for uid in sorted(set(positions) - plan.members):
            if uid in members:
                joined[uid] = len(plan.join(uid, at_m=positions[uid]))
                self.carrots[uid] = positions[uid]  # a drone back from loss: not its old carrot
                self.lost.discard(uid)
        ours = {uid: p for uid, p in positions.items() if uid in plan.members}
        waypoints = plan.update(ours)
        slots = []
        for uid, (east, north) in sorted(positions.items()):
            waypoint = waypoints.get(uid)
            if waypoint is None:
                carrot = self.carrots.setdefault(uid, (east, north))
            else:
                carrot = self._advance(uid, (east, north), (waypoint.east_m, waypoint.north_m), dt)
            slots.append(SurveySlot(uid, *carrot))
        return SurveyStatus(slots, len(plan.done), len(self.lanes), joined, gone)

    def _settled(self, now_s: float, ids: frozenset[str], members: Set[str]) -> bool:
        """Every member reports and the set is stable, or the wait for the rest is over."""
        if not ids:
            return False
        if self._first_s is None:
            self._first_s = now_s
        if ids != self._candidates:
            self._candidates, self._since_s = ids, now_s
        stable = now_s - self._since_s >= self.settle_s
        return (stable and ids >= members) or now_s - self._first_s >= self.max_wait_s

    def _hover(self, positions: Mapping[str, tuple[float, float]]) -> SurveyStatus:
        slots = [SurveySlot(uid, e, n) for uid, (e, n) in sorted(positions.items())]
        return SurveyStatus(slots, 0, len(self.lanes))

    def _advance(
        self, uid: str, drone: tuple[float, float], target: tuple[float, float], dt: float
    ) -> tuple[float, float]:
        """Move the carrot towards `target` by speed·dt, at most `lead_m` ahead of the drone."""
        ce, cn = self.carrots.get(uid, drone)
        de, dn = target[0] - ce, target[1] - cn
        dist = math.hypot(de, dn)
        ahead = math.hypot(ce - drone[0], cn - drone[1])
        step = min(dist, self.speed_mps * dt) if ahead < self.lead_m else 0.0
        if dist > 0 and step > 0:
            ce, cn = ce + de / dist * step, cn + dn / dist * step
        self.carrots[uid] = (ce, cn)
        return ce, cn
