"""`radswarm fleet up`: start a fleet file's processes (all of them, or one host's part).

Each part is the same set of processes the demo starts — the ground router, ground station and
brain; per drone its router, sensor services, fusion and agent — with the endpoints and devices
the fleet file names. It runs until SIGTERM/SIGINT, then stops in the order that loses nothing
(commands, sensors, ground station, fusion, routers). A child that dies is reported and the
fleet is stopped (under systemd, deploy/ restarts units one by one instead).
"""

from __future__ import annotations

import asyncio
import contextlib
import signal
import sys
from pathlib import Path

from services.fleet.fleetfile import DroneSpec, FleetFile, local_endpoint
from services.fleet.processes import ProcessGroup, radswarm


def plan(fleet: FleetFile, base: Path, only: str | None) -> list[tuple[str, list[str]]]:
    """(name, argv) of every process of the selected part, in start order."""
    procs: list[tuple[str, list[str]]] = []
    f = fleet.fleet
    if only in (None, "ground"):
        args = ["router"]
        for endpoint in fleet.ground.listen:
            args += ["--listen", endpoint]
        procs.append(("router-ground", radswarm(*args)))
        ground = local_endpoint(fleet.ground.listen)
        if fleet.ground.ground_station:
            mission = str(base / fleet.mission)
            out = str(base / fleet.ground.out)
            procs.append(
                ("ground-station", radswarm("ground", "--fleet", f, "--router", ground,
                                            "--mission", mission, "--out", out))
            )  # fmt: skip
        if fleet.ground.brain:
            procs.append(
                ("brain", radswarm("swarm", "--fleet", f, "--router", ground,
                                   "--estimator", fleet.ground.estimator))
            )  # fmt: skip
    for drone in fleet.drones:
        if only in (None, drone.uas):
            procs += _drone(f, drone, base)
    if only not in (None, "ground") and not any(d.uas == only for d in fleet.drones):
        raise ValueError(f"--only {only!r}: not 'ground' nor a UAS of the fleet file")
    return procs


def _drone(fleet: str, drone: DroneSpec, base: Path) -> list[tuple[str, list[str]]]:
    uas = drone.uas
    args = ["router", "--connect", drone.ground]
    for endpoint in drone.listen:
        args += ["--listen", endpoint]
    procs = [(f"router-{uas}", radswarm(*args))]
    common = ["--uas", uas, "--fleet", fleet, "--router", local_endpoint(drone.listen)]
    for kind in drone.sensors:
        devices = [] if drone.devices == "udev" else ["--devices", str(base / drone.devices)]
        procs.append((f"{uas}-sensor-{kind}", radswarm("sensor", kind, *common, *devices)))
    procs.append((f"{uas}-fusion", radswarm("fusion", *common, "--nav", drone.nav)))
    procs.append((f"{uas}-agent", radswarm("agent", *common, "--autopilot", drone.autopilot)))
    return procs


async def run_fleet(fleet: FleetFile, base: Path, only: str | None, log_dir: Path) -> int:
    group = ProcessGroup(log_dir)
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for signum in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(signum, stop.set)
    code = 0
    try:
        for name, argv in plan(fleet, base, only):
            group.start(name, argv)
            if name.startswith("router"):
                await group.children[-1].wait_for_log("router up")
        print(f"radswarm fleet: {len(group.children)} processes up; logs in {log_dir}", flush=True)
        while not stop.is_set():
            dead = group.failed()
            if dead:
                names = ", ".join(f"{c.name} (exit {c.exit_code()})" for c in dead)
                print(f"radswarm fleet: stopping, a process ended: {names}", file=sys.stderr)
                code = 1
                break
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(stop.wait(), 0.5)
    finally:
        await group.shutdown()
    return code
