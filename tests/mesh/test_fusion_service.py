"""The fusion service as a process on the mesh, against the autopilot emulator on loopback UDP.

The emulator runs in the test process, streaming MAVLink telemetry to the service's `udpin:`
port; the mission (datum) is served by a `MissionServer` in the test; count batches are
published by the test on a sensor's `counts` key, as a sensor service would.
"""

from __future__ import annotations

import asyncio
import bisect
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
import zenoh

from services.sim.autopilot import MODES, AutopilotEmulator
from shared import keys
from shared.geo import Datum
from shared.mesh.codec import Codec
from shared.mesh.profiles import client_config
from shared.mesh.runtime import ServiceIdentity, ServiceRuntime
from shared.messages import CountBatch, FusedMeasurement, Geofence, Health, Mission, NavFix
from shared.mission import MissionServer

pytestmark = pytest.mark.mesh

REPO = Path(__file__).resolve().parents[2]
FLEET, UAS, SENSOR = "test", "u1", "czt-A1"
DATUM = Datum(47.3977, 8.5456, 488.0)
HOME_ENU = (5.0, -3.0, 2.0)


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


def mission() -> Mission:
    fence = Geofence(min_east_m=-100, min_north_m=-100, max_east_m=100, max_north_m=100)
    return Mission(
        t_ns=time.time_ns(),
        seq=0,
        fleet_id=FLEET,
        mission_id="m1",
        mode="seek",
        datum_lat_deg=DATUM.lat_deg,
        datum_lon_deg=DATUM.lon_deg,
        datum_alt_m=DATUM.alt_m,
        altitude_m=5.0,
        geofence=fence,
    )


def spawn_fusion(router: str, port: int, store: Path, log: Path) -> subprocess.Popen[bytes]:
    argv = [sys.executable, "-m", "services", "fusion", "--uas", UAS, "--fleet", FLEET]
    argv += ["--nav", f"udpin:127.0.0.1:{port}", "--router", router, "--store", str(store)]
    with log.open("ab") as out:
        return subprocess.Popen(
            argv,
            cwd=REPO,
            env={**os.environ, "PYTHONPATH": str(REPO)},
            stdout=out,
            stderr=subprocess.STDOUT,
        )


def batch(seq: int, t_ns: int) -> CountBatch:
    return CountBatch(
        t_ns=t_ns,
        seq=seq,
        uas_id=UAS,
        sensor_id=SENSOR,
        duration_ns=100_000_000,
        live_time_s=0.099,
        gross_counts=40 + seq,
        gross_rate_cps=404.0,
    )


def interpolate(fixes: list[NavFix], t_ns: int) -> tuple[float, float, float]:
    """ENU position at `t_ns` between the received fixes (what the engine must have done)."""
    times = [f.t_ns for f in fixes]
    i = bisect.bisect_left(times, t_ns)
    assert 0 < i < len(fixes), "the measurement must be bracketed by received fixes"
    f0, f1 = fixes[i - 1], fixes[i]
    w = (t_ns - f0.t_ns) / (f1.t_ns - f0.t_ns)
    ends = ((f0.east_m, f1.east_m), (f0.north_m, f1.north_m), (f0.up_m, f1.up_m))
    e, n, u = (a + w * (b - a) for a, b in ends)
    return e, n, u


def query(session: zenoh.Session, selector: str) -> tuple[list[FusedMeasurement], list[str]]:
    codec = Codec(FusedMeasurement)
    ok, errors = [], []
    # every reply is on the same key: the default (latest-per-key) consolidation keeps one
    for reply in session.get(selector, timeout=3.0, consolidation=zenoh.ConsolidationMode.NONE):
        if reply.ok is not None:
            ok.append(codec.decode(reply.ok.payload.to_bytes()))
        else:
            errors.append(reply.err.payload.to_string())
    return ok, errors


async def collect(sub, n: int, timeout_s: float) -> list:
    out = []
    deadline = time.monotonic() + timeout_s
    while len(out) < n:
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            break
        try:
            out.append((await sub.get(timeout_s=remaining)).message)
        except TimeoutError:
            break
    return out


def drain(sub) -> list:
    return [received.message for received in sub.drain()]


