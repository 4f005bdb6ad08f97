"""Benchmark: GR1 event-report decoding, accumulation, socket transport and hot-plug latency.

    /work/venv/bin/python bench/gr1.py [--json] [--events N] [--runs R]

* `decode_events_per_s`: `decode_reports` on a list of 63-byte reports (what the driver gets
  from one drain of the transport), 31 events per report. Anchor, same run, same events: a
  pure-numpy histogram (`np.bincount`) of the already-decoded channels, i.e. the least work any
  host-side spectrum needs; `decode_ratio_vs_anchor` = decode rate / anchor rate.
* `accumulate_events_per_s`: `Accumulator.add` at 10 Hz windows with 5 ROIs.
* `transport_reports_per_s`: reports read through `SeqpacketTransport` from a socket already
  holding them (anchor: raw `socket.recv` of the same packets).
* `hotplug_unplug_latency_ms`: descriptor removed → `remove` event out of `DirectorySource`
  (poll 10 ms), median and max over the cycles.
* `end_to_end`: an `EmulatedGR1` at `--e2e-cps` for 1 s, read by `GR1.stream()` into an
  `Accumulator` as the service does: events recorded by the device per second (after LLD and
  dead time) and the fraction that reached the driver.
Reported times are medians over the runs.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import socket
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from services.sensor_czt.accumulator import Accumulator, default_rois
from shared.device_events import (
    DeviceDescriptor,
    DirectorySource,
    remove_descriptor,
    write_descriptor,
)
from shared.devices.gr1 import protocol as proto
from shared.devices.gr1.hid import HELLO_CTRL, HELLO_DATA, SeqpacketTransport

TARGET_DECODE_EVENTS_PER_S = 1e6


def _time(fn, runs: int) -> float:
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def _transport_bench(reports: list[bytes], runs: int) -> tuple[float, float]:
    """(transport reports/s, raw recv reports/s), median of `runs`, for ≤ 2000 queued packets."""
    batch = reports[:2000]
    with tempfile.TemporaryDirectory(prefix="gr1b-") as d:
        path = str(Path(d) / "s.sock")
        listener = socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET)
        listener.bind(path)
        listener.listen(2)
        transport = SeqpacketTransport(path)
        data, _ = listener.accept()
        ctrl, _ = listener.accept()
        assert data.recv(64) == HELLO_DATA and ctrl.recv(64) == HELLO_CTRL
        data.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 4 << 20)
        t_ours, t_raw = [], []
        raw_a, raw_b = socket.socketpair(socket.AF_UNIX, socket.SOCK_SEQPACKET)
        raw_a.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 4 << 20)
        raw_b.setblocking(False)
        for _ in range(runs):
            for r in batch:
                data.send(r)
            t0 = time.perf_counter()
            got = transport.read_reports(len(batch))
            t_ours.append(time.perf_counter() - t0)
            assert len(got) == len(batch)
            for r in batch:
                raw_a.send(r)
            t0 = time.perf_counter()
            for _ in batch:
                raw_b.recv(4096)
            t_raw.append(time.perf_counter() - t0)
        transport.close()
        for s in (data, ctrl, listener, raw_a, raw_b):
            s.close()
    return len(batch) / statistics.median(t_ours), len(batch) / statistics.median(t_raw)


async def _hotplug_latency(cycles: int) -> list[float]:
    latencies: list[float] = []
    with tempfile.TemporaryDirectory(prefix="gr1h-") as d:
        source = DirectorySource(d, poll_s=0.01)
        events = source.events()
        desc = DeviceDescriptor(
            devnode="/run/x.sock",
            subsystem="hidraw",
            vendor_id=0x04D8,
            product_id=0x0101,
            serial="B-1",
        )
        for _ in range(cycles):
            write_descriptor(d, "czt-B-1", desc)
            assert (await anext(events)).action == "add"
            await asyncio.sleep(0.003)  # polled (no inotify): unplug at a random phase
            t0 = time.perf_counter()
            remove_descriptor(d, "czt-B-1")
            assert (await anext(events)).action == "remove"
            latencies.append((time.perf_counter() - t0) * 1e3)
        await events.aclose()
    return latencies


async def _end_to_end(source_cps: float, duration_s: float) -> dict[str, float]:
    """Emulator → socket → driver stream → accumulator in real time, like the service."""
    from services.sensor_czt.gr1 import GR1, DeviceGone
    from services.sim.emulators.gr1 import EmulatedGR1
    from services.sim.gamma_response import GammaLine

    with tempfile.TemporaryDirectory(prefix="gr1e-") as d:
        emu = EmulatedGR1("BENCH-1", device_dir=d, seed=2)
        emu.plug()
        gr1 = GR1.open(str(emu.socket_path))
        acc = Accumulator(
            uas_id="u1",
            sensor_id="czt-BENCH-1",
            start_t_ns=time.time_ns(),
            energy_cal_keV=[0.0, 0.75],
            rois=default_rois([16.0, 0.06, 2.0e-4]),
        )
        emu.set_rates([GammaLine(661.657, 1.0)], source_cps=source_cps)
        received = 0
        t0 = time.perf_counter()
        try:
            async for batch in gr1.stream():
                received += batch.events.channels.size
                acc.add(batch.events.channels, batch.t_ns, batch.events.counters.rejected)
                if time.perf_counter() - t0 > duration_s and emu.plugged:
                    emu.unplug()
        except DeviceGone:
            pass
        gr1.close()
        sent = emu.device.counters.events
    return {
        "set_source_cps": source_cps,
        "recorded_events_per_s": sent / duration_s,
        "received_fraction": received / sent if sent else 0.0,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--events", type=int, default=1_000_000)
    parser.add_argument("--runs", type=int, default=7)
    parser.add_argument("--hotplug-cycles", type=int, default=30)
    parser.add_argument("--e2e-cps", type=float, default=50_000.0)
    args = parser.parse_args(argv)

    rng = np.random.default_rng(1)
    channels = rng.integers(0, proto.N_CHANNELS, size=args.events)
    reports = proto.encode_events(channels)
    n_events = channels.size
    decoded = proto.decode_reports(reports)
    assert np.array_equal(decoded.channels, channels), "decode disagrees with encode"

    t_decode = _time(lambda: proto.decode_reports(reports), args.runs)
    t_anchor = _time(lambda: np.bincount(decoded.channels, minlength=proto.N_CHANNELS), args.runs)

    fwhm = [16.0, 0.06, 2.0e-4]
    chunk = 3000  # ~ 30 kcps read in 100 ms wake-ups

    def accumulate() -> None:
        acc = Accumulator(
            uas_id="u1",
            sensor_id="czt-B",
            start_t_ns=0,
            energy_cal_keV=[0.0, 0.75],
            rois=default_rois(fwhm),
        )
        for i, start in enumerate(range(0, n_events, chunk)):
            acc.add(decoded.channels[start : start + chunk], i * 100_000_000)

    t_acc = _time(accumulate, max(1, args.runs // 2))
    tr_ours, tr_raw = _transport_bench(reports, args.runs)
    latencies = asyncio.run(_hotplug_latency(args.hotplug_cycles))
    e2e = asyncio.run(_end_to_end(args.e2e_cps, 1.0))

    result = {
        "events": n_events,
        "reports": len(reports),
        "runs": args.runs,
        "decode_events_per_s": n_events / t_decode,
        "anchor": "np.bincount histogram of the same decoded channels",
        "anchor_events_per_s": n_events / t_anchor,
        "decode_ratio_vs_anchor": t_anchor / t_decode,
        "target_decode_events_per_s": TARGET_DECODE_EVENTS_PER_S,
        "meets_target": n_events / t_decode >= TARGET_DECODE_EVENTS_PER_S,
        "accumulate_events_per_s": n_events / t_acc,
        "transport_reports_per_s": tr_ours,
        "transport_anchor": "raw socket.recv of the same packets",
        "transport_anchor_reports_per_s": tr_raw,
        "transport_ratio_vs_anchor": tr_ours / tr_raw,
        "hotplug_unplug_latency_ms": {
            "median": statistics.median(latencies),
            "max": max(latencies),
            "cycles": len(latencies),
        },
        "end_to_end": e2e,
        "median_s": {"decode": t_decode, "anchor": t_anchor, "accumulate": t_acc},
    }
    if args.json:
        print(json.dumps(result))
    else:
        print(
            f"decode {result['decode_events_per_s'] / 1e6:.1f} M events/s "
            f"(anchor bincount {result['anchor_events_per_s'] / 1e6:.1f} M/s, ratio "
            f"{result['decode_ratio_vs_anchor']:.2f}); accumulate "
            f"{result['accumulate_events_per_s'] / 1e6:.1f} M events/s; transport "
            f"{tr_ours / 1e3:.0f} k reports/s (raw recv {tr_raw / 1e3:.0f} k/s); unplug seen in "
            f"{result['hotplug_unplug_latency_ms']['median']:.1f} ms median, "
            f"{result['hotplug_unplug_latency_ms']['max']:.1f} ms max; end to end at "
            f"{e2e['set_source_cps'] / 1e3:.0f} kcps set: {e2e['recorded_events_per_s'] / 1e3:.1f}"
            f" k events/s recorded, {100 * e2e['received_fraction']:.1f} % received"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
