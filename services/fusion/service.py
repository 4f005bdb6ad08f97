"""The fusion service: navigation fixes and count batches in, geotagged measurements out.

`radswarm fusion --uas U [--fleet F] --nav URL [--router E] [--store PATH] [--datum LAT,LON,ALT]
[--max-gap-s S]` (flags: `services/commands/fusion.py`, settings: `FusionServiceConfig`), one
per drone:

- reads the navigation source named by `--nav` (MAVLink `udpin:`/`udpout:`/`tcp:`/serial, or
  SBP `sbp+tcp:`…, see docs/navigation.md) and publishes every fix on `rs/{f}/uas/{u}/nav/fix`
  (`NavFix`, at the source's rate: 20 Hz with RTK), plain pub/sub;
- subscribes to the count batches of all this UAS's sensors (`rs/{f}/uas/{u}/sensor/*/counts`),
  geotags each at its window mid-time with `FusionEngine`, **appends it to the sqlite store,
  then** publishes it on `rs/{f}/uas/{u}/fused` with an advanced publisher (cache, recovery):
  nothing is ever published that is not persisted. `seq` is the engine's, started at the
  store's last seq + 1, so it continues across restarts (a crash, a kill -9);
- serves the store on the same key as a history queryable: `?seq_lo=N;seq_hi=M` (half-open),
  `?last`; at most 1000 replies per query (see `services/fusion/history.py`); bad parameters
  get `reply_err` with the reason;
- flushes every 100 ms while a batch waits for a later fix, so it comes out flagged stale
  after `max_wait_ns` (0.5 s) instead of waiting forever.

Time: sensor services stamp `CountBatch.t_ns` with the companion computer's `time.time_ns()`,
so the engine runs with `batch_clock="companion"`: each batch time is moved into the fleet
timebase (GPS) by the clock offset the navigation source measures (TIMESYNC for MAVLink), and
that offset's uncertainty is charged to `pos_unc_m`. The navigation source reads the same
`SystemClock`, so both sides of the offset are the same clock.

The datum (fleet ENU origin) is the mission's, from the ground station (`MissionWatch`), unless
`--datum` is given; it is fixed for the life of the process (the store's measurements are in it).
A mission with another datum is reported in health ("restart to apply") and counted.

Health: degraded when no fix for > 1 s, when the fix is not RTK-fixed ("RTK lost"), or after a
store error in the last 10 s; the source's, engine's and store's counters are copied into the
service counters (`nav:crc_errors`, `engine:stale`, `store:appended`, …).
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import os
import sqlite3
import sys
import time
from collections.abc import Iterable
from pathlib import Path

import zenoh

from services.fusion.align import FusionConfig, FusionEngine
from services.fusion.config import FusionServiceConfig
from services.fusion.history import MAX_REPLIES, HistoryParamError, capped_range, parse_history
from services.fusion.sources import open_source
from services.fusion.store import FusedStore, StoreError
from shared import keys
from shared.clock import SystemClock
from shared.geo import Datum
from shared.log import setup_logging
from shared.mesh.codec import encode
from shared.mesh.runtime import ServiceIdentity, ServiceRuntime, run_event_loop, serve
from shared.messages import CountBatch, FusedMeasurement, HealthStatus, NavFix
from shared.mission import MissionWatch
from shared.pki import PkiError
from shared.signing import TrustStore, from_environment

log = logging.getLogger(__name__)

FLUSH_PERIOD_S = 0.1
COUNTER_SYNC_S = 0.5
NO_FIX_DEGRADED_S = 1.0
STORE_ERROR_HOLD_S = 10.0


def default_store_path(uas: str, environ: dict[str, str] | None = None) -> Path:
    """`$STATE_DIRECTORY/fused-{uas}.sqlite` under systemd (`StateDirectory=`), else `./`."""
    env = os.environ if environ is None else environ
    state = env.get("STATE_DIRECTORY", "")
    base = Path(state.split(":")[0]) if state else Path(".")
    return base / f"fused-{uas}.sqlite"


def run(config: FusionServiceConfig) -> int:
    """Run the service until SIGTERM/SIGINT; 0 on a clean stop, 2 when the store is unusable."""
    path = Path(config.store) if config.store is not None else default_store_path(config.uas)
    try:
        store = FusedStore(path, max_rows=MAX_REPLIES)
    except (StoreError, OSError) as error:
        print(f"radswarm fusion: {error}", file=sys.stderr)
        return 2
    setup_logging("fusion", config.uas, config.log_level)
    try:
        try:
            security = from_environment(os.environ, uas=config.uas)
        except PkiError as error:
            print(f"radswarm fusion: {error}", file=sys.stderr)
            return 2
        service = FusionService(config, store)
        service.trust = security[1] if security is not None else None
        identity = ServiceIdentity("fusion", config.fleet, config.uas)
        return run_event_loop(serve(identity, service.run, router=config.router))
    finally:
        store.close()


class FusionService:
    """The wiring: source → `nav/fix`; counts → engine → store → `fused`; store → queries."""

    def __init__(self, config: FusionServiceConfig, store: FusedStore) -> None:
        self.config = config
        self.store = store
        self.fleet: str = config.fleet
        self.uas: str = config.uas
        self.key = keys.fused(self.fleet, self.uas)
        self.engine: FusionEngine | None = None
        self.last_fix: NavFix | None = None
        self.last_fix_mono: float | None = None
        self.started_mono = time.monotonic()
        self.store_errors = 0
        self.last_store_error_mono: float | None = None
        self.datum_mismatch = ""
        self.trust: TrustStore | None = None
        """Verifies the mission (the secure profile); None on the insecure mesh."""

    async def run(self, rt: ServiceRuntime) -> None:
        """The service's main coroutine (see the module docstring)."""
        rt.add_health_check(self.health)
        watch = None
        if self.config.datum is not None:
            datum = Datum(*self.config.datum)
        else:
            watch = MissionWatch(rt, self.fleet, self.trust)
            mission = await watch.current()
            datum = Datum(mission.datum_lat_deg, mission.datum_lon_deg, mission.datum_alt_m)
        next_seq = 0 if self.store.last_seq is None else self.store.last_seq + 1
        engine = FusionEngine(
            FusionConfig(
                uas_id=self.uas,
                max_gap_ns=round(self.config.max_gap_s * 1e9),
                batch_clock="companion",
            ),
            datum,
            next_seq=next_seq,
        )
        self.engine = engine
        fix_pub = rt.publisher(keys.nav_fix(self.fleet, self.uas), NavFix)
        # seq comes from the engine (what is stored); first_seq keeps the publisher's own
        # numbering on the same track for anyone reading it
        self.fused_pub = rt.publisher(self.key, FusedMeasurement, advanced=True, first_seq=next_seq)
        rt.queryable(self.key, self.answer_history)
        batches = rt.subscribe(keys.sensor_counts(self.fleet, self.uas, keys.ANY), CountBatch)
        clock = SystemClock()
        source = open_source(self.config.nav, self.uas, datum, clock, nav_only=True)
        self.started_mono = time.monotonic()
        log.info(
            "fusion running",
            extra={"fields": {"datum": str(datum), "store": str(self.store.path), "seq": next_seq}},
        )

        def on_fix(fix: NavFix) -> None:
            # called as each fix is decoded (in the socket's callback for UDP): no queue
            self.last_fix, self.last_fix_mono = fix, time.monotonic()
            fix_pub.put(fix)
            self.emit(rt, engine.on_fix(fix))

        source.on_fix = on_fix

        batch_pending = asyncio.Event()

        async def counts() -> None:
            async for received in batches:
                m = engine.on_batch(received.message)
                if m is not None:
                    self.emit(rt, (m,))
                elif engine.pending:
                    batch_pending.set()

        async def housekeeping() -> None:
            # Flush every 100 ms only while a batch waits for a later fix (a fix resolves it
            # within 50 ms at 20 Hz; the flush is for fixes that stop); otherwise wake for
            # the counters, or at once when a batch starts waiting: the same stale bound
            # with 2 wake-ups a second instead of 10.
            next_sync = 0.0
            while True:
                if engine.pending:
                    await asyncio.sleep(FLUSH_PERIOD_S)
                else:
                    with contextlib.suppress(TimeoutError):
                        async with asyncio.timeout(max(0.0, next_sync - time.monotonic())):
                            await batch_pending.wait()
                    if engine.pending:  # woken by a batch: flush it from now on
                        batch_pending.clear()
                        continue
                batch_pending.clear()
                self.emit(rt, engine.flush(clock.time_ns()))
                now = time.monotonic()
                if now >= next_sync:
                    self.sync_counters(rt, source.counters)
                    next_sync = now + COUNTER_SYNC_S

        try:
            await source.start()
            async with asyncio.TaskGroup() as group:
                group.create_task(counts())
                group.create_task(housekeeping())
                if watch is not None:
                    group.create_task(watch.follow())
                    group.create_task(self.watch_datum(rt, watch, datum))
        finally:
            await source.stop()

    async def watch_datum(self, rt: ServiceRuntime, watch: MissionWatch, datum: Datum) -> None:
        """The datum is fixed for the process: a mission with another one is reported."""
        running = (datum.lat_deg, datum.lon_deg, datum.alt_m)
        while True:
            m = await watch.changed()
            new = (m.datum_lat_deg, m.datum_lon_deg, m.datum_alt_m)
            if new == running:
                self.datum_mismatch = ""
                continue
            rt.count("mission_datum_changed")
            self.datum_mismatch = (
                f"mission {m.mission_id} has datum {new}, running on {running}: restart to apply"
            )
            log.warning(self.datum_mismatch)

    # --- output --------------------------------------------------------------------------------

    def emit(self, rt: ServiceRuntime, measurements: Iterable[FusedMeasurement]) -> None:
        """Persist, then publish, each measurement; one that cannot be stored is not sent."""
        for m in measurements:
            try:
                self.store.append(m)
            except (StoreError, sqlite3.Error) as error:
                self.store_errors += 1
                self.last_store_error_mono = time.monotonic()
                rt.count("store_errors")
                log.error(
                    "store append failed: measurement not published",
                    extra={"fields": {"seq": m.seq, "reason": str(error)}},
                )
                continue
            self.fused_pub.put(m)

    async def answer_history(self, query: zenoh.Query) -> None:
        """Serve `?seq_lo=N;seq_hi=M` and `?last` from the store (the stored measurements)."""
        try:
            request = parse_history(dict(query.parameters))
        except HistoryParamError as error:
            query.reply_err(f"fused history: {error}".encode())
            return
        span = capped_range(request, self.store.last_seq)
        if span is None:
            return
        for m in self.store.range(*span):
            query.reply(self.key, encode(m))

    # --- health -----------------------------------------------------------------------------

    def health(self) -> tuple[HealthStatus, str]:
        """Degraded without a fix for > 1 s, without RTK fixed, after store errors."""
        if self.engine is None:
            return "ok", "waiting for the mission (datum)"
        now = time.monotonic()
        problems: list[str] = []
        since = self.last_fix_mono if self.last_fix_mono is not None else self.started_mono
        if now - since > NO_FIX_DEGRADED_S:
            what = "no nav fix yet" if self.last_fix is None else "no nav fix"
            problems.append(f"{what} for {now - since:.1f} s")
        elif self.last_fix is not None and self.last_fix.fix != "rtk_fixed":
            problems.append(f"RTK lost: fix {self.last_fix.fix}")
        if (
            self.last_store_error_mono is not None
            and now - self.last_store_error_mono < STORE_ERROR_HOLD_S
        ):
            problems.append(f"store errors: {self.store_errors}")
        if self.datum_mismatch:
            problems.append(self.datum_mismatch)
        return ("degraded", "; ".join(problems)) if problems else ("ok", "")

    def sync_counters(self, rt: ServiceRuntime, source_counters: dict[str, int]) -> None:
        """Copy the source's, engine's and store's counters into the runtime (as deltas)."""
        assert self.engine is not None
        groups = (
            ("nav", source_counters),
            ("engine", self.engine.counters),
            ("store", self.store.counters),
        )
        for prefix, counters in groups:
            rt.mirror_counters(prefix, counters)
