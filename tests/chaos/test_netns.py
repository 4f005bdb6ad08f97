"""The namespace variant (docs/design.md §7): a real network path with nftables loss and fades.

One drone whose router runs in its own network namespace, joined to the ground by a veth pair;
nftables drops 30 % of the link's packets at random, then all of them (a silent fade). Every
fused measurement must still reach the ground recorder. Skipped, with the reason, where there
is no root, `ip` or `nft`, or no namespace can be created.
"""

from __future__ import annotations

import json
from collections.abc import AsyncIterator

import pytest
import pytest_asyncio

from tests.chaos import harness
from tests.chaos.harness import ChaosFleet, FaultResult
from tests.chaos.netns import NetnsLink, NetnsUnavailable

pytestmark = [
    pytest.mark.chaos,
    pytest.mark.mesh,
    pytest.mark.slow,
    pytest.mark.timeout(240),
    pytest.mark.asyncio(loop_scope="module"),
]


@pytest_asyncio.fixture(scope="module", loop_scope="module")
async def netns_fleet(
    tmp_path_factory: pytest.TempPathFactory,
) -> AsyncIterator[tuple[ChaosFleet, NetnsLink]]:
    link = NetnsLink()
    try:
        link.up()
    except NetnsUnavailable as why:
        link.down()
        pytest.skip(f"network-namespace variant: {why}")
    fleet = ChaosFleet(tmp_path_factory.mktemp("netns"), drones=1, netns=link)
    try:
        await fleet.start()
        await fleet.wait_flying(moving=False)
        yield fleet, link
    finally:
        if not fleet.stopped:
            await fleet.shutdown()
        link.down()


async def test_random_loss_and_silent_fade_lose_nothing(
    netns_fleet: tuple[ChaosFleet, NetnsLink],
) -> None:
    fleet, link = netns_fleet
    results: list[FaultResult] = []
    loss = await harness.netns_loss(fleet, link, 30, 8.0)
    results.append(loss)
    assert loss.recover_s is not None and loss.recover_s <= 5.0
    await fleet.wait_flying(60, moving=False)
    fade = await harness.netns_fade(fleet, link, 3.0)
    results.append(fade)
    assert fade.detect_s is not None and fade.detect_s <= 2.0, "the drone notices in its lease"
    assert fade.recover_s is not None and fade.recover_s <= 10.0
    await fleet.wait_flying(60, moving=False)
    await fleet.shutdown()
    harness.account_losses(fleet.out, results)
    (fleet.out / "chaos.json").write_text(json.dumps([r.as_json() for r in results], indent=1))
    for r in results:
        print(json.dumps(r.as_json()))
    assert [r.lost for r in results] == [0, 0], "every fused measurement reached the ground"
    assert json.loads((fleet.out / "metrics.json").read_text())["fused_lost"] == 0
