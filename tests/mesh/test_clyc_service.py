"""`radswarm sensor clyc` as a process on a real router, with the pty-emulated eMorpho.

One scenario, end to end: plug (descriptor for the emulator's pty), token and first counts
fast, rates and FOM as set in the emulator, `info` and `spectrum` queryables, peaks, corrupt
buffers counted in health, unplug withdrawn within 100 ms, replug streams again in the same
process, SIGTERM exits 0.
"""

from __future__ import annotations

import asyncio
import math
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import zenoh

from services.sensor_clyc.pipeline import PipelineConfig
from services.sensor_clyc.sensor import ClycServiceConfig, EmorphoSensor
from services.sim.emulators.emorpho import ClycModel, EmulatedEmorpho, PtyEmorpho
from shared import keys
from shared.device_events import (
    DeviceDescriptor,
    DirectorySource,
    remove_descriptor,
    write_descriptor,
)
from shared.devices.emorpho.listmode import BUFFER_WORDS, TAIL_INDEX
from shared.devices.emorpho.protocol import USB_PID, USB_VID
from shared.mesh.bridge import Subscription
from shared.mesh.profiles import client_config
from shared.mesh.runtime import ServiceIdentity, ServiceRuntime
from shared.messages import CountBatch, Health, PeakReport, PsdSummary, SensorInfo, Spectrum
from shared.plug_sessions import HotSwap

pytestmark = pytest.mark.mesh

REPO = Path(__file__).resolve().parents[2]
FLEET, UAS, SERIAL = "test", "u1", "EMU-42"
SID = f"clyc-{SERIAL}"
GAMMA_CPS, NEUTRON_CPS, FOM = 20_000.0, 1_000.0, 2.3
MEASURE_S = 3.0


def _descriptor(path: str) -> DeviceDescriptor:
    return DeviceDescriptor(
        devnode=path, subsystem="tty", vendor_id=USB_VID, product_id=USB_PID, serial=SERIAL,
        model="eMorpho emulator",
    )  # fmt: skip


def _emulator(seed: int) -> PtyEmorpho:
    emu = PtyEmorpho(EmulatedEmorpho(ClycModel(fom=FOM), serial=SERIAL, seed=seed))
    emu.set_rates(GAMMA_CPS, NEUTRON_CPS)
    emu.start()
    return emu


def _corrupt_buffers() -> tuple[bytes, bytes]:
    """A buffer announcing 4095 events (impossible) and one with a zero-energy event."""
    bad_count = np.zeros(BUFFER_WORDS, dtype="<u2")
    bad_count[TAIL_INDEX] = 0x0FFF
    zero = np.zeros(BUFFER_WORDS, dtype="<u2")
    zero[:6] = (0, 0, 10, 800, 500, 20)
    zero[TAIL_INDEX] = 2
    return bad_count.tobytes(), zero.tobytes()


@pytest.fixture
def service(router: str, tmp_path: Path) -> Iterator[tuple[subprocess.Popen[bytes], Path]]:
    devices = tmp_path / "devices"
    devices.mkdir()
    log = (tmp_path / "service.log").open("wb")
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    args = [
        sys.executable, "-m", "services", "sensor", "clyc", "--uas", UAS, "--fleet", FLEET,
        "--router", router, "--devices", str(devices), "--spectrum-period-s", "1",
        "--peaks-window-s", "2", "--record", str(tmp_path / "capture.bin"),
    ]  # fmt: skip
    proc = subprocess.Popen(args, cwd=REPO, env=env, stdout=log, stderr=subprocess.STDOUT)
    try:
        yield proc, devices
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(5)
        log.close()


async def _latest(sub: Subscription, timeout_s: float = 5.0):  # type: ignore[no-untyped-def]
    """The newest message: drain what waits, else wait for the next."""
    item = await sub.get(timeout_s=timeout_s)
    while sub.pending():
        item = await sub.get(timeout_s=timeout_s)
    return item.message


