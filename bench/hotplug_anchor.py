"""What the hot-plug benchmarks share: the bare-token anchor and the millisecond summary."""

from __future__ import annotations

import asyncio
import statistics
import time

import zenoh

from shared.mesh.profiles import client_config
from shared.mesh.runtime import ServiceRuntime


def ms(samples: list[float]) -> dict[str, float]:
    """Median and maximum of latencies in seconds, as milliseconds."""
    return {
        "p50": round(statistics.median(samples) * 1e3, 2),
        "max": round(max(samples) * 1e3, 2),
    }


async def token_anchor(
    observer: ServiceRuntime, router: str, key: str, n: int
) -> tuple[list[float], list[float]]:
    """Declare → seen and undeclare → seen latencies of a bare token through the router: the
    floor under a sensor's plug → token and unplug → token-gone times."""
    other = zenoh.open(client_config(router))
    watch = observer.watch_liveliness(key)
    up: list[float] = []
    down: list[float] = []
    try:
        await asyncio.sleep(0.3)
        for _ in range(n):
            start = time.perf_counter()
            token = other.liveliness().declare_token(key)
            assert (await watch.get(timeout_s=5)).alive
            up.append(time.perf_counter() - start)
            await asyncio.sleep(0.1)
            start = time.perf_counter()
            token.undeclare()
            assert not (await watch.get(timeout_s=5)).alive
            down.append(time.perf_counter() - start)
            await asyncio.sleep(0.1)
    finally:
        other.close()
    return up, down
