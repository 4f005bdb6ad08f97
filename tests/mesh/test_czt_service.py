"""`radswarm sensor czt` as its own process over a real router, fed by an emulated GR1-A.

One service process for the whole story, as on a drone: plug → token and 10 Hz counts within
0.5 s, live-time corrected rates and the Cs-137 ROI at the emulator's expected rates, `info`
and `spectrum` answered, `peaks` naming Cs-137; unplug → token gone within 0.1 s; replug →
streaming again without a restart; SIGTERM → exit 0 within 2 s.
"""

from __future__ import annotations

import asyncio
import math
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest
import zenoh

from services.sim.emulators.gr1 import EmulatedGR1
from services.sim.gamma_response import GammaLine
from shared import keys
from shared.devices.gr1.protocol import DEFAULT_LLD_CHANNEL
from shared.mesh.bridge import Subscription
from shared.mesh.profiles import client_config
from shared.mesh.runtime import ServiceIdentity, ServiceRuntime
from shared.messages import CountBatch, Health, PeakReport, SensorInfo, Spectrum

pytestmark = pytest.mark.mesh

REPO = Path(__file__).resolve().parents[2]
SERIAL = "A42"
SID = f"czt-{SERIAL}"
SOURCE_CPS = 10_000.0
"""High enough that the 10 µs dead time loses ~9 % (so the live-time correction is tested)."""
KEV_PER_CH = 0.75


def _start_service(router: str, devices: Path, log_path: Path) -> subprocess.Popen[bytes]:
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    with log_path.open("wb") as log:
        return subprocess.Popen(
            [
                sys.executable, "-m", "services", "sensor", "czt", "--uas", "u1",
                "--fleet", "test", "--router", router, "--devices", str(devices),
                "--spectrum-period-s", "1", "--peaks-window-s", "2",
            ],
            cwd=REPO, env=env, stdout=log, stderr=subprocess.STDOUT,
        )  # fmt: skip


async def _drain(sub: Subscription) -> None:
    while sub.pending():
        await sub.get(timeout_s=1)


async def _until(sub: Subscription, predicate, timeout_s: float):
    deadline = time.monotonic() + timeout_s
    while True:
        received = await sub.get(timeout_s=max(0.01, deadline - time.monotonic()))
        if predicate(received.message):
            return received.message