async def test_plug_stream_unplug_replug_sigterm(
    router: str, service: tuple[subprocess.Popen[bytes], Path], tmp_path: Path
) -> None:
    proc, devices = service
    loop = asyncio.get_running_loop()
    obs = ServiceRuntime(
        ServiceIdentity("observer", FLEET), zenoh.open(client_config(router)), loop
    )
    emulators: list[PtyEmorpho] = []
    try:
        up = obs.watch_liveliness(keys.service_token(FLEET, UAS, "sensor-clyc"))
        assert (await up.get(timeout_s=20)).alive, "service did not come up"
        tokens = obs.watch_liveliness(keys.sensor_token(FLEET, UAS, keys.ANY))
        counts = obs.subscribe(keys.sensor_counts(FLEET, UAS, SID), CountBatch)
        psd = obs.subscribe(keys.sensor_psd(FLEET, UAS, SID), PsdSummary)
        peaks = obs.subscribe(keys.sensor_peaks(FLEET, UAS, SID), PeakReport)
        health = obs.subscribe(keys.health(FLEET, UAS), Health)
        await asyncio.sleep(0.2)  # let the subscriptions reach the router

        # --- plug ----------------------------------------------------------------------------
        emulators.append(emu := _emulator(seed=7))
        plugged = time.perf_counter()
        write_descriptor(devices, "emorpho", _descriptor(emu.path))
        change = await tokens.get(timeout_s=5)
        assert change.alive and change.key == keys.sensor_token(FLEET, UAS, SID)
        first = (await counts.get(timeout_s=5)).message
        assert time.perf_counter() - plugged < 0.5
        assert first.sensor_id == SID and first.seq == 0 and first.duration_ns > 0

        (info,) = await obs.get(keys.sensor_info(FLEET, UAS, SID), SensorInfo)
        assert info.message.serial == SERIAL and info.message.kind == "clyc"
        assert info.message.n_channels == 4096 and info.message.device_path == emu.path
        assert info.message.energy_cal_keV == pytest.approx([0.0, 1.25])

        for raw in _corrupt_buffers():
            emu.device.inject_buffer(raw)

        # --- rates: every count from the plug on, over the live time until the source stops --
        # The reader may lag the device when the machine is loaded (counts wait in the device
        # FIFO, the windows' live time does not), so the source is switched off after
        # MEASURE_S and the stream drained: what lagged arrives late but is still counted.
        batches = [first]
        while time.perf_counter() - plugged < MEASURE_S:
            batches.append((await counts.get(timeout_s=2)).message)
        report = await _latest(peaks)  # the sliding window while the source is on
        stopped_ns = time.time_ns()
        emu.set_rates(0.0, 0.0)
        quiet = 0
        while quiet < 3:
            batches.append(batch := (await counts.get(timeout_s=2)).message)
            quiet = quiet + 1 if batch.gross_counts == 0 else 0
        live_s = 0.0
        for batch in batches:
            assert batch.gross_counts == batch.gamma_counts + batch.neutron_counts
            on = (stopped_ns - batch.t_ns) / batch.duration_ns  # share of the window before stop
            live_s += batch.live_time_s * min(max(on, 0.0), 1.0)
        assert {r.name for r in batches[-1].rois} >= {"cs137_662", "k40_1461"}
        assert live_s > 0.8 * MEASURE_S  # 3 µs dead time per event: ~6 % at these rates
        gross = sum(b.gross_counts for b in batches)
        neutrons = sum(b.neutron_counts for b in batches)
        total_cps = GAMMA_CPS + NEUTRON_CPS
        # Poisson 4σ; the windows' host timestamps are good to a few ms (of total rate);
        # the first 2000 events precede the first PSD model and all count as gammas.
        timing = 0.005 * total_cps
        unclassified = 2000 * NEUTRON_CPS / total_cps
        for measured, rate, slack in (
            (gross, total_cps, timing),
            (neutrons, NEUTRON_CPS, unclassified),
            (gross - neutrons, GAMMA_CPS, timing + unclassified),
        ):
            expected = rate * live_s
            assert abs(measured - expected) < 4 * math.sqrt(expected) + slack, (rate, measured)

        summary = await _latest(psd)
        assert summary.fom == pytest.approx(FOM, abs=max(4 * summary.fom_unc, 0.1))
        assert summary.neutron_peak_keVee == pytest.approx(3200, rel=0.02)
        assert summary.neutrons > 0 and summary.gammas > summary.neutrons

        assert any(abs(p.energy_keV - 661.7) < 7 for p in report.peaks)
        assert "Cs137" in {n.name for n in report.nuclides}

        (spectrum,) = await obs.get(keys.sensor_spectrum(FLEET, UAS, SID), Spectrum)
        assert len(spectrum.message.counts) == 4096 and sum(spectrum.message.counts) > 0

        seen = (await _latest(health)).counters
        assert seen.get("clyc_bad_count_buffers", 0) >= 1
        assert seen.get("clyc_zero_energy_events", 0) >= 1
        assert seen.get("clyc_device_errors", 0) == 0

        # --- unplug ---------------------------------------------------------------------------
        unplugged = time.perf_counter()
        remove_descriptor(devices, "emorpho")
        emu.vanish()
        change = await tokens.get(timeout_s=5)
        assert not change.alive and change.key == keys.sensor_token(FLEET, UAS, SID)
        assert time.perf_counter() - unplugged < 0.1

        # --- replug: a new unit on a new pty, same process ------------------------------------
        await asyncio.sleep(0.2)
        while counts.pending():
            await counts.get(timeout_s=1)
        emulators.append(emu := _emulator(seed=8))
        write_descriptor(devices, "emorpho", _descriptor(emu.path))
        change = await tokens.get(timeout_s=5)
        assert change.alive and change.key == keys.sensor_token(FLEET, UAS, SID)
        batch = (await counts.get(timeout_s=5)).message
        assert batch.seq == 0 and batch.gross_counts > 0  # a new session's stream
        assert proc.poll() is None

        # --- the capture holds raw buffers, whole --------------------------------------------
        capture = (tmp_path / "capture.bin").stat().st_size
        assert capture > 0 and capture % (2 * BUFFER_WORDS) == 0

        # --- SIGTERM ---------------------------------------------------------------------------
        stopping = time.perf_counter()
        proc.send_signal(signal.SIGTERM)
        assert await asyncio.to_thread(proc.wait, 2.0) == 0
        assert time.perf_counter() - stopping < 2.0
    finally:
        for emu in emulators:
            emu.close()
        obs.close()


