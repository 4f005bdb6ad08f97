"""Fusion benchmark: count-batch → FusedMeasurement latency, and the CPU cost of navigation.

    python bench/fusion.py --json

fuse_latency: a CountBatch's wire bytes arrive → decoded, geotagged by the FusionEngine,
appended to the sqlite WAL store (commit per measurement), encoded for publishing. The mesh
hop is not included. Anchor: a bare sqlite insert+commit of the same payload bytes, in the
same run (the store's floor); the ratio says how much the engine adds over it.
store_range_1000: the history queryable's read of 1000 consecutive seqs, decoded.

nav_cpu: 20 Hz MAVLink telemetry as the emulator sends it (GPS_RAW_INT, GLOBAL_POSITION_INT,
LOCAL_POSITION_NED, ATTITUDE per tick; HEARTBEAT, SYS_STATUS, BATTERY_STATUS, SYSTEM_TIME at
1 Hz) decoded into NavFix, encoded, fed to the engine, plus two sensors at 10 Hz fused and
stored: process CPU seconds per second of data = fraction of one core. Anchor: pymavlink's
parse of the same bytes alone. Pre-built bytes are replayed as fast as possible (no asyncio,
no sockets), so this is the work of the service, not its waiting. live_nav_cpu: the real path
for --live-seconds (emulator in a subprocess → UDP → asyncio MavlinkSource with TIMESYNC →
engine → store, two 10 Hz sensors), this process's CPU seconds per wall second.

fuse_mesh_latency: the service as it runs — `radswarm fusion` in its own process, fed by an
emulator over UDP, a router in this process: a CountBatch published here → the service geotags,
stores and publishes it → its FusedMeasurement received here, one batch at a time. Anchor: the
same round trip through an echo process (the same runtime subscription bridge and publisher,
no fusion), measured in the same run; `fusion_adds_p50_ms` = the difference of the medians,
the number the issue bounds (≤ 2 ms from a batch's arrival to its fused publish).
"""

from __future__ import annotations

import argparse
import asyncio
import json
import socket
import sqlite3
import statistics
import tempfile
import time
from pathlib import Path

import msgspec
from pymavlink.dialects.v20 import ardupilotmega as mav2

from services.fusion.align import FusionConfig, FusionEngine
from services.fusion.store import FusedStore
from services.sim.autopilot import AutopilotEmulator
from shared.clock import ManualClock
from shared.geo import Datum
from shared.mavlink.nav import MavlinkNavDecoder
from shared.messages import CountBatch, NavFix, RoiCounts

DATUM = Datum(47.3977, 8.5456, 488.0)
T0 = 1_780_000_000_000_000_000


def telemetry_ticks(seconds: float) -> list[tuple[int, bytes]]:
    """(companion arrival ns, datagram) of `seconds` of 20 Hz emulator telemetry, in flight."""
    clock = ManualClock(T0)
    emu = AutopilotEmulator(1, (DATUM.lat_deg, DATUM.lon_deg, DATUM.alt_m), clock=clock)
    emu.armed, emu.mode = True, 4
    emu.vel_ff[:] = (2.0, 0.0, 0.0)
    emu.pos_target = None
    out: list[tuple[int, bytes]] = []
    emu.send = lambda m: out.append((clock.time_ns(), m.pack(emu.mav)))  # type: ignore[method-assign]
    for tick in range(int(seconds * 20)):
        emu.step(0.05)
        emu.last_setpoint_s = emu._t_s  # keep the velocity target alive
        emu.telemetry(tick)
        clock.advance(50_000_000)
    return out


def batch(sensor: str, seq: int, t_ns: int) -> CountBatch:
    return CountBatch(
        t_ns=t_ns,
        seq=seq,
        uas_id="uas1",
        sensor_id=sensor,
        duration_ns=100_000_000,
        live_time_s=0.0998,
        gross_counts=83,
        gross_rate_cps=831.7,
        rois=[RoiCounts(name="cs137_662", lo_keV=630.0, hi_keV=694.0, counts=41, rate_cps=410.8)],
        gamma_counts=83,
        gamma_rate_cps=831.7,
    )


def primed_engine() -> FusionEngine:
    engine = FusionEngine(FusionConfig(uas_id="uas1", batch_clock="fleet"), DATUM)
    dec = MavlinkNavDecoder("uas1", DATUM)
    for now, data in telemetry_ticks(12.0):
        for fix in dec.feed(data, now):
            engine.on_fix(fix)
    return engine


