"""The service runtime every radswarm service runs in.

One asyncio process per service, one Zenoh session per process. `run_service` owns the whole
lifecycle, so that every service shuts down the same, tested way:

- the session is opened with retries (a client's `open()` fails at once while its router is
  down; retrying here keeps SIGTERM working during the wait, which a blocking open would not);
- the service's main coroutine, the health loop and a signal watcher run in one `TaskGroup`:
  every task has an owner, a failure cancels its siblings, SIGTERM/SIGINT is one path out;
- on the way out, tokens, queryables, subscribers and publishers are undeclared, then the
  session is closed, always (a session with callbacks hangs the process at exit otherwise);
- a `Health` message is published every period (rates, counters, drops, decode errors and the
  event loop's lag), and systemd is told READY=1 after the first cycle that is ok or
  degraded and WATCHDOG=1 on every cycle that is not failed (the service's own checks).
"""

from __future__ import annotations

import asyncio
import logging
import signal
import time
from collections import Counter
from collections.abc import Awaitable, Callable, Coroutine, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, TypeVar

import uvloop
import zenoh

from shared import keys
from shared.lifecycle import running
from shared.mesh.bridge import (
    DEFAULT_QUEUE,
    LivelinessWatch,
    Received,
    Subscription,
    TypedPublisher,
)
from shared.mesh.codec import Codec, DecodeError
from shared.mesh.profiles import DEFAULT_ROUTER
from shared.mesh.secure import service_config_factory
from shared.mesh.systemd import Notifier
from shared.messages import Health, HealthStatus, Message
from shared.pki import PkiError

T = TypeVar("T", bound=Message)
R = TypeVar("R")

log = logging.getLogger(__name__)

OPEN_RETRY_S = 0.2
LAG_PROBE_S = 0.05

HealthCheck = Callable[[], tuple[HealthStatus, str]]
"""Returns the service's own view of itself: ("ok" | "degraded" | "failed", detail)."""

QueryHandler = Callable[[zenoh.Query], Awaitable[None]]
"""Answers one query on the event loop (reply, then return; the runtime finalizes it)."""


class ShutdownRequested(Exception):
    """Raised inside the task group when SIGTERM/SIGINT arrives."""


@dataclass(frozen=True, slots=True)
class ServiceIdentity:
    """Who a service is on the mesh: its name, fleet and UAS (empty for ground services)."""

    name: str
    fleet: str
    uas: str = ""

    def __post_init__(self) -> None:
        keys.validate_id(self.fleet, "fleet id")
        keys.validate_id(self.name, "service name")
        if self.uas:
            keys.validate_id(self.uas, "UAS id")

    @property
    def token_key(self) -> str:
        if self.uas:
            return keys.service_token(self.fleet, self.uas, self.name)
        return keys.ground_service_token(self.fleet, self.name)

    @property
    def health_key(self) -> str:
        if self.uas:
            return keys.health(self.fleet, self.uas)
        return keys.ground_health(self.fleet)


@dataclass
class _LagMeter:
    """Measures how late the event loop wakes up: the best single number for 'keeping up'."""

    worst_s: float = 0.0

    async def run(self) -> None:
        while True:
            start = time.perf_counter()
            await asyncio.sleep(LAG_PROBE_S)
            self.worst_s = max(self.worst_s, time.perf_counter() - start - LAG_PROBE_S)

    def take(self) -> float:
        worst, self.worst_s = self.worst_s, 0.0
        return worst