async def test_czt_service_plug_stream_unplug_replug(router: str, tmp_path: Path) -> None:
    devices = tmp_path / "dev"
    log_path = tmp_path / "service.log"
    sockets = tempfile.TemporaryDirectory(prefix="czt-")  # AF_UNIX paths are <= 107 bytes
    emu = EmulatedGR1(SERIAL, device_dir=devices, socket_dir=sockets.name, seed=7)
    emu.set_rates([GammaLine(661.657, 1.0)], source_cps=SOURCE_CPS)
    expected_cps = emu.device.expected_cps.copy()
    true_cps = float(expected_cps[DEFAULT_LLD_CHANNEL:].sum())  # the device drops < LLD

    loop = asyncio.get_running_loop()
    observer = ServiceRuntime(
        ServiceIdentity("observer", "test"), zenoh.open(client_config(router)), loop
    )
    service = _start_service(router, devices, log_path)
    try:
        up = observer.watch_liveliness(keys.service_token("test", "u1", "sensor-czt"))
        assert (await up.get(timeout_s=15)).alive, log_path.read_text()
        tokens = observer.watch_liveliness(keys.sensor_token("test", "u1", keys.ANY))
        counts = observer.subscribe(keys.sensor_counts("test", "u1", SID), CountBatch)
        spectra = observer.subscribe(keys.sensor_spectrum("test", "u1", SID), Spectrum)
        peaks = observer.subscribe(keys.sensor_peaks("test", "u1", SID), PeakReport)
        health = observer.subscribe(keys.health("test", "u1"), Health)
        await asyncio.sleep(0.3)  # declarations reach the router

        # --- plug: token, first counts within 0.5 s, info -----------------------------------
        plugged = time.perf_counter()
        emu.plug()
        change = await tokens.get(timeout_s=5)
        assert change.alive and change.key == keys.sensor_token("test", "u1", SID)
        first = await counts.get(timeout_s=5)
        assert time.perf_counter() - plugged < 0.5
        assert first.message.sensor_id == SID and first.message.duration_ns == 100_000_000
        infos = await observer.get(keys.sensor_info("test", "u1", SID), SensorInfo)
        assert len(infos) == 1
        info = infos[0].message
        assert (info.serial, info.model, info.kind, info.n_channels) == (
            SERIAL, "GR1-A", "czt", 4096,
        )  # fmt: skip
        assert info.lld_channel == DEFAULT_LLD_CHANNEL

        # --- rates: live-time corrected gross and the Cs-137 ROI, ~2 s of batches ------------
        batches = [(await counts.get(timeout_s=2)).message for _ in range(22)][2:]
        seqs = [b.seq for b in batches]
        assert seqs == list(range(seqs[0], seqs[0] + len(seqs)))  # 10 Hz, none lost
        live_s = sum(b.live_time_s for b in batches)
        gross = sum(b.gross_counts for b in batches)
        real_s = sum(b.duration_ns for b in batches) * 1e-9
        assert live_s < 0.95 * real_s  # the dead time is there to correct
        tolerance = 5 * math.sqrt(true_cps * live_s) + 0.01 * true_cps * live_s
        assert abs(gross - true_cps * live_s) < tolerance, (gross / live_s, true_cps)
        roi = next(r for b in batches[:1] for r in b.rois if r.name == "cs137_662")
        assert roi.lo_keV < 661.66 < roi.hi_keV
        channels = np.arange(expected_cps.size) * KEV_PER_CH
        in_roi = (channels >= roi.lo_keV) & (channels < roi.hi_keV)
        roi_cps = float(expected_cps[in_roi].sum())
        roi_counts = sum(r.counts for b in batches for r in b.rois if r.name == "cs137_662")
        assert roi_counts > 0.1 * gross
        tolerance = 5 * math.sqrt(roi_cps * live_s) + 0.01 * roi_cps * live_s
        assert abs(roi_counts - roi_cps * live_s) < tolerance, (roi_counts / live_s, roi_cps)

        # --- spectrum published and queryable; peaks name Cs-137 ----------------------------
        spectrum = (await spectra.get(timeout_s=3)).message
        assert len(spectrum.counts) == 4096 and 0.9 < spectrum.real_time_s < 1.3
        assert sum(spectrum.counts) > 0.5 * true_cps * spectrum.live_time_s
        assert spectrum.energy_cal_keV[1] == pytest.approx(KEV_PER_CH, rel=0.06)
        answered = await observer.get(keys.sensor_spectrum("test", "u1", SID), Spectrum)
        assert len(answered) == 1 and answered[0].message.sensor_id == SID

        def names_cs137(report: PeakReport) -> bool:
            return any(n.name == "Cs137" for n in report.nuclides) and any(
                abs(p.energy_keV - 661.66) < 3.0 for p in report.peaks
            )

        report = await _until(peaks, names_cs137, timeout_s=5)
        assert report.sensor_id == SID and report.live_time_s > 0.5

        # --- unplug: token gone within 0.1 s ------------------------------------------------
        unplugged = time.perf_counter()
        emu.unplug()
        change = await tokens.get(timeout_s=2)
        assert not change.alive and change.key.endswith(SID)
        assert time.perf_counter() - unplugged < 0.1
        await asyncio.sleep(0.2)
        await _drain(counts)

        # --- replug: the same process streams again -----------------------------------------
        replugged = time.perf_counter()
        emu.plug()
        assert (await tokens.get(timeout_s=5)).alive
        again = await counts.get(timeout_s=5)
        assert time.perf_counter() - replugged < 0.5
        assert again.message.seq == 0  # a new plug session
        assert service.poll() is None

        status = await _until(health, lambda h: h.counters.get("sensor_plugs") == 2, timeout_s=3)
        assert status.service == "sensor-czt"
        assert not any(k.startswith("czt_wrong") for k in status.counters)
        assert status.counters.get("sensor_session_errors", 0) == 0

        # --- SIGTERM: exit 0 within 2 s -----------------------------------------------------
        stopping = time.perf_counter()
        service.send_signal(signal.SIGTERM)
        assert service.wait(timeout=2) == 0, log_path.read_text()
        assert time.perf_counter() - stopping < 2.0
    finally:
        emu.unplug()
        if service.poll() is None:
            service.kill()
            service.wait()
        observer.close()
        sockets.cleanup()