async def test_device_failure_without_remove_event_ends_the_session(
    router: str, tmp_path: Path
) -> None:
    """The pty vanishes but its descriptor stays (udev's remove not yet seen): the failing read
    ends the session, the token goes, and the error is counted."""
    loop = asyncio.get_running_loop()
    rt = ServiceRuntime(
        ServiceIdentity("sensor-clyc", FLEET, UAS), zenoh.open(client_config(router)), loop
    )
    obs = ServiceRuntime(
        ServiceIdentity("observer", FLEET), zenoh.open(client_config(router)), loop
    )
    sensor = EmorphoSensor(ClycServiceConfig(pipeline=PipelineConfig(), timeout_s=0.3))
    hotswap = HotSwap(rt, FLEET, UAS, DirectorySource(tmp_path), sensor)
    runner = asyncio.create_task(hotswap.run())
    emu = _emulator(seed=9)
    try:
        tokens = obs.watch_liveliness(keys.sensor_token(FLEET, UAS, keys.ANY))
        await asyncio.sleep(0.2)
        write_descriptor(tmp_path, "emorpho", _descriptor(emu.path))
        assert (await tokens.get(timeout_s=5)).alive
        await asyncio.sleep(0.3)
        failed = time.perf_counter()
        emu.vanish()
        change = await tokens.get(timeout_s=5)
        assert not change.alive
        assert time.perf_counter() - failed < 1.0
        assert rt.counters["clyc_device_errors"] == 1
        assert rt.counters["clyc_buffers"] > 0
    finally:
        runner.cancel()
        await asyncio.gather(runner, return_exceptions=True)
        emu.close()
        rt.close()
        obs.close()
