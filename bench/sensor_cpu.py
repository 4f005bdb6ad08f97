"""Steady-state CPU of the two sensor services at demo field rates, against an idle service.

One drone's sensors, as in `radswarm demo`: the world's emulated GR1 (20 ms report tick,
Cs-137 at `--czt-cps` over 2 cps of continuum) and eMorpho (the world's scene, 50 ms event
steps, `--clyc-gamma-cps` / `--clyc-neutron-cps`) run in this process; `sensor czt` and
`sensor clyc` run as their own processes on a router in this process, exactly as the demo
starts them (`--devices DIR`). The anchor, measured in the same run: an idle radswarm service
process (`shared.mesh.runtime.serve` with nothing to do: liveliness, health, loop-lag meter).

After both sensors' first counts and `--warmup-s`, the CPU of every process (utime + stime
from `/proc/PID/stat`) is read over `--runs` consecutive intervals of `--seconds`; the
medians, the ratio to the anchor, the count-batch rate each sensor delivered in the
intervals (10 Hz expected: no data may be dropped to save CPU), the main thread's share and
the load average are reported.

    python bench/sensor_cpu.py [--json] [--runs 3] [--seconds 20]
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import zenoh

from services.sim.emulators.emorpho import EmulatedEmorpho, PtyEmorpho
from services.sim.emulators.gr1 import EmulatedGR1
from services.sim.gamma_response import Background
from services.sim.world import CLYC_POLL_S, CLYC_SCENE, CLYC_STEP_NS, GR1_TICK_S
from shared import keys
from shared.device_events import DeviceDescriptor, remove_descriptor, write_descriptor
from shared.devices.emorpho.protocol import USB_PID, USB_VID
from shared.mesh.profiles import client_config, router_locators, test_router_config
from shared.mesh.runtime import ServiceIdentity, ServiceRuntime
from shared.messages import CountBatch

REPO = Path(__file__).resolve().parents[1]
FLEET, UAS = "cpubench", "u1"
CZT_SERIAL, CLYC_SERIAL = "GR1A-0001", "EMO-0001"
TICKS_S = os.sysconf("SC_CLK_TCK")
IDLE_SERVICE = """
import sys
from shared.mesh.runtime import ServiceIdentity, run_event_loop, serve
import asyncio

async def run(runtime):
    await asyncio.Event().wait()

sys.exit(run_event_loop(serve(ServiceIdentity("idle", sys.argv[1], sys.argv[2]), run,
                              router=sys.argv[3])))
"""


def cpu_ticks(pid: int) -> int:
    """utime + stime of a process (all its threads), in clock ticks."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return int(fields[11]) + int(fields[12])


def thread_ticks(pid: int) -> dict[str, int]:
    """utime + stime per thread name ("main" for the main thread), in clock ticks."""
    out: dict[str, int] = {}
    for task in Path(f"/proc/{pid}/task").iterdir():
        try:
            stat = (task / "stat").read_text()
        except FileNotFoundError:
            continue
        name = "main" if task.name == str(pid) else stat.split("(", 1)[1].rsplit(")", 1)[0]
        fields = stat.rsplit(")", 1)[1].split()
        out[name] = out.get(name, 0) + int(fields[11]) + int(fields[12])
    return out


def _spawn(args: list[str], log: Path) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, *args],
        cwd=REPO,
        env={**os.environ, "PYTHONPATH": str(REPO)},
        stdout=log.open("wb"),
        stderr=subprocess.STDOUT,
    )


async def _count(sub, counter: list[int]) -> None:
    async for _ in sub:
        counter[0] += 1


