"""Refinement: spend spare flight time where the source estimate is least certain.

Why: a contour lap or a survey constrains some sources poorly — an interior source seen from a
perimeter 10–15 m away, in the glare of stronger neighbours, keeps a wide 95 % ellipse. The
ellipses say where the estimate is weak; this module turns them into flight. Two pure pieces,
shared by the fast simulator and the brain:

* `choose_target` picks the least certain source — an open one (outside the surveyed hull,
  unbounded or non-elliptical profile) first, else the largest 95 % semi-major axis, divided by
  one plus the number of times it was already orbited, so that one stubborn source does not
  take all the time — and an orbit radius at which that source alone gives `orbit_cps`;
* `OrbitFlight` puts the members evenly on that circle about the target and turns it at a
  tangential speed, so that every bearing is seen within 1/n of a revolution and the source's
  own counts dominate its neighbours'. It is a formation command (centre, radius, spin): the
  agents already advance such slots between commands.

No I/O and no clock: estimates and times come in.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

ORBIT_CPS = 5000.0
"""Gross count rate the target alone should give on the orbit: ~10× a typical contour level,
well inside a CZT's linear range (dead time ≪ 1 %)."""
MIN_RADIUS_M = 2.0
MAX_RADIUS_M = 15.0
SETTLED_MAJOR_M = 0.1
"""A closed ellipse with a 95 % semi-major axis below this is as good as flying can make it."""
SAME_SOURCE_M = 2.0
"""An estimate within this of an orbited target is the same source (for the visit count)."""


@dataclass(frozen=True)
class RefineCandidate:
    """What the refiner needs of one estimated source (any channel)."""

    east_m: float
    north_m: float
    strength_cps_at_1m: float
    """Gross-equivalent counts/s at 1 m: it sets the orbit radius through `orbit_cps`."""
    major_m: float
    """Semi-major axis of the 95 % position ellipse."""
    open: bool = False
    channel: str = "gross"


@dataclass(frozen=True)
class RefineTarget:
    east_m: float
    north_m: float
    radius_m: float
    channel: str = "gross"


def orbit_radius_m(
    strength_cps_at_1m: float,
    orbit_cps: float = ORBIT_CPS,
    min_radius_m: float = MIN_RADIUS_M,
    max_radius_m: float = MAX_RADIUS_M,
) -> float:
    """The radius at which an inverse-square source of this strength gives `orbit_cps`."""
    if not (orbit_cps > 0 and 0 < min_radius_m <= max_radius_m):
        raise ValueError("orbit_cps and the radius bounds must be positive, min ≤ max")
    if not math.isfinite(strength_cps_at_1m) or strength_cps_at_1m <= 0:
        return max_radius_m
    return min(max_radius_m, max(min_radius_m, math.sqrt(strength_cps_at_1m / orbit_cps)))


def visits_of(candidate: RefineCandidate, visited: Sequence[tuple[float, float]]) -> int:
    """How many past targets were this source."""
    return sum(
        1
        for e, n in visited
        if math.hypot(candidate.east_m - e, candidate.north_m - n) <= SAME_SOURCE_M
    )


def uncertainty_score(candidate: RefineCandidate, visits: int) -> float:
    """Bigger is less certain: open regions rank above every closed one."""
    major = candidate.major_m if math.isfinite(candidate.major_m) else math.inf
    base = math.inf if candidate.open else major
    return base / (1 + visits) if math.isfinite(base) else 1e12 / (1 + visits)


def choose_target(
    candidates: Sequence[RefineCandidate],
    visited: Sequence[tuple[float, float]] = (),
    *,
    orbit_cps: float = ORBIT_CPS,
    min_radius_m: float = MIN_RADIUS_M,
    max_radius_m: float = MAX_RADIUS_M,
    settled_major_m: float = SETTLED_MAJOR_M,
) -> RefineTarget | None:
    """The least certain source to orbit next, or None when every estimate is settled."""
    best: tuple[float, RefineCandidate] | None = None
    for c in candidates:
        if not (math.isfinite(c.east_m) and math.isfinite(c.north_m)):
            continue
        if not c.open and c.major_m <= settled_major_m:
            continue
        score = uncertainty_score(c, visits_of(c, visited))
        if best is None or score > best[0]:
            best = (score, c)
    if best is None:
        return None
    c = best[1]
    radius = orbit_radius_m(c.strength_cps_at_1m, orbit_cps, min_radius_m, max_radius_m)
    return RefineTarget(c.east_m, c.north_m, radius, c.channel)


@dataclass(frozen=True)
class OrbitSlot:
    uas_id: str
    index: int
    east_m: float
    north_m: float
    vel_east_mps: float
    vel_north_mps: float


@dataclass(frozen=True)
class OrbitCommand:
    """A formation command: centre, radius, spin phase and rate, and each member's slot."""

    east_m: float
    north_m: float
    radius_m: float
    spin_phase_rad: float
    spin_rate_radps: float
    slots: list[OrbitSlot]


class OrbitFlight:
    """Members evenly on a circle about the target, turning at `speed_mps` along it.

    The members keep the angular order they had about the target when the orbit began (no
    crossing on the way out); when a member leaves or joins, the first remaining member keeps
    its slot and the others re-space evenly after it.
    """

    def __init__(self, target: RefineTarget, speed_mps: float, direction: int = 1):
        if not (speed_mps > 0 and target.radius_m > 0 and direction in (1, -1)):
            raise ValueError("orbit needs a positive speed and radius, direction ±1")
        self.target = target
        self.rate_radps = direction * speed_mps / target.radius_m
        self._order: tuple[str, ...] = ()
        self._phase_rad = 0.0
        self._t_s: float | None = None

    def step(self, t_s: float, positions: Mapping[str, tuple[float, float]]) -> OrbitCommand:
        """The orbit at `t_s` for the members at `positions` (fresh positions of flyers)."""
        te, tn = self.target.east_m, self.target.north_m
        if self._t_s is not None:
            self._phase_rad += self.rate_radps * max(0.0, t_s - self._t_s)
        self._t_s = t_s
        members = tuple(sorted(positions))
        if set(members) != set(self._order):
            self._respace(positions)
        n = max(1, len(self._order))
        r = self.target.radius_m
        slots = []
        for k, uid in enumerate(self._order):
            a = self._phase_rad + 2.0 * math.pi * k / n
            slots.append(
                OrbitSlot(
                    uid,
                    k,
                    te + r * math.cos(a),
                    tn + r * math.sin(a),
                    -self.rate_radps * r * math.sin(a),
                    self.rate_radps * r * math.cos(a),
                )
            )
        return OrbitCommand(te, tn, r, self._phase_rad, self.rate_radps, slots)

    def _respace(self, positions: Mapping[str, tuple[float, float]]) -> None:
        te, tn = self.target.east_m, self.target.north_m
        kept = [u for u in self._order if u in positions]
        new = [u for u in sorted(positions) if u not in kept]
        if not kept:  # the orbit begins: order by bearing, phase from the first member
            bearing = {u: math.atan2(positions[u][1] - tn, positions[u][0] - te) for u in new}
            order = sorted(new, key=lambda u: bearing[u])
            self._phase_rad = bearing[order[0]] if order else 0.0
            self._order = tuple(order)
            return
        n_old = len(self._order)
        first = self._order.index(kept[0])
        self._phase_rad += 2.0 * math.pi * first / n_old
        self._order = (*kept, *new)
