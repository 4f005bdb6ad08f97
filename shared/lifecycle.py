"""Structured lifecycles: every task has an owner that awaits or cancels it.

Two shapes, both on `asyncio.TaskGroup`:

* `Component`, for an object that owns tasks for its whole life (a link reader, an emulator's
  tick loop). Subclasses say what they acquire (`open`), which tasks they run (`run`, given the
  group) and what they release (`close`); the base starts and stops them on one path:

      async with MavlinkSource(...) as source:   # open(), then run(group)
          ...                                    # leaving: tasks cancelled, awaited, close()

  `start()`/`stop()` are the same two halves for owners that cannot nest a block (a pytest
  fixture, a service's setup and teardown) and may be called from different tasks: the group
  lives in a supervisor task of the component's own. A task that fails cancels its siblings,
  the supervisor cancels the task that started the component (as a TaskGroup cancels its
  parent), and `stop()` — so leaving `async with` — raises the error.

* `running(*coros)`, for tasks that live while a block runs (a setpoint stream during the
  takeoff sequence): cancelled and awaited when the block ends; a failing task cancels the block
  and its error is raised. `task_group()` is the TaskGroup under it, for a block that starts
  tasks as it goes (a plug session per device).

Errors come out as they were raised (a single error is taken out of the TaskGroup's
ExceptionGroup), so callers keep catching `OSError`, `AutopilotError`, … as before.
"""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import AsyncIterator, Coroutine
from typing import Any, Self


def _unwrapped(group: BaseExceptionGroup) -> BaseException:
    """The one error of a TaskGroup's group, or the group when several tasks failed."""
    return group.exceptions[0] if len(group.exceptions) == 1 else group


@contextlib.asynccontextmanager
async def task_group() -> AsyncIterator[asyncio.TaskGroup]:
    """An `asyncio.TaskGroup` whose single error comes out as it was raised."""
    try:
        async with asyncio.TaskGroup() as group:
            yield group
    except BaseExceptionGroup as errors:
        raise _unwrapped(errors) from None


@contextlib.asynccontextmanager
async def running(*coros: Coroutine[Any, Any, object]) -> AsyncIterator[list[asyncio.Task]]:
    """Run `coros` as tasks for the duration of the block; they are cancelled at its end."""
    async with task_group() as group:
        tasks = [group.create_task(coro) for coro in coros]
        try:
            yield tasks
        finally:
            for task in tasks:
                task.cancel()


class Component:
    """Base of a component whose tasks run in one TaskGroup between `start` and `stop`."""

    def __init__(self) -> None:
        self._supervisor: asyncio.Task | None = None
        self._owner: asyncio.Task | None = None
        self._stopping = False
        self._owner_cancelled = False

    # --- what a subclass says ---------------------------------------------------------------

    @property
    def component_name(self) -> str:
        """Names the supervisor task (and so the component in asyncio's debug output)."""
        return type(self).__name__

    async def open(self) -> None:
        """Acquire what the tasks use (sockets, servers); raising here starts nothing."""

    def run(self, group: asyncio.TaskGroup) -> None:
        """Create the component's tasks in `group` (called once per start)."""

    async def close(self) -> None:
        """Release what `open` acquired; called once the tasks are done (also after `open`
        failed half way, so it must cope with what is not there)."""

    # --- the lifecycle ----------------------------------------------------------------------

    @property
    def is_running(self) -> bool:
        return self._supervisor is not None

    async def start(self) -> None:
        """Open and start the tasks; idempotent (a running component stays as it is)."""
        if self._supervisor is not None:
            return
        try:
            await self.open()
        except BaseException:
            await self.close()
            raise
        started: asyncio.Future[None] = asyncio.get_running_loop().create_future()
        self._stopping = self._owner_cancelled = False
        self._supervisor = asyncio.create_task(self._supervise(started), name=self.component_name)
        self._supervisor.add_done_callback(self._on_supervisor_done)
        await asyncio.wait([started, self._supervisor], return_when=asyncio.FIRST_COMPLETED)
        if self._supervisor.done():  # `run` raised, or a task failed at once: stop raises it
            await self.stop()
        self._owner = asyncio.current_task()

    async def stop(self) -> None:
        """Cancel the tasks, wait for them, close; raises the error a task failed with."""
        supervisor, self._supervisor = self._supervisor, None
        try:
            if supervisor is not None:
                self._stopping = True
                supervisor.cancel()
                await asyncio.wait([supervisor])
                if self._owner_cancelled and self._owner is asyncio.current_task():
                    self._owner.uncancel()  # that cancel was ours: the error below replaces it
                if not supervisor.cancelled() and supervisor.exception() is not None:
                    raise supervisor.exception()  # type: ignore[misc]
        finally:
            self._owner = None
            await self.close()

    async def __aenter__(self) -> Self:
        await self.start()
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.stop()

    # --- inside -------------------------------------------------------------------------------

    async def _supervise(self, started: asyncio.Future[None]) -> None:
        async with task_group() as group:
            self.run(group)
            started.set_result(None)
            await asyncio.Future()  # until stop() cancels, or a task fails

    def _on_supervisor_done(self, supervisor: asyncio.Task) -> None:
        """A task failed (not stopped by us): cancel the owner, as a TaskGroup cancels its
        parent, so the failure reaches whoever runs the component; `stop()` raises it."""
        if supervisor.cancelled() or self._stopping:
            return
        if self._owner is not None and not self._owner.done():
            self._owner_cancelled = True
            self._owner.cancel()
