"""Navigation sources by connection string: MAVLink autopilots and Swift SBP receivers.

`open_source("udpin:0.0.0.0:14550", ...)` gives a `MavlinkSource`, `open_source("sbp+tcp:
192.168.0.222:55555", ...)` an `SbpSource`; both have `async fixes()` (or an `on_fix` callback
instead), `counters`, `start()`, `stop()` and are async context managers (`shared.lifecycle.
Component`). Syntax: `shared/transport.py`.
"""

from __future__ import annotations

import asyncio
import logging
from collections.abc import AsyncIterator, Callable

from shared.clock import Clock
from shared.geo import Datum
from shared.lifecycle import Component
from shared.mavlink.nav import NAV_MESSAGES
from shared.mavlink.source import MavlinkSource
from shared.messages import NavFix
from shared.transport import Endpoint, open_link, parse_connection

log = logging.getLogger(__name__)


class SbpSource(Component):
    """Reads a Swift receiver; yields `NavFix` per MSG_POS_LLH (no battery, no vehicle mode)."""

    def __init__(
        self,
        connection: str | Endpoint,
        uas_id: str,
        datum: Datum,
        clock: Clock,
        *,
        reconnect_s: float = 1.0,
        queue: int = 256,
    ) -> None:
        super().__init__()
        self.endpoint = parse_connection(connection) if isinstance(connection, str) else connection
        if self.endpoint.protocol != "sbp":
            raise ValueError(f"{self.endpoint}: not an SBP connection (prefix sbp+)")
        self.clock = clock
        # Imported here: Swift's `sbp` package is ~14 MB resident, and a drone flying with a
        # MAVLink autopilot never needs it (the onboard budget is 80 MB per service).
        from services.fusion.sbp_nav import SbpNavDecoder

        self.decoder = SbpNavDecoder(uas_id, datum)
        self.reconnect_s = reconnect_s
        self._fixes: asyncio.Queue[NavFix] = asyncio.Queue(queue)
        self.on_fix: Callable[[NavFix], None] | None = None
        """Set, each fix is handed to it instead of being queued for `fixes()`."""
        self._link = None
        self.link_counters = {"link_errors": 0, "fixes_dropped": 0}

    @property
    def component_name(self) -> str:
        return f"sbp {self.endpoint}"

    async def open(self) -> None:
        self._link = await open_link(self.endpoint)

    def run(self, group: asyncio.TaskGroup) -> None:
        group.create_task(self._reader(), name=f"sbp-reader {self.endpoint}")

    async def close(self) -> None:
        if self._link is not None:
            self._link.close()
            self._link = None

    @property
    def counters(self) -> dict[str, int]:
        out = {**self.decoder.all_counters, **self.link_counters}
        if self._link is not None:
            out.update({f"link_{k}": v for k, v in self._link.counters.items()})
        return out

    async def fixes(self) -> AsyncIterator[NavFix]:
        await self.start()
        while True:
            yield await self._fixes.get()

    async def _reader(self) -> None:
        while True:
            try:
                assert self._link is not None
                data = await self._link.recv()
            except (ConnectionError, OSError) as exc:
                self.link_counters["link_errors"] += 1
                log.warning("sbp link %s: %s; reconnecting", self.endpoint, exc)
                await asyncio.sleep(self.reconnect_s)
                try:
                    self._link = await open_link(self.endpoint)
                except OSError as exc2:
                    self.link_counters["link_errors"] += 1
                    log.warning("sbp link %s: reopen failed: %s", self.endpoint, exc2)
                continue
            for fix in self.decoder.feed(data, self.clock.time_ns()):
                if self.on_fix is not None:
                    self.on_fix(fix)
                    continue
                if self._fixes.full():
                    self._fixes.get_nowait()
                    self.link_counters["fixes_dropped"] += 1
                self._fixes.put_nowait(fix)


def open_source(
    connection: str,
    uas_id: str,
    datum: Datum,
    clock: Clock,
    *,
    nav_only: bool = False,
    **kwargs: object,
) -> MavlinkSource | SbpSource:
    """The source a connection string names (not yet started).

    `nav_only`: a MAVLink source decodes only what a `NavFix` needs (`NAV_MESSAGES`), for a
    process that does not also command the autopilot (fusion)."""
    ep = parse_connection(connection)
    if ep.protocol == "sbp":
        return SbpSource(ep, uas_id, datum, clock, **kwargs)  # type: ignore[arg-type]
    if nav_only:
        kwargs["messages"] = NAV_MESSAGES
    return MavlinkSource(ep, uas_id, datum, clock, **kwargs)  # type: ignore[arg-type]
