"""CZT service benchmark: plug → first counts and unplug → token gone, over a real router.

The service runs as its own process (`python -m services sensor czt --devices DIR`), an
emulated GR1-A is plugged and unplugged `--plugs` times, and an observer session in this
process timestamps the sensor token and the first `counts` sample. The anchor, measured in the
same run through the same router: a bare liveliness token declared / undeclared by a second
session in this process and seen by the observer (the mesh's own floor for "token seen").
A streaming phase then plugs the unit at `--stream-cps` for 6 s (1 s spectrum periods, 5 s
peak window) and reports the fraction of the emulator's events the service decoded, the
service's worst event-loop lag from its `Health`, and the mean peak-analysis time.

    python bench/czt_service.py [--json] [--plugs N] [--rate-cps R] [--stream-cps R]
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import zenoh
from hotplug_anchor import ms, token_anchor

from services.sim.emulators.gr1 import EmulatedGR1
from services.sim.gamma_response import GammaLine
from shared import keys
from shared.mesh.bridge import Subscription
from shared.mesh.profiles import client_config, router_locators, test_router_config
from shared.mesh.runtime import ServiceIdentity, ServiceRuntime
from shared.messages import CountBatch, Health, PeakReport

REPO = Path(__file__).resolve().parents[1]
FLEET, UAS, SERIAL = "bench", "u1", "B1"
SID = f"czt-{SERIAL}"
STREAM_S = 6.0


async def _latest_health(health: Subscription, after_t_ns: int) -> Health:
    while True:
        message = (await health.get(timeout_s=5)).message
        if message.t_ns > after_t_ns and not health.pending():
            return message


async def _stream(observer: ServiceRuntime, emu: EmulatedGR1, rate_cps: float) -> dict:
    """Stream STREAM_S at a high rate: events the service decoded vs the emulator sent, the
    service's worst event-loop lag (from its health) and the mean peak-analysis time."""
    health = observer.subscribe(keys.health(FLEET, UAS), Health)
    peaks = observer.subscribe(keys.sensor_peaks(FLEET, UAS, SID), PeakReport)
    emu.set_rates([GammaLine(661.657, 1.0)], source_cps=rate_cps)
    await asyncio.sleep(0.3)
    before = await _latest_health(health, time.time_ns())
    sent0 = emu.device.counters.events
    emu.plug()
    lags = []
    deadline = time.monotonic() + STREAM_S
    while time.monotonic() < deadline:
        lags.append((await health.get(timeout_s=5)).message.loop_lag_ms)
    emu.unplug()
    sent = emu.device.counters.events - sent0
    after = await _latest_health(health, time.time_ns() + 1_100_000_000)
    n_peaks = 0
    while peaks.pending():
        await peaks.get(timeout_s=1)
        n_peaks += 1

    def delta(name: str) -> int:
        return after.counters.get(name, 0) - before.counters.get(name, 0)

    decoded = delta("czt_events") + delta("czt_events_before_start")
    return {
        "stream_rate_cps": rate_cps,
        "stream_s": STREAM_S,
        "stream_events_sent": sent,
        "stream_events_decoded_fraction": round(decoded / max(sent, 1), 4),
        "stream_loop_lag_ms_max": round(max(lags), 2),
        "stream_peak_reports": n_peaks,
        "stream_analysis_ms_mean": round(delta("czt_analysis_us_total") / max(n_peaks, 1) / 1e3, 2),
    }


async def _run(plugs: int, rate_cps: float, stream_cps: float) -> dict[str, object]:
    router_session = zenoh.open(test_router_config())
    router = router_locators(router_session)[0]
    with tempfile.TemporaryDirectory(prefix="czt-bench-") as tmp:
        devices = Path(tmp) / "dev"
        log = (Path(tmp) / "service.log").open("wb")
        service = subprocess.Popen(
            [
                sys.executable, "-m", "services", "sensor", "czt", "--uas", UAS,
                "--fleet", FLEET, "--router", router, "--devices", str(devices),
                "--log-level", "warning", "--spectrum-period-s", "1", "--peaks-window-s", "5",
            ],
            cwd=REPO, env={**os.environ, "PYTHONPATH": str(REPO)}, stdout=log,
            stderr=subprocess.STDOUT,
        )  # fmt: skip
        loop = asyncio.get_running_loop()
        observer = ServiceRuntime(
            ServiceIdentity("bench", FLEET), zenoh.open(client_config(router)), loop
        )
        emu = EmulatedGR1(SERIAL, device_dir=devices, socket_dir=tmp, seed=1)
        emu.set_rates([GammaLine(661.657, 1.0)], source_cps=rate_cps)
        try:
            svc = observer.watch_liveliness(keys.service_token(FLEET, UAS, "sensor-czt"))
            assert (await svc.get(timeout_s=20)).alive
            tokens = observer.watch_liveliness(keys.sensor_token(FLEET, UAS, SID))
            counts = observer.subscribe(keys.sensor_counts(FLEET, UAS, SID), CountBatch)
            await asyncio.sleep(0.3)
            to_token, to_counts, to_gone = [], [], []
            for _ in range(plugs):
                start = time.perf_counter()
                emu.plug()
                assert (await tokens.get(timeout_s=5)).alive
                to_token.append(time.perf_counter() - start)
                await counts.get(timeout_s=5)
                to_counts.append(time.perf_counter() - start)
                await asyncio.sleep(0.5)
                start = time.perf_counter()
                emu.unplug()
                assert not (await tokens.get(timeout_s=5)).alive
                to_gone.append(time.perf_counter() - start)
                await asyncio.sleep(0.3)
                while counts.pending():
                    await counts.get(timeout_s=1)
            stream = await _stream(observer, emu, stream_cps)
            anchor_up, anchor_down = await token_anchor(
                observer, router, f"rs/{FLEET}/uas/{UAS}/sensor/anchor", plugs
            )
        finally:
            emu.unplug()
            service.send_signal(signal.SIGTERM)
            code = service.wait(timeout=10)
            observer.close()
            router_session.close()
            log.close()
    counts_ms, gone_ms = ms(to_counts), ms(to_gone)
    up_ms, down_ms = ms(anchor_up), ms(anchor_down)
    return {
        "bench": "czt_service",
        "plugs": plugs,
        "rate_cps": rate_cps,
        "window_s": 0.1,
        "plug_to_token_ms_p50": ms(to_token)["p50"],
        "plug_to_counts_ms_p50": counts_ms["p50"],
        "plug_to_counts_ms_max": counts_ms["max"],
        "unplug_to_token_gone_ms_p50": gone_ms["p50"],
        "unplug_to_token_gone_ms_max": gone_ms["max"],
        "anchor_token_declare_seen_ms_p50": up_ms["p50"],
        "anchor_token_undeclare_seen_ms_p50": down_ms["p50"],
        "ratio_unplug_to_anchor_undeclare": round(gone_ms["p50"] / max(down_ms["p50"], 1e-3), 2),
        **stream,
        "service_exit_code": code,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--plugs", type=int, default=7, help="plug/unplug cycles (7)")
    parser.add_argument("--rate-cps", type=float, default=2000.0, help="source rate (2000)")
    parser.add_argument(
        "--stream-cps", type=float, default=50_000.0, help="rate of the streaming phase (50 k)"
    )
    args = parser.parse_args()
    result = asyncio.run(_run(args.plugs, args.rate_cps, args.stream_cps))
    if args.json:
        print(json.dumps(result))
    else:
        for name, value in result.items():
            print(f"{name:40s} {value}")


if __name__ == "__main__":
    main()
