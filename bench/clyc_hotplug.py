"""CLYC service benchmark: plug → token → first counts, unplug → token gone, over a real router.

The service runs as its own process (`python -m services sensor clyc --devices DIR`); a pty
emulated eMorpho is plugged (descriptor written) and unplugged (descriptor removed, pty gone)
`--plugs` times, and an observer session in this process timestamps the sensor token and the
first `counts` sample. Anchor, measured in the same run through the same router: a bare
liveliness token declared / undeclared by a second session of this process and seen by the
observer (the mesh's own floor for "token seen"). Medians (p50) and maxima.

    /work/venv/bin/python bench/clyc_hotplug.py [--json] [--plugs N]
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

from services.sim.emulators.emorpho import EmulatedEmorpho, PtyEmorpho
from shared import keys
from shared.device_events import DeviceDescriptor, remove_descriptor, write_descriptor
from shared.devices.emorpho.protocol import USB_PID, USB_VID
from shared.mesh.profiles import client_config, router_locators, test_router_config
from shared.mesh.runtime import ServiceIdentity, ServiceRuntime
from shared.messages import CountBatch

REPO = Path(__file__).resolve().parents[1]
FLEET, UAS, SERIAL = "bench", "u1", "B1"
SID = f"clyc-{SERIAL}"


async def _run(plugs: int) -> dict[str, object]:
    router_session = zenoh.open(test_router_config())
    router = router_locators(router_session)[0]
    with tempfile.TemporaryDirectory(prefix="clyc-bench-") as tmp:
        devices = Path(tmp) / "dev"
        log = (Path(tmp) / "service.log").open("wb")
        service = subprocess.Popen(
            [
                sys.executable, "-m", "services", "sensor", "clyc", "--uas", UAS,
                "--fleet", FLEET, "--router", router, "--devices", str(devices),
                "--log-level", "warning",
            ],
            cwd=REPO, env={**os.environ, "PYTHONPATH": str(REPO)}, stdout=log,
            stderr=subprocess.STDOUT,
        )  # fmt: skip
        loop = asyncio.get_running_loop()
        observer = ServiceRuntime(
            ServiceIdentity("bench", FLEET), zenoh.open(client_config(router)), loop
        )
        try:
            svc = observer.watch_liveliness(keys.service_token(FLEET, UAS, "sensor-clyc"))
            assert (await svc.get(timeout_s=20)).alive
            tokens = observer.watch_liveliness(keys.sensor_token(FLEET, UAS, SID))
            counts = observer.subscribe(keys.sensor_counts(FLEET, UAS, SID), CountBatch)
            await asyncio.sleep(0.3)
            to_token, to_counts, to_gone = [], [], []
            for i in range(plugs):
                emu = PtyEmorpho(EmulatedEmorpho(serial=SERIAL, seed=i))
                emu.set_rates(20_000.0, 1_000.0)
                emu.start()
                descriptor = DeviceDescriptor(
                    devnode=emu.path, subsystem="tty", vendor_id=USB_VID, product_id=USB_PID,
                    serial=SERIAL,
                )  # fmt: skip
                start = time.perf_counter()
                write_descriptor(devices, "emorpho", descriptor)
                assert (await tokens.get(timeout_s=5)).alive
                to_token.append(time.perf_counter() - start)
                await counts.get(timeout_s=5)
                to_counts.append(time.perf_counter() - start)
                await asyncio.sleep(0.5)
                start = time.perf_counter()
                remove_descriptor(devices, "emorpho")
                emu.vanish()
                assert not (await tokens.get(timeout_s=5)).alive
                to_gone.append(time.perf_counter() - start)
                await asyncio.sleep(0.3)
                while counts.pending():
                    await counts.get(timeout_s=1)
            anchor_up, anchor_down = await token_anchor(
                observer, router, f"rs/{FLEET}/uas/{UAS}/sensor/anchor", plugs
            )
        finally:
            service.send_signal(signal.SIGTERM)
            code = service.wait(timeout=10)
            observer.close()
            router_session.close()
            log.close()
    token_ms, counts_ms, gone_ms = ms(to_token), ms(to_counts), ms(to_gone)
    up_ms, down_ms = ms(anchor_up), ms(anchor_down)
    return {
        "bench": "clyc_hotplug",
        "plugs": plugs,
        "gamma_cps": 20_000.0,
        "neutron_cps": 1_000.0,
        "window_s": 0.1,
        "plug_to_token_ms_p50": token_ms["p50"],
        "plug_to_token_ms_max": token_ms["max"],
        "plug_to_counts_ms_p50": counts_ms["p50"],
        "plug_to_counts_ms_max": counts_ms["max"],
        "unplug_to_token_gone_ms_p50": gone_ms["p50"],
        "unplug_to_token_gone_ms_max": gone_ms["max"],
        "anchor_token_declare_seen_ms_p50": up_ms["p50"],
        "anchor_token_undeclare_seen_ms_p50": down_ms["p50"],
        "ratio_unplug_to_anchor_undeclare": round(gone_ms["p50"] / max(down_ms["p50"], 1e-3), 2),
        "service_exit_code": code,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--plugs", type=int, default=7, help="plug/unplug cycles (7)")
    args = parser.parse_args()
    result = asyncio.run(_run(args.plugs))
    if args.json:
        print(json.dumps(result))
    else:
        for name, value in result.items():
            print(f"{name:40s} {value}")


if __name__ == "__main__":
    main()