@dataclass
class ServiceRuntime:
    """A service's handle on the mesh: typed publishers and subscriptions, queryables, tokens,
    counters and health checks. Everything declared through it is undeclared at close."""

    identity: ServiceIdentity
    session: zenoh.Session
    loop: asyncio.AbstractEventLoop
    health_period_s: float = 1.0
    notifier: Notifier = field(default_factory=Notifier)
    counters: Counter[str] = field(default_factory=Counter)
    _started: float = field(default_factory=time.monotonic)
    _publishers: list[TypedPublisher] = field(default_factory=list)
    _subscriptions: list[Subscription | LivelinessWatch] = field(default_factory=list)
    _queryables: list[zenoh.Queryable] = field(default_factory=list)
    _tokens: dict[str, zenoh.LivelinessToken] = field(default_factory=dict)
    _checks: list[HealthCheck] = field(default_factory=list)
    _query_tasks: set[asyncio.Task[None]] = field(default_factory=set)
    _lag: _LagMeter = field(default_factory=_LagMeter)
    _ready_sent: bool = False
    _last_counts: dict[str, int] = field(default_factory=dict)
    _mirrored: dict[str, int] = field(default_factory=dict)
    _last_health_t: float = field(default_factory=time.monotonic)

    # --- declarations ------------------------------------------------------------------------

    def publisher(
        self, key: str, message_type: type[T], *, advanced: bool = False, first_seq: int = 0
    ) -> TypedPublisher[T]:
        """A typed publisher; `advanced=True` caches samples for recovery after a link drop."""
        publisher = TypedPublisher(
            self.session, key, message_type, advanced=advanced, first_seq=first_seq
        )
        self._publishers.append(publisher)
        return publisher

    def subscribe(
        self,
        key_expr: str,
        message_type: type[T],
        *,
        maxsize: int = DEFAULT_QUEUE,
        advanced: bool = False,
    ) -> Subscription[T]:
        """A typed subscription (async iterator); bad payloads are counted, never raised."""
        subscription = Subscription(
            self.session, key_expr, message_type, self.loop, maxsize=maxsize, advanced=advanced
        )
        self._subscriptions.append(subscription)
        return subscription

    def watch_liveliness(self, key_expr: str) -> LivelinessWatch:
        """Liveliness changes under `key_expr`, starting with the tokens alive now."""
        watch = LivelinessWatch(self.session, key_expr, self.loop)
        self._subscriptions.append(watch)
        return watch

    def declare_token(self, key: str) -> None:
        """Hold a liveliness token (its reference is kept here: a dropped token is undeclared)."""
        if key in self._tokens:
            return
        self._tokens[key] = self.session.liveliness().declare_token(key)

    def undeclare_token(self, key: str) -> None:
        """Withdraw a token now (e.g. a sensor was unplugged); unknown keys are ignored."""
        token = self._tokens.pop(key, None)
        if token is not None:
            token.undeclare()

    def queryable(self, key_expr: str, handler: QueryHandler) -> zenoh.Queryable:
        """Serve queries on `key_expr` with an async handler running on the event loop."""

        def on_query(query: zenoh.Query) -> None:
            try:
                self.loop.call_soon_threadsafe(self._start_query, handler, query)
            except RuntimeError:
                query.drop()

        queryable = self.session.declare_queryable(key_expr, on_query)
        self._queryables.append(queryable)
        return queryable

    def _start_query(self, handler: QueryHandler, query: zenoh.Query) -> None:
        task = self.loop.create_task(self._answer(handler, query))
        self._query_tasks.add(task)
        task.add_done_callback(self._query_tasks.discard)

    async def _answer(self, handler: QueryHandler, query: zenoh.Query) -> None:
        try:
            await handler(query)
            self.counters["queries_answered"] += 1
        except Exception as error:  # a bad query must not end the service: answer with an error
            self.counters["query_errors"] += 1
            log.warning(
                "query failed",
                extra={"fields": {"selector": str(query.selector), "reason": repr(error)}},
            )
            query.reply_err(repr(error).encode())
        finally:
            query.drop()

    async def get(
        self, selector: str, message_type: type[T], *, timeout_s: float = 2.0
    ) -> list[Received[T]]:
        """Query `selector` and decode the replies; bad replies are counted, not raised.

        Every reply is kept (consolidation NONE): a history queryable answers many samples on
        one key, and Zenoh's default consolidation would keep only the newest of them. The
        blocking reply iteration runs in a worker thread so the event loop keeps going.
        """
        codec = Codec(message_type)

        def collect() -> list[Received[T]]:
            results: list[Received[T]] = []
            replies = self.session.get(
                selector, timeout=timeout_s, consolidation=zenoh.ConsolidationMode.NONE
            )
            for reply in replies:
                if reply.ok is None:
                    self.counters["query_error_replies"] += 1
                    continue
                payload = reply.ok.payload.to_bytes()
                try:
                    message = codec.decode(payload)
                except DecodeError as error:
                    self.counters["decode_errors_replies"] += 1
                    log.warning(
                        "undecodable reply",
                        extra={"fields": {"key": str(reply.ok.key_expr), "reason": str(error)}},
                    )
                    continue
                results.append(Received(str(reply.ok.key_expr), message, payload))
            return results

        return await asyncio.to_thread(collect)

    def add_health_check(self, check: HealthCheck) -> None:
        """Add a check the health loop runs each period; the worst status wins."""
        self._checks.append(check)

    def mirror_counters(self, prefix: str, counters: Mapping[str, int]) -> None:
        """Copy a component's own monotonic counters into health as `prefix:name`.

        Components (a navigation source, a store, a planner) keep plain dicts; the service
        mirrors them periodically, adding only what grew since the last call.
        """
        for name, value in counters.items():
            key = f"{prefix}:{name}"
            delta = value - self._mirrored.get(key, 0)
            if delta > 0:
                self.counters[key] += delta
            self._mirrored[key] = value

    def count(self, name: str, n: int = 1) -> None:
        """Add to a monotonic counter reported in health (and turned into a rate)."""
        self.counters[name] += n

    # --- health ------------------------------------------------------------------------------

    def _status(self) -> tuple[HealthStatus, str]:
        order = {"ok": 0, "starting": 1, "degraded": 2, "failed": 3}
        status: HealthStatus = "ok"
        details: list[str] = []
        for check in self._checks:
            try:
                result, detail = check()
            except Exception as error:  # a broken check is itself a failure, reported as such
                result, detail = "failed", f"health check raised {error!r}"
            if detail:
                details.append(detail)
            if order[result] > order[status]:
                status = result
        return status, "; ".join(details)

    def _snapshot_counters(self) -> dict[str, int]:
        counters = dict(self.counters)
        for sub in self._subscriptions:
            if isinstance(sub, Subscription):
                counters[f"in:{sub.key_expr}"] = sub.received
                if sub.dropped:
                    counters[f"dropped:{sub.key_expr}"] = sub.dropped
                if sub.decode_errors:
                    counters[f"decode_errors:{sub.key_expr}"] = sub.decode_errors
        for pub in self._publishers:
            counters[f"out:{pub.key}"] = pub.sent
        counters["decode_errors"] = sum(
            s.decode_errors for s in self._subscriptions if isinstance(s, Subscription)
        )
        counters["dropped"] = sum(
            s.dropped for s in self._subscriptions if isinstance(s, Subscription)
        )
        return {name[:64]: value for name, value in counters.items()}

    def health_message(self, seq: int) -> Health:
        """The health message for this period (also resets the rate and lag windows)."""
        now = time.monotonic()
        elapsed = max(now - self._last_health_t, 1e-9)
        counters = self._snapshot_counters()
        rates = {
            name: (value - self._last_counts.get(name, 0)) / elapsed
            for name, value in counters.items()
            if value >= self._last_counts.get(name, 0)
        }
        self._last_counts, self._last_health_t = counters, now
        status, detail = self._status()
        return Health(
            t_ns=time.time_ns(),
            seq=seq,
            service=self.identity.name,
            uas_id=self.identity.uas,
            status=status,
            detail=detail[:1024],
            uptime_s=now - self._started,
            loop_lag_ms=self._lag.take() * 1e3,
            rates_hz=rates,
            counters=counters,
        )

    async def health_loop(self) -> None:
        """Publish health each period; tell systemd READY and feed the watchdog.

        READY=1 after the first cycle that is `ok` or `degraded` (up and doing its job, perhaps
        short of an input); WATCHDOG=1 on every cycle that is not `failed`. A degraded service
        (fusion without a fix, an agent without its autopilot) is not restarted: a restart
        cannot bring the missing input back, and it would lose the service's state.
        """
        publisher = self.publisher(self.identity.health_key, Health)
        period = self.health_period_s
        if self.notifier.watchdog_interval_s:
            period = min(period, self.notifier.watchdog_interval_s / 3)
        async with running(self._lag.run()):
            while True:
                message = self.health_message(publisher.next_seq())
                publisher.put(message)
                if message.status in ("ok", "degraded"):
                    if not self._ready_sent:
                        self.notifier.ready(f"{self.identity.name} {message.status}")
                        self._ready_sent = True
                    self.notifier.watchdog()
                if message.status in ("degraded", "failed"):
                    log.warning(
                        "unhealthy",
                        extra={"fields": {"status": message.status, "detail": message.detail}},
                    )
                await asyncio.sleep(period)

    # --- shutdown ----------------------------------------------------------------------------

    def close(self) -> None:
        """Undeclare everything, then close the session. Safe to call more than once."""
        for task in list(self._query_tasks):
            task.cancel()
        for key in list(self._tokens):
            self.undeclare_token(key)
        for queryable in self._queryables:
            queryable.undeclare()
        for sub in self._subscriptions:
            sub.undeclare()
        for pub in self._publishers:
            pub.undeclare()
        self._queryables.clear()
        self._subscriptions.clear()
        self._publishers.clear()
        self.session.close()
        self.notifier.close()


