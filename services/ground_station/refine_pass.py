"""The refinement pass in the ground station: the pure `Refiner` wired to what the station
records and to the console's mission desk.

Thin wiring: the station's observer hook feeds the refiner (first fused measurement, the
brain's survey progress, the formation's centre); once a second the refiner decides on the
station's latest `SourceEstimates` and the mission control's plan and revision, and a decision
becomes a mission-desk action by the automatic operator `auto-refiner` — the same path, signer
and record in `mission.mcap` as an operator's action from the console. A refused action is
logged and counted and changes nothing but the refiner's ranking of that target.
"""

from __future__ import annotations

import asyncio
import logging
import time
from collections.abc import Callable
from dataclasses import dataclass

from services.ground_station.console.control import ControlError
from services.ground_station.console.desk import MissionDesk
from services.ground_station.refiner import EndRefine, Refiner, StartLeg, candidates
from shared.messages import (
    FusedMeasurement,
    Message,
    Mission,
    SourceEstimates,
    SwarmCommand,
    SwarmState,
)
from shared.swarm.refine import RefineTarget, choose_target
from shared.swarm.refine_leg import AUTO_REFINER

log = logging.getLogger(__name__)

PERIOD_S = 1.0
"""How often the refiner decides: the live estimate changes at most once a second."""


@dataclass
class RefinePass:
    refiner: Refiner
    desk: MissionDesk
    sources: Callable[[], SourceEstimates | None]
    """The station's latest live estimate."""
    count: Callable[[str], None] = lambda name: None
    clock_ns: Callable[[], int] = time.time_ns

    def observe(self, _key: str, message: Message) -> None:
        """A station observer: what the refiner needs of the recorded streams."""
        if isinstance(message, FusedMeasurement):
            self.refiner.note_fused(self.clock_ns())
        elif isinstance(message, SwarmState):
            self.refiner.note_state(message)
        elif isinstance(message, SwarmCommand):
            self.refiner.note_centre(message.center_east_m, message.center_north_m)
        elif isinstance(message, Mission):
            self.refiner.note_revision(message)

    def choose(self) -> RefineTarget | None:
        """The least certain estimate now (an operator's refine leg without a target)."""
        refiner = self.refiner
        return choose_target(
            refiner.flyable(candidates(self.sources())), refiner.visited,
            orbit_cps=refiner.orbit_cps,
        )  # fmt: skip

    def tick(self) -> None:
        """One decision, applied through the desk."""
        control = self.desk.control
        was = self.refiner.phase
        decision = self.refiner.step(self.clock_ns(), control.plan, control.current, self.sources())
        if self.refiner.phase != was:
            fields = {"phase": self.refiner.phase, "why": self.refiner.ended}
            log.info("refinement", extra={"fields": fields})
        if isinstance(decision, StartLeg):
            t = decision.target
            body = {"east_m": t.east_m, "north_m": t.north_m, "radius_m": t.radius_m,
                    "channel": t.channel, "reason": decision.reason}  # fmt: skip
            try:
                self.desk.act("refine", AUTO_REFINER, body)
                self.count("refine_legs")
            except ControlError as error:
                self.count("refine_refused")
                log.warning("refine leg refused", extra={"fields": {**body, "why": str(error)}})
                self.refiner.refused_target(t)
        elif isinstance(decision, EndRefine):
            body = {"reason": decision.reason, "none_flown": decision.legs == 0}
            try:
                self.desk.act("refine_end", AUTO_REFINER, body)
            except ControlError as error:
                self.count("refine_refused")
                log.warning("refine end refused", extra={"fields": {"why": str(error)}})

    async def run(self) -> None:
        """Decide once a period until cancelled (the station's lifetime)."""
        while True:
            try:
                self.tick()
            except Exception:  # the recorder must go on whatever the pass does
                self.count("refine_errors")
                log.exception("refinement step failed")
            await asyncio.sleep(PERIOD_S)
