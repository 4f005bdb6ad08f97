"""Advanced pub/sub loses nothing across a 3 s hard cut of the drone↔ground link."""

from __future__ import annotations

import asyncio
import time

import pytest
import zenoh

from shared.mesh.profiles import client_config, router_config, router_locators
from shared.mesh.proxy import LinkProxy
from shared.mesh.runtime import ServiceIdentity, ServiceRuntime
from shared.messages import Health

pytestmark = [pytest.mark.mesh, pytest.mark.slow]

RATE_HZ = 50


def _health(seq: int) -> Health:
    return Health(
        t_ns=time.time_ns(), seq=seq, service="probe", status="ok", uptime_s=0.0, loop_lag_ms=0.0
    )


async def test_advanced_stream_survives_a_3s_cut() -> None:
    loop = asyncio.get_running_loop()
    ground = zenoh.open(router_config(listen=["tcp/127.0.0.1:0"]))
    ground_port = int(router_locators(ground)[0].rsplit(":", 1)[1])
    proxy = LinkProxy("127.0.0.1", ground_port)
    await proxy.start()
    drone = zenoh.open(router_config(listen=["tcp/127.0.0.1:0"], connect=[proxy.endpoint]))
    drone_endpoint = router_locators(drone)[0]
    ground_endpoint = router_locators(ground)[0]
    pub_rt = ServiceRuntime(
        ServiceIdentity("pub", "test", "u1"), zenoh.open(client_config(drone_endpoint)), loop
    )
    sub_rt = ServiceRuntime(
        ServiceIdentity("sub", "test"), zenoh.open(client_config(ground_endpoint)), loop
    )
    try:
        publisher = pub_rt.publisher("rs/test/uas/u1/probe", Health, advanced=True)
        subscription = sub_rt.subscribe("rs/test/uas/u1/probe", Health, advanced=True)
        await asyncio.sleep(0.5)
        seqs: list[int] = []

        async def publish_for(seconds: float) -> None:
            for _ in range(int(seconds * RATE_HZ)):
                publisher.put(_health(publisher.next_seq()))
                await asyncio.sleep(1 / RATE_HZ)

        async def collect() -> None:
            async for received in subscription:
                seqs.append(received.message.seq)

        collector = asyncio.create_task(collect())
        await publish_for(1.0)
        proxy.cut()
        await publish_for(3.0)
        proxy.heal()
        await publish_for(1.0)
        total = 5 * RATE_HZ
        deadline = time.monotonic() + 10
        while len(set(seqs)) < total and time.monotonic() < deadline:
            await asyncio.sleep(0.1)
        collector.cancel()
        assert proxy.connections_refused >= 0 and proxy.bytes_forwarded > 0
        missing = sorted(set(range(total)) - set(seqs))
        assert not missing, f"{len(missing)} samples lost across the cut: {missing[:10]}…"
        assert seqs == sorted(seqs), "recovered samples must arrive in order"
    finally:
        pub_rt.close()
        sub_rt.close()
        await proxy.stop()
        drone.close()
        ground.close()