async def _run(args: argparse.Namespace) -> dict[str, object]:
    router_session = zenoh.open(test_router_config())
    router = router_locators(router_session)[0]
    procs: dict[str, subprocess.Popen] = {}
    with tempfile.TemporaryDirectory(prefix="sensor-cpu-") as tmp:
        devices = Path(tmp) / "devices"
        devices.mkdir()
        common = ["--uas", UAS, "--fleet", FLEET, "--router", router, "--log-level", "warning"]
        for kind in args.sensors:
            procs[kind] = _spawn(
                ["-m", "services", "sensor", kind, *common, "--devices", str(devices)],
                Path(tmp) / f"{kind}.log",
            )
        procs["idle"] = _spawn(["-c", IDLE_SERVICE, FLEET, UAS, router], Path(tmp) / "idle.log")
        loop = asyncio.get_running_loop()
        observer = ServiceRuntime(
            ServiceIdentity("bench", FLEET), zenoh.open(client_config(router)), loop
        )
        czt = EmulatedGR1(
            CZT_SERIAL, device_dir=devices, socket_dir=tmp, seed=11, tick_s=GR1_TICK_S
        )
        czt.set_rates(
            source_cps=args.czt_cps,
            background=Background(continuum_cps=2.0, k40_incident_cps=0.0),
        )
        clyc = PtyEmorpho(
            EmulatedEmorpho(CLYC_SCENE, serial=CLYC_SERIAL, seed=21, min_advance_ns=CLYC_STEP_NS),
            poll_s=CLYC_POLL_S,
        )
        clyc.set_rates(args.clyc_gamma_cps, args.clyc_neutron_cps)
        counters = {kind: [0] for kind in args.sensors}
        tasks = []
        try:
            for kind, name in (("czt", "sensor-czt"), ("clyc", "sensor-clyc")):
                if kind in args.sensors:
                    svc = observer.watch_liveliness(keys.service_token(FLEET, UAS, name))
                    assert (await svc.get(timeout_s=30)).alive, f"{name} did not come up"
            sid = {"czt": f"czt-{CZT_SERIAL}", "clyc": f"clyc-{CLYC_SERIAL}"}
            subs = {
                kind: observer.subscribe(keys.sensor_counts(FLEET, UAS, sid[kind]), CountBatch)
                for kind in args.sensors
            }
            if "czt" in args.sensors:
                czt.plug()
            if "clyc" in args.sensors:
                clyc.start()
                write_descriptor(
                    devices,
                    "clyc-" + CLYC_SERIAL,
                    DeviceDescriptor(
                        devnode=clyc.path,
                        subsystem="tty",
                        vendor_id=USB_VID,
                        product_id=USB_PID,
                        serial=CLYC_SERIAL,
                    ),
                )
            for sub in subs.values():
                await sub.get(timeout_s=15)
            tasks = [asyncio.create_task(_count(subs[k], counters[k])) for k in args.sensors]
            await asyncio.sleep(args.warmup_s)
            intervals: list[dict[str, object]] = []
            for _ in range(args.runs):
                load0 = os.getloadavg()[0]
                ticks0 = {k: cpu_ticks(p.pid) for k, p in procs.items()}
                threads0 = {k: thread_ticks(p.pid) for k, p in procs.items()}
                n0 = {k: c[0] for k, c in counters.items()}
                t0 = time.monotonic()
                await asyncio.sleep(args.seconds)
                wall = time.monotonic() - t0
                ticks1 = {k: cpu_ticks(p.pid) for k, p in procs.items()}
                threads1 = {k: thread_ticks(p.pid) for k, p in procs.items()}
                intervals.append(
                    {
                        "wall_s": round(wall, 2),
                        "load_avg_1m": [round(load0, 2), round(os.getloadavg()[0], 2)],
                        "cores": {
                            k: round((ticks1[k] - ticks0[k]) / TICKS_S / wall, 4) for k in procs
                        },
                        "main_thread_cores": {
                            k: round(
                                (threads1[k].get("main", 0) - threads0[k].get("main", 0))
                                / TICKS_S
                                / wall,
                                4,
                            )
                            for k in procs
                        },
                        "thread_cores": {
                            k: {
                                name: round((n - threads0[k].get(name, 0)) / TICKS_S / wall, 4)
                                for name, n in sorted(threads1[k].items())
                                if n - threads0[k].get(name, 0) > 0
                            }
                            for k in args.sensors
                        },
                        "counts_hz": {
                            k: round((counters[k][0] - n0[k]) / wall, 2) for k in args.sensors
                        },
                    }
                )
        finally:
            for task in tasks:
                task.cancel()
            czt.unplug()
            remove_descriptor(devices, "clyc-" + CLYC_SERIAL)
            clyc.close()
            for proc in procs.values():
                proc.send_signal(signal.SIGTERM)
            codes = {k: p.wait(timeout=15) for k, p in procs.items()}
            observer.close()
            router_session.close()

    def median(kind: str, field: str = "cores") -> float:
        return round(statistics.median(i[field][kind] for i in intervals), 4)

    anchor = median("idle")
    result: dict[str, object] = {
        "bench": "sensor_cpu",
        "runs": args.runs,
        "seconds": args.seconds,
        "czt_cps": args.czt_cps,
        "clyc_gamma_cps": args.clyc_gamma_cps,
        "clyc_neutron_cps": args.clyc_neutron_cps,
        "anchor_idle_service_cores_p50": anchor,
    }
    for kind in args.sensors:
        cores = median(kind)
        result[f"{kind}_cores_p50"] = cores
        result[f"{kind}_main_thread_cores_p50"] = median(kind, "main_thread_cores")
        result[f"{kind}_ratio_to_anchor"] = round(cores / max(anchor, 1e-4), 2)
        result[f"{kind}_counts_hz_p50"] = round(
            statistics.median(i["counts_hz"][kind] for i in intervals), 2
        )
    result["intervals"] = intervals
    result["service_exit_codes"] = codes
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--runs", type=int, default=3, help="measurement intervals (3)")
    parser.add_argument("--seconds", type=float, default=20.0, help="interval length (20 s)")
    parser.add_argument("--warmup-s", type=float, default=8.0, help="after first counts (8 s)")
    parser.add_argument("--sensors", default="czt,clyc", help="comma-separated: czt, clyc (both)")
    parser.add_argument("--czt-cps", type=float, default=500.0, help="CZT source rate (500)")
    parser.add_argument("--clyc-gamma-cps", type=float, default=1500.0, help="(1500)")
    parser.add_argument("--clyc-neutron-cps", type=float, default=5.0, help="(5)")
    args = parser.parse_args()
    args.sensors = [s for s in args.sensors.split(",") if s]
    if not set(args.sensors) <= {"czt", "clyc"} or not args.sensors:
        parser.error("--sensors takes czt and/or clyc")
    result = asyncio.run(_run(args))
    if args.json:
        print(json.dumps(result))
    else:
        for name, value in result.items():
            print(f"{name:36s} {value}")


if __name__ == "__main__":
    main()
