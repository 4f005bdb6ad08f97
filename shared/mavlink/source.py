"""The MAVLink navigation source: a link, the pure decoder, and a TIMESYNC pinger.

    async with MavlinkSource("udpin:0.0.0.0:14550", "uas1", datum, SystemClock()) as src:
        async for fix in src.fixes():
            ...

The same object is the agent's autopilot connection (`send()`, `state`, `wait_heartbeat()`),
so one socket and one reader serve both fusion and control when they share a process. The clock
is injected: it is the companion clock whose offset to GPS time the fixes report.
"""

from __future__ import annotations

import asyncio
import logging
from collections.abc import AsyncIterator, Callable, Iterable

from pymavlink.dialects.v20 import ardupilotmega as mav2

from shared.clock import Clock
from shared.geo import Datum
from shared.lifecycle import Component
from shared.mavlink.nav import HANDLED_MESSAGES, MavlinkNavDecoder, VehicleState
from shared.messages import NavFix
from shared.transport import Endpoint, UdpLink, open_link, parse_connection

log = logging.getLogger(__name__)


class MavlinkSource(Component):
    """Reads an autopilot; yields `NavFix` per GPS epoch (20 Hz with RTK); counts what it drops."""

    def __init__(
        self,
        connection: str | Endpoint,
        uas_id: str,
        datum: Datum,
        clock: Clock,
        *,
        target_system: int | None = None,
        timesync_period_s: float = 0.5,
        geoid_undulation_m: float = 0.0,
        reconnect_s: float = 1.0,
        queue: int = 256,
        keep_fixes: bool = True,
        messages: Iterable[str] = HANDLED_MESSAGES,
    ) -> None:
        super().__init__()
        self.endpoint = parse_connection(connection) if isinstance(connection, str) else connection
        if self.endpoint.protocol != "mavlink":
            raise ValueError(f"{self.endpoint}: not a MAVLink connection (use SbpSource)")
        self.clock = clock
        self.decoder = MavlinkNavDecoder(
            uas_id,
            datum,
            target_system=target_system,
            geoid_undulation_m=geoid_undulation_m,
            messages=messages,
        )
        """Decodes only `messages` (`NAV_MESSAGES` for fusion, `CONTROL_MESSAGES` for the
        agent; the default: everything it handles, for a process that does both)."""
        self.timesync_period_s = timesync_period_s
        self.reconnect_s = reconnect_s
        self._fixes: asyncio.Queue[NavFix] = asyncio.Queue(queue)
        self.keep_fixes = keep_fixes
        """False when nobody iterates `fixes()` (an agent-only process): nothing is queued."""
        self.on_fix: Callable[[NavFix], None] | None = None
        """Set, each fix is handed to it as it is decoded instead of being queued for
        `fixes()` (fusion: no queue and no task switch per fix). It must not block."""
        self._link = None
        self._heartbeat = asyncio.Event()
        self.link_counters: dict[str, int] = {"link_errors": 0, "fixes_dropped": 0}

    # --- lifecycle (`Component`: start/stop, async with) --------------------------------------

    @property
    def component_name(self) -> str:
        return f"mavlink {self.endpoint}"

    async def open(self) -> None:
        self._link = await open_link(self.endpoint)
        if isinstance(self._link, UdpLink):
            # datagrams are decoded in the socket's callback: no reader task, no queue
            self._link.set_receiver(self._on_datagram)

    def run(self, group: asyncio.TaskGroup) -> None:
        group.create_task(self._pinger(), name=f"mavlink-timesync {self.endpoint}")
        if not isinstance(self._link, UdpLink):
            group.create_task(self._reader(), name=f"mavlink-reader {self.endpoint}")

    async def close(self) -> None:
        if self._link is not None:
            self._link.close()
            self._link = None

    # --- API --------------------------------------------------------------------------------

    async def fixes(self) -> AsyncIterator[NavFix]:
        """Fixes as they arrive (starts the source if needed); one consumer per source."""
        await self.start()
        while True:
            yield await self._fixes.get()

    @property
    def state(self) -> VehicleState:
        return self.decoder.state

    @property
    def counters(self) -> dict[str, int]:
        """Decoder, link and queue counters in one flat dict (for Health)."""
        out = dict(self.decoder.counters)
        out.update(self.link_counters)
        if self._link is not None:
            out.update({f"link_{k}": v for k, v in self._link.counters.items()})
        return out

    @property
    def local_address(self) -> tuple | None:
        """The bound (host, port) of a UDP link (for udpin with port 0)."""
        return getattr(self._link, "local_address", None)

    def send(self, msg: mav2.MAVLink_message) -> None:
        """Encode and send one message to the autopilot (dropped, counted, when no link)."""
        if self._link is None:
            self.link_counters["link_errors"] += 1
            return
        self._link.send(self.decoder.encode(msg))

    def send_packed(self, kind: str, *values: float) -> None:
        """Send one message built by `FrameEncoder.pack` (no pymavlink object: the
        setpoint stream's path); dropped, counted, when no link."""
        if self._link is None:
            self.link_counters["link_errors"] += 1
            return
        self._link.send(self.decoder.pack(kind, *values))

    @property
    def mav(self) -> mav2.MAVLink:
        """The pymavlink codec, for its `*_encode` message constructors."""
        return self.decoder.mav

    async def wait_heartbeat(self, timeout_s: float) -> VehicleState:
        """Wait for the vehicle's first HEARTBEAT; raises TimeoutError naming the link."""
        await self.start()
        try:
            await asyncio.wait_for(self._heartbeat.wait(), timeout_s)
        except TimeoutError:
            raise TimeoutError(
                f"no autopilot HEARTBEAT on {self.endpoint} in {timeout_s} s"
            ) from None
        return self.state

    # --- tasks ------------------------------------------------------------------------------

    async def _reader(self) -> None:
        while True:
            try:
                assert self._link is not None
                data = await self._link.recv()
            except (ConnectionError, OSError) as exc:
                self.link_counters["link_errors"] += 1
                log.warning("mavlink link %s: %s; reconnecting", self.endpoint, exc)
                await asyncio.sleep(self.reconnect_s)
                await self._reopen()
                continue
            self._consume(data, packet=False)

    def _on_datagram(self, data: bytes) -> None:
        self._consume(data, packet=True)

    def _consume(self, data: bytes, packet: bool) -> None:
        """Decode bytes as they arrive; queue the fixes for `fixes()` (the oldest dropped,
        counted, when nobody keeps up)."""
        for fix in self.decoder.feed(data, self.clock.time_ns(), packet=packet):
            if self.on_fix is not None:
                self.on_fix(fix)
                continue
            if not self.keep_fixes:
                continue
            if self._fixes.full():
                self._fixes.get_nowait()
                self.link_counters["fixes_dropped"] += 1
            self._fixes.put_nowait(fix)
        if self.state.heartbeat_ns is not None and not self._heartbeat.is_set():
            self._heartbeat.set()

    async def _reopen(self) -> None:
        if self._link is not None:
            self._link.close()
        try:
            self._link = await open_link(self.endpoint)
        except OSError as exc:
            self.link_counters["link_errors"] += 1
            log.warning("mavlink link %s: reopen failed: %s", self.endpoint, exc)

    async def _pinger(self) -> None:
        while True:
            if self._link is not None:
                self._link.send(self.decoder.timesync_request(self.clock.time_ns()))
            await asyncio.sleep(self.timesync_period_s)
