"""Survey missions: lawnmower lanes over a rectangle, shared among the drones, re-shared on loss.

Why pure state and not a controller: which lane each drone flies, in which direction, and what
happens to a lost drone's lanes is bookkeeping that the fast simulator and the brain must do the
same way; the caller feeds positions and gets one waypoint per drone back, and decides itself
how to fly to it.

Lanes run east–west at north = area_min + spacing/2 + i·spacing (a single centre lane when the
area is narrower than one spacing). Each drone gets a contiguous block of lanes (as even as
possible), so drones do not cross each other's lanes; it enters each lane at the end nearer to
where it is. A drone lost mid-lane gives that lane (flown again in full) and its queue to the
others, one lane at a time to whoever has the fewest left.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

MAX_LANES = 10_000


class SurveyError(ValueError):
    """An area or spacing that does not make a survey (names the field at fault)."""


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
    (e0, n0), (e1, n1) = area_min_m, area_max_m
    if not all(math.isfinite(v) for v in (e0, n0, e1, n1, line_spacing_m)):
        raise SurveyError("survey area and line_spacing_m must be finite")
    if not (e0 < e1 and n0 < n1):
        raise SurveyError(f"area_min_m {area_min_m} must be below area_max_m {area_max_m}")
    if line_spacing_m <= 0:
        raise SurveyError(f"line_spacing_m {line_spacing_m} must be positive")
    count = max(1, math.floor((n1 - n0) / line_spacing_m + 1e-9))
    if count > MAX_LANES:
        raise SurveyError(f"{count} lanes (more than {MAX_LANES}): line_spacing_m too small")
    if count == 1:
        rows = [0.5 * (n0 + n1)]
    else:
        used = (count - 1) * line_spacing_m
        first = n0 + 0.5 * ((n1 - n0) - used)
        rows = [first + i * line_spacing_m for i in range(count)]
    return [Lane((e0, r), (e1, r)) for r in rows]


def assign_lanes(n_lanes: int, ids: Sequence[str]) -> dict[str, list[int]]:
    """Contiguous blocks of lane indices, sizes differing by at most one."""
    if not ids:
        raise SurveyError("a survey needs at least one drone")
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
        self.done: set[int] = set()

    @property
    def complete(self) -> bool:
        return len(self.done) == len(self.lanes)

    def remaining(self, uid: str) -> int:
        """Lanes still to fly by `uid`, the current one included."""
        return len(self._queues.get(uid, ())) + (1 if uid in self._current else 0)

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
        """`uid` is gone: its unfinished lane and its queue go to the others (fewest first)."""
        orphans = list(self._queues.pop(uid, []))
        cur = self._current.pop(uid, None)
        if cur is not None:
            orphans.insert(0, cur[0])
        others = list(self._queues)
        if not others:
            return
        for lane_i in orphans:
            taker = min(others, key=self.remaining)
            self._queues[taker].append(lane_i)
