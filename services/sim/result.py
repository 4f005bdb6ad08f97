"""What a fast-sim run returns: the true track plus the controller's log and the counts.

Its own module so that what reads a run (the estimator's wiring, the refinement between legs)
and what makes one (the runner) need not import each other.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from services.sim.measurements import MeasurementLog
from shared.swarm.types import SwarmDecision
from shared.tracks import Track


@dataclass
class SimResult(Track):
    """True trajectories (NaN after a member is lost) and the controller's log."""

    decisions: list[SwarmDecision] = field(default_factory=list)
    wall_s: float = 0.0
    log: MeasurementLog | None = None  # per-step counts (Poisson sensor model only)
    survey: dict[str, float | int | bool | None] | None = None  # survey progress
    refine: dict[str, Any] | None = None  # the refinement pass: start, legs (docs/localization.md)
