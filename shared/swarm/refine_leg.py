"""How fast a refinement orbit turns and how long one leg of it lasts.

Why a module of its own: the brain flies the orbit (`OrbitFlight` at `orbit_speed_mps`) and the
ground station decides when a leg is over and the next target is due (`leg_duration_s`); both
must agree on the speed, and services share code only through `shared`. Pure: numbers in,
numbers out.
"""

from __future__ import annotations

import math

ORBIT_SPEED_FRACTION = 0.6
"""Tangential speed as a fraction of the mission's `max_speed_mps`: the agents refuse a command
whose slot speed exceeds the maximum, and the vehicles need headroom to catch up with a slot
(the fast simulator's refinement flies the same fraction)."""
MAX_ORBIT_RATE_RADPS = 1.0
"""Turn rate ceiling on a small orbit (a 1 m orbit at 1 m/s would turn a radian a second)."""
MIN_LEG_S = 15.0
"""A leg lasts at least this long: enough counts for the live estimate to move (≥ 15 runs)."""
AUTO_REFINER = "auto-refiner"
"""`issued_by` of the revisions the ground's automatic refiner puts (the demo waits for its
closing one)."""


def orbit_speed_mps(max_speed_mps: float, radius_m: float) -> float:
    """The tangential speed of an orbit of `radius_m` for a mission's maximum speed."""
    if not (max_speed_mps > 0 and radius_m > 0):
        raise ValueError("an orbit needs a positive maximum speed and radius")
    return min(ORBIT_SPEED_FRACTION * max_speed_mps, MAX_ORBIT_RATE_RADPS * radius_m)


def leg_duration_s(
    max_speed_mps: float, radius_m: float, approach_m: float = 0.0, min_leg_s: float = MIN_LEG_S
) -> float:
    """The flight onto the orbit plus one revolution, at least `min_leg_s`.

    `approach_m` is how far the swarm is from the orbit when the leg begins, flown at the
    mission's top speed (the agents chase their slots, which start on the circle)."""
    speed = orbit_speed_mps(max_speed_mps, radius_m)
    revolution_s = 2.0 * math.pi * radius_m / speed
    return max(min_leg_s, max(0.0, approach_m) / max_speed_mps + revolution_s)
