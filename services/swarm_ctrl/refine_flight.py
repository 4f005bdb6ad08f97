"""The brain's refinement flight: onto the circle radially, spread along it, then orbit.

Pure (positions and time in, an `OrbitCommand` out). Why not `OrbitFlight` at once: the agents
fly straight to their slot, and `OrbitFlight` puts the members evenly on the circle from the
first step, so a member whose slot lies across the circle flies over the target — the very
source being refined. Within a metre of a strong source a CZT window is counted near
saturation and its position matters to centimetres: in the fleet such overflights put windows
the true field misses by hundreds of sigmas into the estimate (a spurious source beside the
orbited one, strengths tens of per cent off). So the flight has three phases, none of which
crosses the circle's inner disc:

1. **approach**: each member's slot is the circle's point on its own bearing from the target
   (a radial path), until every member is within `ON_ORBIT_M` of the circle;
2. **spread**: the members, in their angular order, get evenly spaced angles (the first keeps
   its bearing) and their slots move along the circle towards them (the order is kept, no one
   crosses another) at the orbit speed, never more than `LEAD_RAD` ahead of the member, until
   each is within `SPREAD_TOL_RAD` of its angle;
3. **orbit**: `shared.swarm.refine.OrbitFlight` from there (already evenly spaced, so its own
   re-spacing moves no one).

A phase that does not finish within `PHASE_MAX_S` (a member held back) gives way to the next.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

from shared.swarm.refine import OrbitCommand, OrbitFlight, OrbitSlot, RefineTarget

ON_ORBIT_M = 0.5
SPREAD_TOL_RAD = 0.1
LEAD_RAD = 0.5
PHASE_MAX_S = 30.0
TWO_PI = 2.0 * math.pi


class RefineFlight:
    def __init__(
        self, target: RefineTarget, speed_mps: float, phase_max_s: float = PHASE_MAX_S
    ) -> None:
        if not (speed_mps > 0 and target.radius_m > 0):
            raise ValueError("a refinement flight needs a positive speed and radius")
        self.target = target
        self.speed_mps = speed_mps
        self.phase_max_s = phase_max_s
        self.phase = "approach"
        self.orbit: OrbitFlight | None = None
        self._phase_since_s: float | None = None
        self._last_s: float | None = None
        self._first_rad = 0.0
        self._goal_rad: dict[str, float] = {}
        """Spread: each member's angle, counted from the first member's bearing."""
        self._carrot_rad: dict[str, float] = {}

    def step(self, t_s: float, positions: Mapping[str, tuple[float, float]]) -> OrbitCommand:
        """The command at `t_s` for the members at `positions` (at least one)."""
        dt = 0.0 if self._last_s is None else max(0.0, t_s - self._last_s)
        self._last_s = t_s
        if self._phase_since_s is None:
            self._phase_since_s = t_s
        overdue = t_s - self._phase_since_s >= self.phase_max_s
        if self.phase == "approach":
            if not (overdue or all(self._off_m(p) <= ON_ORBIT_M for p in positions.values())):
                return self._command({u: self._bearing(p) for u, p in positions.items()})
            self._begin_spread(t_s, positions)
            overdue = False
        if self.phase == "spread":
            if set(positions) != set(self._goal_rad):
                self._begin_spread(t_s, positions)  # a member left or joined: spread again
            bearings = {u: self._bearing(p) for u, p in positions.items()}
            spread = all(
                abs(math.remainder(bearings[u] - self._first_rad - goal, TWO_PI)) <= SPREAD_TOL_RAD
                for u, goal in self._goal_rad.items()
            )
            if not (overdue or spread):
                return self._spread(dt, bearings)
            self.phase, self._phase_since_s = "orbit", t_s
            self.orbit = OrbitFlight(self.target, self.speed_mps)
        assert self.orbit is not None
        return self.orbit.step(t_s, positions)

    def _begin_spread(self, t_s: float, positions: Mapping[str, tuple[float, float]]) -> None:
        """Angles counted from the member after the widest gap, counter-clockwise: the k-th
        member's goal is 2πk/n, and it moves there directly on that unwrapped scale (forward
        or back), so the order is kept and no path runs through another member's."""
        bearings = {u: self._bearing(p) for u, p in positions.items()}
        order = sorted(bearings, key=lambda u: bearings[u] % TWO_PI)
        n = len(order)
        gaps = [(bearings[order[(k + 1) % n]] - bearings[u]) % TWO_PI for k, u in enumerate(order)]
        if n > 1:
            start = (max(range(n), key=lambda k: gaps[k]) + 1) % n
            order = order[start:] + order[:start]
        self._first_rad = bearings[order[0]]
        self._goal_rad = {u: TWO_PI * k / n for k, u in enumerate(order)}
        self._carrot_rad = {u: (bearings[u] - self._first_rad) % TWO_PI for u in order}
        self.phase, self._phase_since_s = "spread", t_s

    def _spread(self, dt: float, bearings: Mapping[str, float]) -> OrbitCommand:
        """Each carrot towards its goal at the orbit speed, at most `LEAD_RAD` ahead."""
        rate = self.speed_mps / self.target.radius_m
        for uid, goal in self._goal_rad.items():
            carrot = self._carrot_rad[uid]
            drone = carrot + math.remainder(bearings[uid] - self._first_rad - carrot, TWO_PI)
            direction = 1.0 if goal >= carrot else -1.0
            if (carrot - drone) * direction < LEAD_RAD:
                carrot += direction * min(abs(goal - carrot), rate * dt)
            self._carrot_rad[uid] = carrot
        return self._command({u: self._first_rad + a for u, a in self._carrot_rad.items()})

    def _off_m(self, position: tuple[float, float]) -> float:
        t = self.target
        return abs(math.hypot(position[0] - t.east_m, position[1] - t.north_m) - t.radius_m)

    def _bearing(self, position: tuple[float, float]) -> float:
        de, dn = position[0] - self.target.east_m, position[1] - self.target.north_m
        return math.atan2(dn, de) if (de, dn) != (0.0, 0.0) else 0.0

    def _command(self, angles: Mapping[str, float]) -> OrbitCommand:
        """Slots on the circle at these angles, no spin (approach and spread)."""
        t = self.target
        slots = [
            OrbitSlot(uid, k, t.east_m + t.radius_m * math.cos(a),
                      t.north_m + t.radius_m * math.sin(a), 0.0, 0.0)
            for k, (uid, a) in enumerate(sorted(angles.items()))
        ]  # fmt: skip
        return OrbitCommand(t.east_m, t.north_m, t.radius_m, 0.0, 0.0, slots)
