"""Typed publish/subscribe on top of Zenoh, bridged into asyncio.

Zenoh runs callbacks on its own threads (one per subscriber, in order). Each callback only
copies the payload into a bounded queue and wakes the loop with `call_soon_threadsafe`; the
consumer decodes as it takes each item (the callback holds the GIL, so the less it does, the
less the loop and Zenoh's receive path wait for each other). A full queue drops its *oldest*
item (fresh telemetry matters more than stale) and counts it; a payload that fails to decode
is counted and logged with its key and reason, and the subscriber goes on.

Publishers use congestion control DROP, so `put()` never blocks the event loop on a stalled
link (BLOCK froze `put()` for 5 s in the measurement of docs/design.md §2). Streams that must
survive a link drop use `zenoh.ext`'s AdvancedPublisher (a cache) and AdvancedSubscriber (recovery).
"""

from __future__ import annotations

import asyncio
import itertools
import logging
import time
from collections import deque
from collections.abc import AsyncIterator
from dataclasses import dataclass
from typing import Generic, TypeVar

import msgspec
import zenoh
import zenoh.ext

from shared.mesh.codec import Codec, DecodeError, encode
from shared.messages import Message

T = TypeVar("T", bound=Message)

log = logging.getLogger(__name__)

DEFAULT_QUEUE = 1024
ADVANCED_CACHE_SAMPLES = 2000
HEARTBEAT_S = 0.5
_LOG_EVERY_S = 5.0


class Received(msgspec.Struct, Generic[T], frozen=True, gc=False):
    """A decoded sample: the concrete key it arrived on and the message (a Struct: it is
    created once per sample on the hot path, and a Struct is built in C, 5x faster than a
    NamedTuple)."""

    key: str
    message: T
    payload: bytes = b""
    """The bytes as they arrived: a signature covers them, not a re-encoding of `message`
    (which would drop the fields a newer publisher added; `shared.signing`)."""


class TypedPublisher(Generic[T]):
    """Publishes one message type on one key; numbers the messages with `next_seq()`."""

    def __init__(
        self,
        session: zenoh.Session,
        key: str,
        message_type: type[T],
        *,
        advanced: bool = False,
        cache_samples: int = ADVANCED_CACHE_SAMPLES,
        first_seq: int = 0,
    ) -> None:
        self.key = key
        self.message_type = message_type
        self.sent = 0
        self._seq = itertools.count(first_seq)
        if advanced:
            self._publisher: zenoh.Publisher | zenoh.ext.AdvancedPublisher = (
                zenoh.ext.declare_advanced_publisher(
                    session,
                    key,
                    congestion_control=zenoh.CongestionControl.DROP,
                    cache=zenoh.ext.CacheConfig(max_samples=cache_samples),
                    sample_miss_detection=zenoh.ext.MissDetectionConfig(heartbeat=HEARTBEAT_S),
                    publisher_detection=True,
                )
            )
        else:
            self._publisher = session.declare_publisher(
                key, congestion_control=zenoh.CongestionControl.DROP
            )

    def next_seq(self) -> int:
        """The seq for the next message of this publisher (monotonic from `first_seq`)."""
        return next(self._seq)

    def put(self, message: T) -> None:
        """Encode and publish; never blocks (congestion control DROP)."""
        if not isinstance(message, self.message_type):
            raise TypeError(
                f"publisher on {self.key} takes {self.message_type.__name__}, "
                f"got {type(message).__name__}"
            )
        self._publisher.put(encode(message))
        self.sent += 1

    def undeclare(self) -> None:
        self._publisher.undeclare()


