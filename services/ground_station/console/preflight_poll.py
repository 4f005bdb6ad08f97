"""The preflight source of the console: asks every drone's `uas/{u}/preflight`, keeps answers.

Thin wiring: every `POLL_S` one wildcard query `rs/{f}/uas/*/preflight` reaches every agent
that is up; each answer is kept with its arrival time, and `verdicts` turns them into the
board's verdicts (`verdict_of`: an answer older than `MAX_AGE_S`, or none, is `unknown`, which
blocks a start like a no-go).
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import Callable, Sequence

from services.ground_station.console.preflight import DroneVerdict, verdict_of
from shared import keys
from shared.mesh.runtime import ServiceRuntime
from shared.messages import Preflight

POLL_S = 2.0
MAX_AGE_S = 6.0
QUERY_TIMEOUT_S = 1.5


class MeshPreflight:
    """`PreflightSource` over the mesh; `run()` polls until cancelled."""

    def __init__(
        self, runtime: ServiceRuntime, fleet: str, clock_ns: Callable[[], int] = time.time_ns
    ) -> None:
        self.runtime = runtime
        self.fleet = fleet
        self.clock_ns = clock_ns
        self.answers: dict[str, tuple[Preflight, int]] = {}

    async def poll_once(self) -> int:
        """One query of every drone; returns the number of answers."""
        selector = keys.preflight(self.fleet, keys.ANY)
        replies = await self.runtime.get(selector, Preflight, timeout_s=QUERY_TIMEOUT_S)
        now = self.clock_ns()
        for reply in replies:
            uas = keys.parse_key(reply.key).uas
            if reply.message.uas_id != uas:
                self.runtime.count("preflight_wrong_uas")
                continue
            self.answers[uas] = (reply.message, now)
        return len(replies)

    async def run(self) -> None:
        while True:
            await self.poll_once()
            await asyncio.sleep(POLL_S)

    def verdicts(self, uas_ids: Sequence[str], now_ns: int) -> dict[str, DroneVerdict]:
        max_age_ns = round(MAX_AGE_S * 1e9)
        return {u: verdict_of(u, self.answers.get(u), now_ns, max_age_ns) for u in uas_ids}
