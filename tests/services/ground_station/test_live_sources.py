"""The live source estimate: cadence (at most one start a period, never two runs at once, none
without news), and its bound (bins halved after a run over budget).

Test data: `synthetic.spiral_recording` (Poisson counts of a 1/R² source written out in the
test helper).
"""

from __future__ import annotations

import asyncio
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Any

from services.ground_station.live_sources import LiveOptions, LiveSources
from services.ground_station.sources import EstimateOptions
from shared.messages import SourceEstimates
from tests.services.ground_station.synthetic import spiral_recording

FAST = EstimateOptions(source_plane_up_m=9.0, k_max=2, profile_check=False)


class _SlowExecutor(ThreadPoolExecutor):
    """Runs each job after `delay_s`, recording start times and the most jobs at once."""

    def __init__(self, delay_s: float) -> None:
        super().__init__(max_workers=4)
        self.delay_s = delay_s
        self.starts: list[float] = []
        self.running = 0
        self.most = 0
        self._lock = threading.Lock()

    def submit(self, fn: Callable[..., Any], /, *args: Any, **kwargs: Any) -> Future[Any]:
        def job() -> Any:
            with self._lock:
                self.starts.append(time.monotonic())
                self.running += 1
                self.most = max(self.most, self.running)
            try:
                time.sleep(self.delay_s)
                return fn(*args, **kwargs)
            finally:
                with self._lock:
                    self.running -= 1

        return super().submit(job)


async def _feed(live: LiveSources, messages: list, period_s: float) -> None:
    for m in messages:
        live.observe("rs/test/uas/x/fused", m)
        await asyncio.sleep(period_s)


async def test_at_most_one_run_a_second_and_never_two_at_once() -> None:
    fused = spiral_recording(duration_s=30.0, clyc=False, spectra=False).sorted_fused()
    published: list[SourceEstimates] = []
    live = LiveSources(published.append, options=LiveOptions(estimate=FAST))
    for m in fused[:600]:
        live.observe("k", m)
    executor = _SlowExecutor(delay_s=1.3)  # a run longer than the period
    runner = asyncio.create_task(live.run(executor))
    await _feed(live, fused[600:], 0.005)  # news all along (≈ 2 s of messages)
    await asyncio.sleep(3.0)
    runner.cancel()
    executor.shutdown(wait=True)
    gaps = [b - a for a, b in zip(executor.starts, executor.starts[1:], strict=False)]
    assert executor.most == 1, "two runs at once"
    assert len(executor.starts) >= 2 and all(g >= 1.3 for g in gaps), gaps
    assert [m.seq for m in published] == list(range(len(published)))
    assert published[-1].sources and published[-1].n_measurements <= len(fused)


async def test_no_run_without_new_measurements() -> None:
    published: list[SourceEstimates] = []
    live = LiveSources(published.append, options=LiveOptions(period_s=0.2, estimate=FAST))
    executor = _SlowExecutor(delay_s=0.0)
    runner = asyncio.create_task(live.run(executor))
    await asyncio.sleep(1.0)
    assert executor.starts == []
    for m in spiral_recording(duration_s=10.0, clyc=False, spectra=False).sorted_fused():
        live.observe("k", m)
    await asyncio.sleep(1.5)
    runner.cancel()
    executor.shutdown(wait=True)
    assert len(executor.starts) == 1, "one run for one batch of news"


async def test_a_run_over_budget_halves_the_bins_a_fast_one_doubles_them() -> None:
    options = LiveOptions(budget_s=1e-4, max_bins=400, min_bins=50, cell_m=0.25, estimate=FAST)
    live = LiveSources(lambda m: None, options=options)
    for m in spiral_recording(duration_s=60.0, clyc=False, spectra=False).sorted_fused():
        live.observe("k", m)
    assert 100 < len(live.inputs.channels["gross"].cells) <= 400
    with ThreadPoolExecutor(1) as executor:
        first = await live.run_once(executor)
        assert live.max_bins == 200
        live.observe("k", spiral_recording(duration_s=1.0, clyc=False).sorted_fused()[0])
        second = await live.run_once(executor)
    assert first is not None and second is not None
    assert max(c.n_used for c in second.channels) <= 200
    assert live.max_bins == 100
    assert 100 < len(live.inputs.channels["gross"].cells) <= 400  # the held cells stay fine
    live.options = LiveOptions(budget_s=1e3, max_bins=400, min_bins=50, estimate=FAST)
    live.observe("k", spiral_recording(duration_s=1.0, clyc=False).sorted_fused()[0])
    with ThreadPoolExecutor(1) as executor:
        await live.run_once(executor)
    assert live.max_bins == 200  # a fast run gets twice the cells back
