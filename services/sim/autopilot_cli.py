"""`radswarm sim autopilot`: one ArduPilot-Copter emulator (and optionally its RTK receiver).

    radswarm sim autopilot --sysid 2 --out 127.0.0.1:14552 --out 127.0.0.1:14562 \\
        --home 47.3977,8.5456,488 --bind 127.0.0.1:5762 --sbp 127.0.0.1:55555

Telemetry goes to every --out (UDP, the companion's `udpin:` ports) and to any peer that sends
us MAVLink (a client on `udpout:` to --bind). Prints one JSON line with the bound addresses once
it runs; stops on SIGINT/SIGTERM or after --duration seconds. Flags: services/commands/sim.py;
settings: `AutopilotConfig`.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import signal
import sys

from services.sim.config import AutopilotConfig


async def _run(config: AutopilotConfig) -> int:
    from services.sim.autopilot import AutopilotEmulator
    from services.sim.sbp_receiver import SbpReceiverEmulator

    emu = AutopilotEmulator(
        config.sysid,
        config.home,
        outs=list(config.out),
        bind=config.bind,
        seed=config.seed,
        rate_hz=config.rate_hz,
        geoid_undulation_m=config.geoid_undulation_m,
    )
    await emu.start()
    rx = None
    host, port = emu.local_address[:2]
    info: dict[str, object] = {"sysid": config.sysid, "mavlink": f"udpout:{host}:{port}"}
    try:
        if config.sbp is not None:

            def truth():
                n, e, d = emu.vel_ned
                return emu.true_position_geodetic(), (float(n), float(e), float(d))

            rx = SbpReceiverEmulator(truth, config.home, host=config.sbp[0], port=config.sbp[1])
            await rx.start()
            info["sbp"] = f"sbp+tcp:{config.sbp[0]}:{rx.port}"
        print(json.dumps(info), flush=True)
        stop = asyncio.Event()
        loop = asyncio.get_running_loop()
        for sig in (signal.SIGINT, signal.SIGTERM):
            loop.add_signal_handler(sig, stop.set)
        timeout = config.duration if config.duration > 0 else None
        with contextlib.suppress(TimeoutError):
            await asyncio.wait_for(stop.wait(), timeout)
    finally:
        if rx is not None:
            await rx.stop()
        await emu.stop()
    return 0


def run(config: AutopilotConfig) -> int:
    """Run the emulator; exit code 0 on a clean stop, 2 on a busy port."""
    from shared.mesh.runtime import run_event_loop

    try:
        return run_event_loop(_run(config))
    except OSError as exc:
        print(f"sim autopilot: cannot open a socket: {exc}", file=sys.stderr)
        return 2
