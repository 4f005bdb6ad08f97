"""The shared chaos fleet: one 4-drone fleet with two brain replicas per test module.

Starting a fleet costs about 30 s on a loaded 2-core machine, so a module's tests share one
(module-scoped, on the module's event loop) and run their faults one after the other; each
test first waits until the whole swarm flies again. Results are collected for the module's
last test, which stops the fleet and checks that nothing was lost.
"""

from __future__ import annotations

from collections.abc import AsyncIterator

import pytest
import pytest_asyncio

from tests.chaos.harness import ChaosFleet, FaultResult


@pytest_asyncio.fixture(scope="module", loop_scope="module")
async def fleet(tmp_path_factory: pytest.TempPathFactory) -> AsyncIterator[ChaosFleet]:
    chaos = ChaosFleet(tmp_path_factory.mktemp("chaos"), drones=4)
    try:
        await chaos.start()
        await chaos.wait_flying()
        yield chaos
    finally:
        if not chaos.stopped:
            await chaos.shutdown()


@pytest.fixture(scope="module")
def results() -> list[FaultResult]:
    """Every fault's result in this module, for the final accounting."""
    return []