async def open_session(
    config_factory: Callable[[], zenoh.Config], stop: asyncio.Event
) -> zenoh.Session | None:
    """Open a session, retrying while the router is unreachable, until `stop` is set.

    Each attempt fails fast (no `connect/timeout_ms: -1`), so a SIGTERM during the wait ends
    the service promptly instead of leaving a thread blocked in `open()`.
    """
    attempts = 0
    while not stop.is_set():
        try:
            return await asyncio.to_thread(zenoh.open, config_factory())
        except zenoh.ZError as error:
            attempts += 1
            if attempts in (1, 10) or attempts % 50 == 0:
                log.warning(
                    "router not reachable, retrying",
                    extra={"fields": {"attempts": attempts, "reason": str(error)}},
                )
            try:
                await asyncio.wait_for(stop.wait(), OPEN_RETRY_S)
            except TimeoutError:
                continue
    return None


ServiceMain = Callable[[ServiceRuntime], Awaitable[None]]


async def serve(
    identity: ServiceIdentity,
    main: ServiceMain,
    *,
    router: str | Sequence[str] = DEFAULT_ROUTER,
    config_factory: Callable[[], zenoh.Config] | None = None,
    health_period_s: float = 1.0,
) -> int:
    """Run a service to completion inside the current event loop; returns an exit code.

    The service's `main(runtime)` runs with the health loop in one TaskGroup; SIGTERM or SIGINT
    cancels them. The session is always closed before returning.
    """
    try:
        factory = config_factory or service_config_factory(router, uas=identity.uas)
    except PkiError as error:  # a bad --pki/--identity: say so, no traceback
        log.error("cannot use the PKI identity", extra={"fields": {"reason": str(error)}})
        return 2
    loop = asyncio.get_running_loop()
    stop = asyncio.Event()
    for signum in (signal.SIGTERM, signal.SIGINT):
        loop.add_signal_handler(signum, stop.set)
    try:
        session = await open_session(factory, stop)
        if session is None:
            return 0
        runtime = ServiceRuntime(identity, session, loop, health_period_s=health_period_s)
        exit_code = 0
        try:
            runtime.declare_token(identity.token_key)
            log.info("service up", extra={"fields": {"token": identity.token_key}})
            await _run_until_stopped(runtime, main, stop)
        except* ShutdownRequested:
            log.info("shutting down on signal")
        except* Exception as failure:
            for error in failure.exceptions:
                log.error("service failed", exc_info=error)
            exit_code = 1
        finally:
            runtime.notifier.stopping()
            runtime.close()
        return exit_code
    finally:
        for signum in (signal.SIGTERM, signal.SIGINT):
            loop.remove_signal_handler(signum)


