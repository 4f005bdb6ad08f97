"""Survey missions: lawnmower lanes over a rectangle, shared among the drones, re-shared on loss.

Why pure state and not a controller: which lane each drone flies, in which direction, and what
happens to a lost drone's lanes is bookkeeping that the fast simulator and the brain must do the
same way; the caller feeds positions and gets one waypoint per drone back, and decides itself
how to fly to it.

Lanes run east–west at north = area_min + spacing/2 + i·spacing (a single centre lane when the
area is narrower than one spacing). Each drone gets a contiguous block of lanes (as even as
possible), so drones do not cross each other's lanes; it enters each lane at the end nearer to
where it is. A drone lost mid-lane gives that lane (flown again in full) and its queue to the
others, one lane at a time to whoever has the fewest left; with nobody left they wait in a pool.
A drone that joins later (or comes back after it was lost) takes lanes nobody has started:
the pool first, then one at a time from the tail of the queue of whoever has the most left,
while that leaves the giver at least as many as the joiner; a lane being flown never moves.
So every lane is, at any time, in exactly one place: done, being flown, queued, or pooled.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

MAX_LANES = 10_000
"""At most this many lanes (the wire's bound on a survey's lane count)."""
MIN_LINE_SPACING_M = 0.1
"""Lanes closer than this are below any vehicle's tracking error (the wire's bound too)."""


class SurveyError(ValueError):
    """An area or spacing that does not make a survey; `field` names the field at fault."""

    def __init__(self, message: str, field: str) -> None:
        super().__init__(message)
        self.field = field


@dataclass(frozen=True)
class Lane:
    """A straight lane between two ends (east_m, north_m)."""

    a_m: tuple[float, float]
    b_m: tuple[float, float]


@dataclass(frozen=True)
class Waypoint:
    """Where a drone should fly now; `sweeping` is True along a lane, False in transit."""

    east_m: float
    north_m: float
    sweeping: bool
    lane: int


def plan_lanes(
    area_min_m: tuple[float, float], area_max_m: tuple[float, float], line_spacing_m: float
) -> list[Lane]:
    """East–west lanes covering the rectangle at `line_spacing_m` apart."""
    for name, value in (("area_min_m", area_min_m), ("area_max_m", area_max_m)):
        if not all(math.isfinite(v) for v in value):
            raise SurveyError(f"{name} {value} must be finite", name)
    if not math.isfinite(line_spacing_m):
        raise SurveyError(f"line_spacing_m {line_spacing_m} must be finite", "line_spacing_m")
    (e0, n0), (e1, n1) = area_min_m, area_max_m
    for axis, low, high in (("east", e0, e1), ("north", n0, n1)):
        if not low < high:
            raise SurveyError(
                f"area_max_m {axis} {high} must be above area_min_m {axis} {low}", "area_max_m"
            )
    if not line_spacing_m >= MIN_LINE_SPACING_M:
        raise SurveyError(
            f"line_spacing_m {line_spacing_m} must be at least {MIN_LINE_SPACING_M}",
            "line_spacing_m",
        )
    count = max(1, math.floor((n1 - n0) / line_spacing_m + 1e-9))
    if count > MAX_LANES:
        raise SurveyError(
            f"line_spacing_m {line_spacing_m} gives {count} lanes over {n1 - n0:g} m "
            f"north–south (at most {MAX_LANES})",
            "line_spacing_m",
        )
    if count == 1:
        rows = [0.5 * (n0 + n1)]
    else:
        used = (count - 1) * line_spacing_m
        first = n0 + 0.5 * ((n1 - n0) - used)
        rows = [first + i * line_spacing_m for i in range(count)]
    return [Lane((e0, r), (e1, r)) for r in rows]


def check_in_fence(
    area_min_m: tuple[float, float],
    area_max_m: tuple[float, float],
    fence_min_m: tuple[float, float],
    fence_max_m: tuple[float, float],
) -> None:
    """Refuse an area that leaves the geofence: the agents clamp every slot into the fence,
    so a lane end outside it is never reached and the survey would never end."""
    for name, (e, n) in (("area_min_m", area_min_m), ("area_max_m", area_max_m)):
        if not (fence_min_m[0] <= e <= fence_max_m[0] and fence_min_m[1] <= n <= fence_max_m[1]):
            raise SurveyError(
                f"{name} ({e:g}, {n:g}) is outside the geofence "
                f"({fence_min_m[0]:g}, {fence_min_m[1]:g})..({fence_max_m[0]:g}, "
                f"{fence_max_m[1]:g})",
                name,
            )


def assign_lanes(n_lanes: int, ids: Sequence[str]) -> dict[str, list[int]]:
    """Contiguous blocks of lane indices, sizes differing by at most one."""
    if not ids:
        raise SurveyError("a survey needs at least one drone", "drones")
    base, extra = divmod(n_lanes, len(ids))
    out: dict[str, list[int]] = {}
    start = 0
    for k, uid in enumerate(ids):
        size = base + (1 if k < extra else 0)
        out[uid] = list(range(start, start + size))
        start += size
    return out


class SurveyPlan:
    """Progress of a survey; `update` with the drones' positions returns their waypoints."""

    def __init__(self, lanes: Sequence[Lane], ids: Sequence[str], reach_m: float = 0.3):
        self.lanes = list(lanes)
        self.reach_m = reach_m
        self._queues = assign_lanes(len(self.lanes), ids)
        self._current: dict[str, tuple[int, tuple[float, float], tuple[float, float], bool]] = {}
        self._pool: list[int] = []
        """Lanes of drones lost while nobody else was left: the next joiner takes them."""
        self.done: set[int] = set()

    @property
    def complete(self) -> bool:
        return len(self.done) == len(self.lanes)

    @property
    def members(self) -> frozenset[str]:
        """The drones the plan counts on (lost ones are not members until they join again)."""
        return frozenset(self._queues)

    def remaining(self, uid: str) -> int:
        """Lanes still to fly by `uid`, the current one included."""
        return len(self._queues.get(uid, ())) + (1 if uid in self._current else 0)

    def assignment(self) -> dict[str, list[int]]:
        """Each member's lanes still to fly, the one it is flying first (pooled lanes: `""`)."""
        out = {
            uid: ([self._current[uid][0]] if uid in self._current else []) + list(queue)
            for uid, queue in sorted(self._queues.items())
        }
        if self._pool:
            out[""] = list(self._pool)
        return out

    def update(self, positions_m: Mapping[str, tuple[float, float]]) -> dict[str, Waypoint | None]:
        """Advance each drone's lane state from its position; None = nothing left for it."""
        out: dict[str, Waypoint | None] = {}
        for uid, (e, n) in positions_m.items():
            out[uid] = self._advance(uid, e, n)
        return out

    def _advance(self, uid: str, e: float, n: float) -> Waypoint | None:
        for _ in range(3):  # entry reached → exit; exit reached → next lane
            cur = self._current.get(uid)
            if cur is None:
                queue = self._queues.get(uid, [])
                if not queue:
                    return None
                lane_i = queue.pop(0)
                lane = self.lanes[lane_i]
                da = math.hypot(lane.a_m[0] - e, lane.a_m[1] - n)
                db = math.hypot(lane.b_m[0] - e, lane.b_m[1] - n)
                entry, exit_ = (lane.a_m, lane.b_m) if da <= db else (lane.b_m, lane.a_m)
                cur = (lane_i, entry, exit_, False)
                self._current[uid] = cur
            lane_i, entry, exit_, sweeping = cur
            target = exit_ if sweeping else entry
            if math.hypot(target[0] - e, target[1] - n) > self.reach_m:
                return Waypoint(target[0], target[1], sweeping, lane_i)
            if sweeping:
                self.done.add(lane_i)
                del self._current[uid]
            else:
                self._current[uid] = (lane_i, entry, exit_, True)
        cur = self._current.get(uid)
        if cur is None:
            return None
        lane_i, entry, exit_, sweeping = cur
        target = exit_ if sweeping else entry
        return Waypoint(target[0], target[1], sweeping, lane_i)

    def lose(self, uid: str) -> None:
        """`uid` is gone: its unfinished lane and its queue go to the others (fewest first),
        or to the pool when nobody is left."""
        orphans = list(self._queues.pop(uid, []))
        cur = self._current.pop(uid, None)
        if cur is not None:
            orphans.insert(0, cur[0])
        others = list(self._queues)
        if not others:
            self._pool.extend(orphans)
            return
        for lane_i in orphans:
            taker = min(others, key=self.remaining)
            self._queues[taker].append(lane_i)

    def join(self, uid: str, at_m: tuple[float, float] | None = None) -> list[int]:
        """`uid` flies with the survey from now: the lanes it takes (none if already a member).

        It takes the pool, then unstarted lanes one at a time from the tail of the queue of
        the member with the most left, while that member keeps at least as many as the
        joiner: a fair share of what remains, and the givers fly their blocks on undisturbed.
        Its lanes are flown in lane order, starting from the end nearer `at_m` (if given).
        """
        if uid in self._queues:
            return []
        taken, self._pool = list(self._pool), []
        while True:
            donors = sorted(u for u, queue in self._queues.items() if queue)
            if not donors:
                break
            donor = max(donors, key=self.remaining)
            if self.remaining(donor) < len(taken) + 2:
                break
            taken.append(self._queues[donor].pop())
        taken.sort()
        if at_m is not None and len(taken) > 1:
            first, last = self.lanes[taken[0]], self.lanes[taken[-1]]
            if abs(last.a_m[1] - at_m[1]) < abs(first.a_m[1] - at_m[1]):
                taken.reverse()
        self._queues[uid] = list(taken)
        return taken
