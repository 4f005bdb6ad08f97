"""The hot-swap framework over a real router: plug, stream, unplug within 100 ms, replug."""

from __future__ import annotations

import asyncio
import time
from pathlib import Path

import pytest
import zenoh

from shared import keys
from shared.device_events import (
    DeviceDescriptor,
    DeviceEvent,
    DirectorySource,
    remove_descriptor,
    write_descriptor,
)
from shared.mesh.profiles import client_config
from shared.mesh.runtime import ServiceIdentity, ServiceRuntime
from shared.messages import CountBatch, SensorInfo
from shared.plug_sessions import HotSwap, Plug

pytestmark = pytest.mark.mesh


class FakeDriver:
    """Announces the unit from its descriptor, then publishes a count batch every 50 ms."""

    kind = "czt"

    def __init__(self) -> None:
        self.sessions = 0

    def accepts(self, event: DeviceEvent) -> bool:
        return event.vendor_id == 0x04D8

    async def serve(self, plug: Plug) -> None:
        self.sessions += 1
        sid = f"czt-{plug.event.serial}"
        plug.announce(
            SensorInfo(
                t_ns=time.time_ns(), seq=0, uas_id=plug.uas, sensor_id=sid, kind="czt",
                model="GR1-A", serial=plug.event.serial, n_channels=4096,
            )
        )  # fmt: skip
        assert plug.counts is not None
        while True:
            plug.counts.put(
                CountBatch(
                    t_ns=time.time_ns(), seq=plug.counts.next_seq(), uas_id=plug.uas,
                    sensor_id=sid, duration_ns=50_000_000, live_time_s=0.05, gross_counts=5,
                    gross_rate_cps=100.0,
                )
            )  # fmt: skip
            plug.data_arrived()
            await asyncio.sleep(0.05)


def _descriptor(serial: str) -> DeviceDescriptor:
    return DeviceDescriptor(
        devnode=f"/tmp/fake-{serial}", subsystem="hidraw", vendor_id=0x04D8, product_id=0x0101,
        serial=serial,
    )  # fmt: skip


async def test_plug_unplug_replug(router: str, tmp_path: Path) -> None:
    loop = asyncio.get_running_loop()
    service = ServiceRuntime(
        ServiceIdentity("sensor-czt", "test", "u1"), zenoh.open(client_config(router)), loop
    )
    observer = ServiceRuntime(
        ServiceIdentity("observer", "test"), zenoh.open(client_config(router)), loop
    )
    driver = FakeDriver()
    hotswap = HotSwap(service, "test", "u1", DirectorySource(tmp_path), driver)
    runner = asyncio.create_task(hotswap.run())
    try:
        tokens = observer.watch_liveliness(keys.sensor_token("test", "u1", keys.ANY))
        counts = observer.subscribe(keys.sensor_counts("test", "u1", keys.ANY), CountBatch)
        await asyncio.sleep(0.2)
        for serial in ("A1", "A1", "B2"):
            plugged = time.perf_counter()
            write_descriptor(tmp_path, "gr1", _descriptor(serial))
            change = await tokens.get(timeout_s=5)
            assert change.alive and change.key.endswith(f"sensor/czt-{serial}")
            batch = await counts.get(timeout_s=5)
            assert batch.message.sensor_id == f"czt-{serial}"
            assert time.perf_counter() - plugged < 0.5
            info = await observer.get(keys.sensor_info("test", "u1", f"czt-{serial}"), SensorInfo)
            assert [r.message.serial for r in info] == [serial]
            unplugged = time.perf_counter()
            remove_descriptor(tmp_path, "gr1")
            change = await tokens.get(timeout_s=5)
            assert not change.alive
            assert time.perf_counter() - unplugged < 0.1
            while counts.pending():
                await counts.get(timeout_s=1)
        assert driver.sessions == 3
        assert service.counters["sensor_plugs"] == 3
    finally:
        runner.cancel()
        await asyncio.gather(runner, return_exceptions=True)
        service.close()
        observer.close()


class FlakyDriver(FakeDriver):
    """Fails its first session after announcing (a read timeout), then streams."""

    async def serve(self, plug: Plug) -> None:
        if self.sessions == 0:
            self.sessions += 1
            plug.announce(
                SensorInfo(
                    t_ns=time.time_ns(), seq=0, uas_id=plug.uas, sensor_id="czt-F1", kind="czt",
                    model="GR1-A", serial="F1", n_channels=4096,
                )
            )  # fmt: skip
            raise TimeoutError("no reply header within 0.5 s")
        await super().serve(plug)


async def test_a_failed_session_of_a_plugged_device_is_reopened(
    router: str, tmp_path: Path
) -> None:
    loop = asyncio.get_running_loop()
    service = ServiceRuntime(
        ServiceIdentity("sensor-czt", "test", "u1"), zenoh.open(client_config(router)), loop
    )
    observer = ServiceRuntime(
        ServiceIdentity("observer", "test"), zenoh.open(client_config(router)), loop
    )
    driver = FlakyDriver()
    hotswap = HotSwap(service, "test", "u1", DirectorySource(tmp_path), driver)
    runner = asyncio.create_task(hotswap.run())
    try:
        tokens = observer.watch_liveliness(keys.sensor_token("test", "u1", keys.ANY))
        await asyncio.sleep(0.3)  # let the watch's history query finish before the first plug
        write_descriptor(tmp_path, "gr1", _descriptor("F1"))
        assert (await tokens.get(timeout_s=5)).alive
        assert not (await tokens.get(timeout_s=5)).alive, "the failed session withdraws"
        assert (await tokens.get(timeout_s=5)).alive, "and the device, still plugged, reopens"
        assert service.counters["sensor_session_errors"] == 1
        assert service.counters["sensor_reopens"] == 1, dict(service.counters)
        assert driver.sessions == 2
    finally:
        runner.cancel()
        await asyncio.gather(runner, return_exceptions=True)
        service.close()
        observer.close()
