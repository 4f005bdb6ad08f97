"""The refinement pass in the fast simulator: estimate, pick the least certain source, orbit it.

Why a module of the simulator: the estimate between legs is the same one `sim run` reports at
the end (`estimate_run`, every reported channel), made on the counts logged so far; the choice
and the orbit are the shared pure code the brain flies (`shared.swarm.refine`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from services.sim.localize import estimate_run
from services.sim.result import SimResult
from shared.radiation_field import Field
from shared.scenario import Scenario
from shared.swarm.refine import OrbitFlight, RefineCandidate, RefineTarget, choose_target

SPEED_FRACTION = 0.6
"""Tangential orbit speed as a fraction of a member's top speed: the slots move slower than the
members can, so they catch up with their slots on the way out and stay on them."""
MIN_LEG_S = 15.0


def candidates_of(
    scenario: Scenario, field_model: Field, partial: SimResult
) -> list[RefineCandidate]:
    """Every reported source of the estimate on `partial`'s counts, as refinement candidates."""
    entries = estimate_run(scenario, field_model, partial)["sources_estimated"]
    return [
        RefineCandidate(
            e["east_m"],
            e["north_m"],
            e["strength_cps_at_1m"],
            math.inf if e["ellipse_95"]["major_m"] is None else e["ellipse_95"]["major_m"],
            bool(e["open"]),
            e["channel"],
        )
        for e in entries
    ]


def leg_duration_s(
    target: RefineTarget, center_m: tuple[float, float], max_speed_mps: float
) -> float:
    """Transit to the orbit at top speed, then one revolution at the orbit speed."""
    transit_m = max(0.0, math.dist(center_m, (target.east_m, target.north_m)) - target.radius_m)
    revolution_s = 2.0 * math.pi * target.radius_m / (SPEED_FRACTION * max_speed_mps)
    return max(MIN_LEG_S, transit_m / max_speed_mps + revolution_s)


@dataclass
class SimRefinement:
    """Legs of the pass: each starts with a fresh estimate and a new target."""

    scenario: Scenario
    field_model: Field
    t_start_s: float
    flight: OrbitFlight | None = None
    leg_end_s: float = -math.inf
    legs: list[dict[str, Any]] = field(default_factory=list)
    visited: list[tuple[float, float]] = field(default_factory=list)
    settled: bool = False

    def due(self, t_s: float) -> bool:
        return not self.settled and t_s >= self.leg_end_s

    def new_leg(self, t_s: float, partial: SimResult, center_m: tuple[float, float]) -> None:
        """Re-estimate and choose the next target (None: every estimate settled — hover)."""
        mi = self.scenario.mission
        target = choose_target(
            candidates_of(self.scenario, self.field_model, partial),
            self.visited,
            orbit_cps=mi.refine_orbit_cps,
        )
        if target is None:
            self.flight, self.settled = None, True
            return
        speed = SPEED_FRACTION * self.scenario.swarm.max_speed_mps
        self.flight = OrbitFlight(target, speed)
        self.visited.append((target.east_m, target.north_m))
        self.leg_end_s = t_s + leg_duration_s(target, center_m, self.scenario.swarm.max_speed_mps)
        self.legs.append(
            {
                "t_s": t_s,
                "east_m": target.east_m,
                "north_m": target.north_m,
                "radius_m": target.radius_m,
                "channel": target.channel,
            }
        )

    def summary(self, t_end_s: float) -> dict[str, Any]:
        return {
            "t_start_s": self.t_start_s,
            "seconds": max(0.0, t_end_s - self.t_start_s),
            "legs": self.legs,
            "settled": self.settled,
        }