def bench_latency(n: int, tmp: Path) -> dict:
    engine = primed_engine()
    t_first = engine._times[0]
    enc = msgspec.msgpack.Encoder()
    dec = msgspec.msgpack.Decoder(CountBatch)
    step = 10_000_000_000 // n  # spread over 10 s of the 12 s of fixes
    wires = [enc.encode(batch("czt-A1", k, t_first + 10**9 + k * step)) for k in range(n)]
    store = FusedStore(tmp / "fused.db")
    lat_ms = []
    out_bytes = b""
    for wire in wires:
        t0 = time.perf_counter_ns()
        m = engine.on_batch(dec.decode(wire))
        assert m is not None
        store.append(m)
        out_bytes = enc.encode(m)
        lat_ms.append((time.perf_counter_ns() - t0) / 1e6)
    # the history queryable: 1000 consecutive seqs out of the stored ones, decoded
    range_ms = []
    for lo in range(0, n - 1000, max(1, (n - 1000) // 20)):
        t0 = time.perf_counter_ns()
        rows = store.range(lo, lo + 1000)
        range_ms.append((time.perf_counter_ns() - t0) / 1e6)
        assert len(rows) == 1000
    store.close()
    db = sqlite3.connect(tmp / "anchor.db", isolation_level=None)
    db.execute("PRAGMA journal_mode=WAL")
    db.execute("PRAGMA synchronous=NORMAL")
    db.execute("CREATE TABLE t (seq INTEGER PRIMARY KEY, t_ns INTEGER, s TEXT, payload BLOB)")
    anchor_ms = []
    for k in range(n):
        t0 = time.perf_counter_ns()
        db.execute("INSERT INTO t VALUES (?, ?, ?, ?)", (k, k, "czt-A1", out_bytes))
        anchor_ms.append((time.perf_counter_ns() - t0) / 1e6)
    db.close()
    p50, anchor = statistics.median(lat_ms), statistics.median(anchor_ms)
    return {
        "fuse_latency_p50_ms": round(p50, 4),
        "fuse_latency_p99_ms": round(sorted(lat_ms)[int(0.99 * n)], 4),
        "anchor_sqlite_insert_p50_ms": round(anchor, 4),
        "ratio_fuse_to_anchor": round(p50 / anchor, 2),
        "store_range_1000_p50_ms": round(statistics.median(range_ms), 3),
        "fused_record_bytes": len(out_bytes),
        "latency_samples": n,
    }


def bench_cpu(seconds: float, tmp: Path) -> dict:
    ticks = telemetry_ticks(seconds)
    enc = msgspec.msgpack.Encoder()
    # anchor: pymavlink's parser alone on the same bytes
    mav = mav2.MAVLink(None)
    mav.robust_parsing = True
    c0 = time.process_time()
    for _, data in ticks:
        mav.parse_buffer(data)
    anchor_cpu = time.process_time() - c0
    dec = MavlinkNavDecoder("uas1", DATUM)
    engine = FusionEngine(FusionConfig(uas_id="uas1", batch_clock="fleet"), DATUM)
    store = FusedStore(tmp / "cpu.db")
    nav_dec = msgspec.msgpack.Decoder(NavFix)
    batch_dec = msgspec.msgpack.Decoder(CountBatch)
    fused = 0
    seq = 0
    next_batch_ns = T0 + 1_000_000_000
    c0 = time.process_time()
    for now, data in ticks:
        for fix in dec.feed(data, now):
            nav_dec.decode(enc.encode(fix))  # publish + a subscriber's decode
            for m in engine.on_fix(fix):
                store.append(m)
                enc.encode(m)
                fused += 1
        while next_batch_ns + 100_000_000 <= now:  # two sensors, 10 Hz windows each
            for sensor in ("czt-A1", "clyc-B2"):
                b = batch_dec.decode(enc.encode(batch(sensor, seq, next_batch_ns)))
                seq += 1
                m = engine.on_batch(b)
                if m is not None:
                    store.append(m)
                    enc.encode(m)
                    fused += 1
            next_batch_ns += 100_000_000
    cpu = time.process_time() - c0
    store.close()
    return {
        "nav_cpu_fraction_of_core": round(cpu / seconds, 5),
        "anchor_parse_only_cpu_fraction": round(anchor_cpu / seconds, 5),
        "ratio_nav_to_parse": round(cpu / anchor_cpu, 2),
        "simulated_s": seconds,
        "fixes": dec.counters["fixes"],
        "fused": fused,
    }


_EMULATOR = "import sys; from services.cli import main; raise SystemExit(main(sys.argv[1:]))"


async def _live(seconds: float, tmp: Path) -> dict:
    """The real path: emulator in another process → UDP → asyncio MavlinkSource → engine."""
    import subprocess
    import sys

    from shared.clock import SystemClock
    from shared.mavlink.source import MavlinkSource

    clock = SystemClock()
    src = MavlinkSource("udpin:127.0.0.1:0", "uas1", DATUM, clock)
    await src.start()
    port = src.local_address[1]
    proc = subprocess.Popen(
        [
            sys.executable,
            "-c",
            _EMULATOR,
            "sim",
            "autopilot",
            "--out",
            f"127.0.0.1:{port}",
            "--home",
            f"{DATUM.lat_deg},{DATUM.lon_deg},{DATUM.alt_m}",
            "--duration",
            str(seconds + 3),
        ],
        stdout=subprocess.DEVNULL,
    )
    engine = FusionEngine(FusionConfig(uas_id="uas1"), DATUM)
    store = FusedStore(tmp / "live.db")
    enc = msgspec.msgpack.Encoder()
    fixes = fused = seq = 0

    async def consume() -> None:
        nonlocal fixes, fused
        async for fix in src.fixes():
            enc.encode(fix)
            fixes += 1
            for m in engine.on_fix(fix):
                store.append(m)
                fused += 1

    async def sensors() -> None:
        nonlocal seq, fused
        while True:
            await asyncio.sleep(0.1)
            t = clock.time_ns() - 100_000_000
            for sensor in ("czt-A1", "clyc-B2"):
                m = engine.on_batch(batch(sensor, seq, t))
                seq += 1
                if m is not None:
                    store.append(m)
                    fused += 1
            for m in engine.flush(clock.time_ns()):
                store.append(m)
                fused += 1

    try:
        await src.wait_heartbeat(10.0)
        tasks = [asyncio.create_task(consume()), asyncio.create_task(sensors())]
        c0, w0 = time.process_time(), time.perf_counter()
        await asyncio.sleep(seconds)
        cpu, wall = time.process_time() - c0, time.perf_counter() - w0
        for t in tasks:
            t.cancel()
        await asyncio.gather(*tasks, return_exceptions=True)
    finally:
        proc.terminate()
        proc.wait(10)
        await src.stop()
        store.close()
    return {
        "live_nav_cpu_fraction_of_core": round(cpu / wall, 5),
        "live_seconds": round(wall, 2),
        "live_fix_rate_hz": round(fixes / wall, 1),
        "live_fused": fused,
    }


_ECHO = """
import asyncio, sys, zenoh
from shared.mesh.profiles import client_config
from shared.mesh.runtime import ServiceIdentity, ServiceRuntime
from shared.messages import CountBatch

async def main():
    loop = asyncio.get_running_loop()
    session = zenoh.open(client_config(sys.argv[1]))
    rt = ServiceRuntime(ServiceIdentity("echo", "bench"), session, loop)
    out = rt.publisher("bench/echo/out", CountBatch)
    sub = rt.subscribe("bench/echo/in", CountBatch)
    print("ready", flush=True)
    try:
        async for received in sub:
            out.put(received.message)
    finally:
        rt.close()

asyncio.run(main())
"""


async def _round_trip(put, received: asyncio.Queue, k: int, match) -> float:
    """Publish batch `k` and wait for its answer: the round trip in ms."""
    t0 = time.perf_counter_ns()
    put(k)
    while not match(await asyncio.wait_for(received.get(), 5.0), k):
        pass
    return (time.perf_counter_ns() - t0) / 1e6


def _is_fused_of(m: object, k: int) -> bool:
    return getattr(m, "batch_seq", -1) == k


def _is_echo_of(m: object, k: int) -> bool:
    return getattr(m, "seq", -1) == k


async def _mesh(n: int, tmp: Path) -> dict:
    """`radswarm fusion` as a process: batch publish → fused received, against an echo hop."""
    import subprocess
    import sys

    import zenoh

    from shared import keys
    from shared.mesh.profiles import client_config, router_locators, test_router_config
    from shared.mesh.runtime import ServiceIdentity, ServiceRuntime
    from shared.messages import FusedMeasurement

    loop = asyncio.get_running_loop()
    router_session = zenoh.open(test_router_config())
    router = router_locators(router_session)[0]
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:  # a free UDP port
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    emu = AutopilotEmulator(
        1, (DATUM.lat_deg, DATUM.lon_deg, DATUM.alt_m), outs=[("127.0.0.1", port)]
    )
    await emu.start()
    rt = ServiceRuntime(ServiceIdentity("bench", "bench"), zenoh.open(client_config(router)), loop)
    datum = f"{DATUM.lat_deg},{DATUM.lon_deg},{DATUM.alt_m}"
    fusion = subprocess.Popen(
        [sys.executable, "-m", "services", "fusion", "--uas", "uas1", "--fleet", "bench",
         "--nav", f"udpin:127.0.0.1:{port}", "--router", router, "--store", str(tmp / "mesh.db"),
         "--datum", datum, "--log-level", "warning"],
        stdout=subprocess.DEVNULL,
    )  # fmt: skip
    echo = subprocess.Popen(
        [sys.executable, "-c", _ECHO, router], stdout=subprocess.PIPE, text=True
    )
    try:
        fixes = rt.subscribe(keys.nav_fix("bench", "uas1"), NavFix)
        await fixes.get(timeout_s=20.0)
        assert echo.stdout is not None and echo.stdout.readline().strip() == "ready"
        counts = rt.publisher(keys.sensor_counts("bench", "uas1", "czt-A1"), CountBatch)
        echo_out = rt.publisher("bench/echo/in", CountBatch)
        fused_q: asyncio.Queue = asyncio.Queue()
        echo_q: asyncio.Queue = asyncio.Queue()

        async def pump(sub, queue: asyncio.Queue) -> None:
            async for received in sub:
                queue.put_nowait(received.message)

        fused_sub = rt.subscribe(keys.fused("bench", "uas1"), FusedMeasurement)
        echo_sub = rt.subscribe("bench/echo/out", CountBatch)
        pumps = [
            asyncio.create_task(pump(fused_sub, fused_q)),
            asyncio.create_task(pump(echo_sub, echo_q)),
        ]
        await asyncio.sleep(0.5)  # declarations reach the router

        def put_fusion(k: int) -> None:
            counts.put(batch("czt-A1", k, time.time_ns() - 300_000_000))

        def put_echo(k: int) -> None:
            echo_out.put(batch("czt-A1", k, time.time_ns()))

        # interleaved, one of each per step: load changes on this shared machine hit both
        fused_ms, echo_ms = [], []
        for k in range(n):
            fused_ms.append(
                await _round_trip(put_fusion, fused_q, k, lambda m, k: m.batch_seq == k)
            )
            echo_ms.append(await _round_trip(put_echo, echo_q, k, lambda m, k: m.seq == k))
            await asyncio.sleep(0.01)
        for task in pumps:
            task.cancel()
    finally:
        for proc in (fusion, echo):
            proc.terminate()
            proc.wait(10)
        rt.close()
        router_session.close()
        await emu.stop()
    p50, anchor = statistics.median(fused_ms), statistics.median(echo_ms)
    return {
        "fuse_mesh_latency_p50_ms": round(p50, 3),
        "fuse_mesh_latency_p99_ms": round(sorted(fused_ms)[int(0.99 * n)], 3),
        "anchor_echo_round_trip_p50_ms": round(anchor, 3),
        "ratio_mesh_to_echo": round(p50 / anchor, 2),
        "fusion_adds_p50_ms": round(p50 - anchor, 3),
        "mesh_samples": n,
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--samples", type=int, default=5000, help="batches (>= 2000)")
    ap.add_argument("--seconds", type=float, default=60.0, help="simulated seconds for nav_cpu")
    ap.add_argument("--live-seconds", type=float, default=5.0, help="0 skips the live run")
    ap.add_argument("--mesh-samples", type=int, default=300, help="0 skips the mesh run")
    args = ap.parse_args()
    if args.samples < 2000:
        ap.error("--samples must be at least 2000 (the range query reads 1000 rows)")
    with tempfile.TemporaryDirectory() as d:
        result = {**bench_latency(args.samples, Path(d)), **bench_cpu(args.seconds, Path(d))}
        if args.live_seconds > 0:
            result.update(asyncio.run(_live(args.live_seconds, Path(d))))
        if args.mesh_samples > 0:
            result.update(asyncio.run(_mesh(args.mesh_samples, Path(d))))
    if args.json:
        print(json.dumps(result))
    else:
        for k, v in result.items():
            print(f"{k:34s} {v}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