async def _run_until_stopped(
    runtime: ServiceRuntime, main: ServiceMain, stop: asyncio.Event
) -> None:
    async def watch_stop() -> None:
        await stop.wait()
        raise ShutdownRequested

    async def run_main() -> None:
        await main(runtime)
        stop.set()  # a main that returns ends the service cleanly

    async with asyncio.TaskGroup() as group:
        group.create_task(run_main())
        group.create_task(runtime.health_loop())
        group.create_task(watch_stop())


def run_event_loop(main: Coroutine[Any, Any, R]) -> R:
    """Run a process's top coroutine to completion on uvloop (what `asyncio.run` does, on a
    faster loop). Every radswarm process uses it: a wake-up from a Zenoh thread
    (`call_soon_threadsafe`) and a loop iteration cost about half of what the stock loop costs,
    which `bench/mesh.py` shows as a third more typed throughput and ~100 µs less round trip."""
    return uvloop.run(main)


def run_service(
    identity: ServiceIdentity,
    main: ServiceMain,
    *,
    router: str | Sequence[str] = DEFAULT_ROUTER,
    health_period_s: float = 1.0,
) -> int:
    """Entry point for a service process: `serve(...)` on the event loop."""
    return run_event_loop(serve(identity, main, router=router, health_period_s=health_period_s))