async def test_fusion_service_fixes_fused_restart_history_and_rtk_loss(
    router: str, tmp_path: Path
) -> None:
    loop = asyncio.get_running_loop()
    port = free_udp_port()
    home = tuple(float(v) for v in DATUM.from_enu(HOME_ENU))
    emu = AutopilotEmulator(7, home, outs=[("127.0.0.1", port)], seed=3)  # type: ignore[arg-type]
    await emu.start()
    # fly north at 1 m/s (velocity target, no setpoint timeout): positions change every fix
    emu.armed, emu.mode = True, MODES["GUIDED"]
    emu.pos_target, emu.vel_ff[:] = None, (1.0, 0.0, 0.0)
    session = zenoh.open(client_config(router))
    rt = ServiceRuntime(ServiceIdentity("tester", FLEET), session, loop)
    MissionServer(rt, mission())
    fixes_sub = rt.subscribe(keys.nav_fix(FLEET, UAS), NavFix)
    fused_sub = rt.subscribe(keys.fused(FLEET, UAS), FusedMeasurement)
    health_sub = rt.subscribe(keys.health(FLEET, UAS), Health)
    counts = rt.publisher(keys.sensor_counts(FLEET, UAS, SENSOR), CountBatch)
    store, log = tmp_path / "fused.sqlite", tmp_path / "fusion.log"
    proc = spawn_fusion(router, port, store, log)
    try:
        # --- nav/fix at ~20 Hz with the right coordinates and quality ----------------------
        assert await collect(fixes_sub, 1, 15.0), f"no nav/fix: {log.read_text()}"
        t0 = time.monotonic()
        fixes = await collect(fixes_sub, 40, 4.0)
        rate = (len(fixes) - 1) / (time.monotonic() - t0)
        assert 16.0 < rate < 24.0, rate
        assert all(f.fix == "rtk_fixed" and f.uas_id == UAS for f in fixes)
        true_e, true_n, true_u = emu.true_position_enu(DATUM)
        last = fixes[-1]
        assert abs(last.east_m - true_e) < 0.1 and abs(last.up_m - true_u) < 0.1
        assert abs(last.north_m - true_n) < 0.2  # moving at 1 m/s: up to one fix behind
        assert abs(last.north_m - fixes[0].north_m) > 1.0  # it flies

        # --- count batches come back fused, at interpolated positions --------------------
        sent = 0

        async def publish(n: int) -> None:
            nonlocal sent
            for _ in range(n):
                counts.put(batch(sent, time.time_ns() - 250_000_000))
                sent += 1
                await asyncio.sleep(0.05)

        await publish(10)
        fused = await collect(fused_sub, 10, 5.0)
        fixes += drain(fixes_sub)
        assert [m.batch_seq for m in fused] == list(range(10))
        assert [m.seq for m in fused] == list(range(10))
        for m in fused:
            assert not m.stale and m.fix == "rtk_fixed" and m.flags == []
            expected = interpolate(fixes, m.t_ns)
            got = (m.east_m, m.north_m, m.up_m)
            assert max(abs(a - b) for a, b in zip(got, expected, strict=True)) < 1e-6
        assert fused[-1].north_m - fused[0].north_m > 0.3  # the geotags follow the flight

        # --- kill -9 and restart: seq continues, history has everything -----------------
        proc.send_signal(signal.SIGKILL)
        proc.wait(5)
        proc = spawn_fusion(router, port, store, log)
        assert await collect(fixes_sub, 5, 15.0), f"no nav/fix after restart: {log.read_text()}"
        await asyncio.sleep(0.3)
        await publish(5)
        after = await collect(fused_sub, 5, 5.0)
        assert [m.seq for m in after] == list(range(10, 15))
        assert [m.batch_seq for m in after] == list(range(10, 15))
        history, errors = await asyncio.to_thread(
            query, session, f"{keys.fused(FLEET, UAS)}?seq_lo=0;seq_hi=10"
        )
        assert errors == [] and history == fused
        newest, _ = await asyncio.to_thread(query, session, f"{keys.fused(FLEET, UAS)}?last")
        assert newest == [after[-1]]
        _, errors = await asyncio.to_thread(
            query, session, f"{keys.fused(FLEET, UAS)}?seq_lo=9;seq_hi=x"
        )
        assert len(errors) == 1 and "seq_hi='x'" in errors[0]

        # --- RTK loss: flagged measurements, degraded health ---------------------------
        emu.set_gps("rtk_float")
        await asyncio.sleep(0.5)
        drain(fused_sub)
        await publish(4)
        flagged = await collect(fused_sub, 4, 5.0)
        assert len(flagged) == 4
        assert all(m.fix == "rtk_float" and "rtk_float" in m.flags for m in flagged)
        deadline = time.monotonic() + 4.0
        while time.monotonic() < deadline:
            h = (await health_sub.get(timeout_s=3.0)).message
            # the counters are copied every 0.5 s and health goes out every 1 s: wait for the
            # health message that reports both the RTK loss and the appends made under it
            if (
                h.service == "fusion"
                and "RTK lost" in h.detail
                and h.counters.get("store:appended", 0) >= 1
            ):
                break
        assert h.status == "degraded" and "RTK lost: fix rtk_float" in h.detail
        # the source's, engine's and store's counters are in health (copied every 0.5 s)
        assert h.counters["nav:fixes"] > 0 and h.counters["engine:fixes"] > 0
        assert h.counters["store:appended"] >= 1

        # --- the fixes stop: a batch after the last fix is flushed, flagged stale ----------
        emu.silent = True
        await asyncio.sleep(0.3)
        drain(fused_sub)
        counts.put(batch(sent, time.time_ns()))
        (held,) = await collect(fused_sub, 1, 5.0)
        assert held.batch_seq == sent and held.stale and "no_later_fix" in held.flags
        emu.silent = False

        proc.send_signal(signal.SIGTERM)
        assert proc.wait(10) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(5)
        rt.close()
        await emu.stop()