class Subscription(Generic[T]):
    """An async iterator of `Received[T]` from one key expression, with its counters.

    The Zenoh thread appends (key, payload) to a deque (thread-safe for append/popleft); it wakes
    the event loop with `call_soon_threadsafe` only when the consumer has found the queue
    empty since the last wake-up, so a burst of samples costs one wake-up, not one each.
    When `maxsize` items wait, the oldest is dropped (by the deque itself, `maxlen`) and
    counted: `dropped` is what arrived but was neither taken nor is waiting.
    """

    def __init__(
        self,
        session: zenoh.Session,
        key_expr: str,
        message_type: type[T],
        loop: asyncio.AbstractEventLoop,
        *,
        maxsize: int = DEFAULT_QUEUE,
        advanced: bool = False,
    ) -> None:
        self.key_expr = key_expr
        self.received = 0
        self.decode_errors = 0
        self._taken = 0
        self._discarded = 0
        self._decode_payload = Codec(message_type).decode
        self._loop = loop
        self._items: deque[tuple[str, bytes]] = deque(maxlen=maxsize)
        self._wake_pending = False
        self._waiter: asyncio.Future[None] | None = None
        self._last_error_log = 0.0
        # A key expression without wildcards is the key of every sample: skip converting it.
        self._fixed_key = "" if any(c in key_expr for c in "*$") else key_expr
        if advanced:
            self._subscriber: zenoh.Subscriber | zenoh.ext.AdvancedSubscriber = (
                zenoh.ext.declare_advanced_subscriber(
                    session,
                    key_expr,
                    self._on_sample,
                    history=zenoh.ext.HistoryConfig(detect_late_publishers=True),
                    recovery=zenoh.ext.RecoveryConfig(heartbeat=True),
                    subscriber_detection=True,
                )
            )
        else:
            self._subscriber = session.declare_subscriber(key_expr, self._on_sample)

    def _on_sample(self, sample: zenoh.Sample) -> None:
        """Zenoh thread: queue the payload and wake the loop if it is not already being woken.

        Only the copy out of Zenoh happens here; decoding waits for the consumer. The callback
        holds the GIL, so every microsecond spent here is one the event loop cannot run and
        one more sample queued in Zenoh's receive path (measured: decoding here halved
        `bench/mesh.py` throughput, decoding in `__anext__` costs the same CPU but no hand-off).
        """
        self._items.append((self._fixed_key or str(sample.key_expr), sample.payload.to_bytes()))
        self.received += 1
        if not self._wake_pending:
            self._wake_pending = True
            try:
                self._loop.call_soon_threadsafe(self._wake)
            except RuntimeError:
                # The loop is closed: the service is shutting down and nobody will read this.
                self._discarded += len(self._items)
                self._items.clear()

    @property
    def dropped(self) -> int:
        """Samples that arrived but were dropped (oldest first from a full queue, or discarded
        after the loop closed). Read on the loop; a sample being appended right now may make
        it lag by one for an instant, never count a sample that was delivered."""
        return max(0, self.received - self._taken - len(self._items))

    def _count_decode_error(self, key: str, error: Exception) -> None:
        """A payload that does not decode: counted, and logged with its key and reason
        (the first three, then at most one every few seconds)."""
        self.decode_errors += 1
        now = time.monotonic()
        if now - self._last_error_log >= _LOG_EVERY_S or self.decode_errors <= 3:
            self._last_error_log = now
            log.warning(
                "undecodable payload",
                extra={
                    "fields": {
                        "key": key,
                        "reason": str(error),
                        "decode_errors": self.decode_errors,
                    }
                },
            )

    def _wake(self) -> None:
        """Event loop: release a waiting consumer."""
        if self._waiter is not None and not self._waiter.done():
            self._waiter.set_result(None)

    def __aiter__(self) -> AsyncIterator[Received[T]]:
        return self

    async def __anext__(self) -> Received[T]:
        while True:
            try:
                key, payload = self._items.popleft()
            except IndexError:
                # Only now, with the queue empty, must producers wake us again. Clear the flag
                # first, then look once more: an item appended before the clear is seen here,
                # one appended after it schedules a wake-up that releases the waiter below.
                self._wake_pending = False
                if self._items:
                    continue
                self._waiter = self._loop.create_future()
                try:
                    await self._waiter
                finally:
                    self._waiter = None
                continue
            self._taken += 1
            try:
                return Received(key, self._decode_payload(payload), payload)
            except DecodeError as error:
                self._count_decode_error(key, error)

    def drain(self) -> list[Received[T]]:
        """Every message waiting now, decoded, without waiting for more (for a consumer that
        handles a burst at once). Bad payloads are counted and logged as in iteration."""
        out: list[Received[T]] = []
        while self._items:
            key, payload = self._items.popleft()
            self._taken += 1
            try:
                out.append(Received(key, self._decode_payload(payload), payload))
            except DecodeError as error:
                self._count_decode_error(key, error)
        return out

    async def get(self, timeout_s: float | None = None) -> Received[T]:
        """The next message, or `TimeoutError` after `timeout_s`."""
        return await asyncio.wait_for(self.__anext__(), timeout_s)

    def pending(self) -> int:
        return len(self._items)

    def undeclare(self) -> None:
        self._subscriber.undeclare()


@dataclass(frozen=True, slots=True)
class LivelinessChange:
    """A liveliness token appeared (`alive`) or disappeared."""

    key: str
    alive: bool


class LivelinessWatch:
    """Async iterator of liveliness changes under a key expression, starting with the
    tokens already alive (history), so a late joiner sees the current membership."""

    def __init__(
        self, session: zenoh.Session, key_expr: str, loop: asyncio.AbstractEventLoop
    ) -> None:
        self.key_expr = key_expr
        self._loop = loop
        self._queue: asyncio.Queue[LivelinessChange] = asyncio.Queue()
        self._subscriber = session.liveliness().declare_subscriber(
            key_expr, self._on_sample, history=True
        )

    def _on_sample(self, sample: zenoh.Sample) -> None:
        change = LivelinessChange(str(sample.key_expr), sample.kind == zenoh.SampleKind.PUT)
        try:
            self._loop.call_soon_threadsafe(self._queue.put_nowait, change)
        except RuntimeError:
            log.debug("liveliness change after loop closed", extra={"fields": {"key": change.key}})

    def __aiter__(self) -> AsyncIterator[LivelinessChange]:
        return self

    async def __anext__(self) -> LivelinessChange:
        return await self._queue.get()

    async def get(self, timeout_s: float | None = None) -> LivelinessChange:
        return await asyncio.wait_for(self._queue.get(), timeout_s)

    def undeclare(self) -> None:
        self._subscriber.undeclare()
