"""shared.lifecycle: tasks owned by a TaskGroup, one stop path, failures that surface."""

from __future__ import annotations

import asyncio

import pytest

from shared.lifecycle import Component, running


class Ticker(Component):
    """Two looping tasks and a resource; `fail_after` makes the first task raise."""

    def __init__(self, fail_after: int | None = None) -> None:
        super().__init__()
        self.fail_after = fail_after
        self.events: list[str] = []
        self.ticks = 0
        self.cancelled: list[str] = []

    async def open(self) -> None:
        self.events.append("open")

    def run(self, group: asyncio.TaskGroup) -> None:
        group.create_task(self._tick())
        group.create_task(self._idle())

    async def close(self) -> None:
        self.events.append("close")

    async def _tick(self) -> None:
        try:
            while True:
                await asyncio.sleep(0.001)
                self.ticks += 1
                if self.fail_after is not None and self.ticks >= self.fail_after:
                    raise RuntimeError("tick broke")
        except asyncio.CancelledError:
            self.cancelled.append("tick")
            raise

    async def _idle(self) -> None:
        try:
            await asyncio.Event().wait()
        except asyncio.CancelledError:
            self.cancelled.append("idle")
            raise


async def test_async_with_runs_tasks_and_stops_them_on_exit() -> None:
    ticker = Ticker()
    async with ticker as t:
        assert t is ticker and t.is_running
        await asyncio.sleep(0.02)
        assert t.ticks > 0
    assert not ticker.is_running
    assert sorted(ticker.cancelled) == ["idle", "tick"]
    assert ticker.events == ["open", "close"]
    ticks = ticker.ticks
    await asyncio.sleep(0.01)
    assert ticker.ticks == ticks  # nothing left running


async def test_a_failing_task_cancels_its_sibling_and_the_owner_and_surfaces() -> None:
    ticker = Ticker(fail_after=3)
    body_cancelled = False
    with pytest.raises(RuntimeError, match="tick broke"):
        async with ticker:
            try:
                await asyncio.sleep(5)
            except asyncio.CancelledError:
                body_cancelled = True
                raise
    assert body_cancelled
    assert ticker.cancelled == ["idle"]
    assert ticker.events == ["open", "close"]
    assert asyncio.current_task().cancelling() == 0  # the owner's cancel was taken back


async def test_start_and_stop_from_different_tasks() -> None:
    """A pytest fixture starts in its setup task and stops in its teardown task."""
    ticker = Ticker()
    await asyncio.create_task(ticker.start())
    await ticker.start()  # idempotent
    await asyncio.sleep(0.01)
    await asyncio.create_task(ticker.stop())
    assert sorted(ticker.cancelled) == ["idle", "tick"]
    assert ticker.events == ["open", "close"]
    await ticker.stop()  # stopping a stopped component only closes again
    assert ticker.events == ["open", "close", "close"]


async def test_a_failure_after_the_starting_task_ended_is_raised_by_stop() -> None:
    ticker = Ticker(fail_after=2)
    await asyncio.create_task(ticker.start())
    await asyncio.sleep(0.05)
    with pytest.raises(RuntimeError, match="tick broke"):
        await ticker.stop()
    assert ticker.events == ["open", "close"]


async def test_open_failing_starts_nothing_and_closes() -> None:
    class Broken(Ticker):
        async def open(self) -> None:
            self.events.append("open")
            raise OSError("port busy")

    broken = Broken()
    with pytest.raises(OSError, match="port busy"):
        await broken.start()
    assert not broken.is_running and broken.events == ["open", "close"] and broken.ticks == 0


async def test_run_failing_starts_nothing_raises_and_closes() -> None:
    class Misconfigured(Ticker):
        def run(self, group: asyncio.TaskGroup) -> None:
            raise ValueError("no tasks for this link kind")

    bad = Misconfigured()
    with pytest.raises(ValueError, match="no tasks"):
        await bad.start()
    assert not bad.is_running and bad.events == ["open", "close"]
    assert asyncio.current_task().cancelling() == 0


async def test_running_cancels_its_tasks_when_the_block_ends() -> None:
    stopped = asyncio.Event()

    async def forever() -> None:
        try:
            await asyncio.Event().wait()
        finally:
            stopped.set()

    async with running(forever()) as (task,):
        await asyncio.sleep(0)
        assert not task.done()
    assert task.cancelled() and stopped.is_set()


async def test_running_keeps_the_blocks_own_error_as_it_was() -> None:
    async def forever() -> None:
        await asyncio.Event().wait()

    with pytest.raises(KeyError):  # not an ExceptionGroup: callers keep their except clauses
        async with running(forever()):
            raise KeyError("mode")


async def test_running_surfaces_a_failing_task_by_cancelling_the_block() -> None:
    async def broken() -> None:
        await asyncio.sleep(0.01)
        raise ValueError("stream broke")

    reached_end = False
    with pytest.raises(ValueError, match="stream broke"):
        async with running(broken()):
            await asyncio.sleep(5)
            reached_end = True
    assert not reached_end
