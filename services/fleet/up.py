"""`radswarm fleet up`: start a fleet file's processes (all of them, or one host's part).

Each part is the same set of processes the demo starts — the ground router, ground station and
brain; per drone its router, sensor services, fusion and agent — with the endpoints and devices
the fleet file names. It runs until SIGTERM/SIGINT, then stops in the order that loses nothing
(commands, sensors, ground station, fusion, routers). A child that exits is restarted after a
backoff, as the deploy units are under systemd (`ProcessGroup.supervise`); one that is given
up (start limit, or exit code 2: its configuration is wrong) stops the fleet with exit code 1.

With the fleet file's `pki` (the default profile) every router gets `--pki DIR --role ROLE
--id ID --fleet F` and every service `--pki DIR --identity ROLE-ID`: ground-{ground.id} for
the ground router and station, brain-{ground.brain_id}, drone-{uas} for a drone's router and
onboard services (the identities of docs/security.md).
"""

from __future__ import annotations

import asyncio
import contextlib
import datetime as dt
import signal
import sys
import time
from pathlib import Path

from services.fleet.fleetfile import (
    DroneSpec,
    FleetFile,
    fleet_problems,
    local_endpoint,
    missing_certificates,
)
from services.fleet.processes import ProcessGroup, radswarm


class _Pki:
    """The secure-profile flags of one fleet file (none for an insecure one)."""

    def __init__(self, fleet: FleetFile, base: Path) -> None:
        self.fleet = fleet.fleet
        self.dir = str(base / fleet.pki) if fleet.pki else ""

    def router(self, role: str, ident: str) -> list[str]:
        if not self.dir:
            return []
        return ["--pki", self.dir, "--role", role, "--id", ident, "--fleet", self.fleet]

    def service(self, role: str, ident: str) -> list[str]:
        return ["--pki", self.dir, "--identity", f"{role}-{ident}"] if self.dir else []


def plan(fleet: FleetFile, base: Path, only: str | None) -> list[tuple[str, list[str]]]:
    """(name, argv) of every process of the selected part, in start order."""
    procs: list[tuple[str, list[str]]] = []
    f = fleet.fleet
    pki = _Pki(fleet, base)
    g = fleet.ground
    if only in (None, "ground"):
        args = ["router"]
        for endpoint in g.listen or []:
            args += ["--listen", endpoint]
        procs.append(("router-ground", radswarm(*args, *pki.router("ground", g.id))))
        ground = local_endpoint(g.listen)
        if g.ground_station:
            mission = str(base / fleet.mission)
            out = str(base / g.out)
            procs.append(
                ("ground-station", radswarm("ground", "--fleet", f, "--router", ground,
                                            "--mission", mission, "--out", out,
                                            *pki.service("ground", g.id)))
            )  # fmt: skip
        if g.brain:
            procs.append(
                ("brain", radswarm("swarm", "--fleet", f, "--router", ground, "--id", g.brain_id,
                                   "--estimator", g.estimator,
                                   *pki.service("brain", g.brain_id)))
            )  # fmt: skip
    for drone in fleet.drones:
        if only in (None, drone.uas):
            procs += _drone(f, drone, base, pki)
    if only not in (None, "ground") and not any(d.uas == only for d in fleet.drones):
        raise ValueError(f"--only {only!r}: not 'ground' nor a UAS of the fleet file")
    return procs


def _drone(fleet: str, drone: DroneSpec, base: Path, pki: _Pki) -> list[tuple[str, list[str]]]:
    uas = drone.uas
    args = ["router", "--connect", drone.ground]
    for endpoint in drone.listen or []:
        args += ["--listen", endpoint]
    procs = [(f"router-{uas}", radswarm(*args, *pki.router("drone", uas)))]
    common = ["--uas", uas, "--fleet", fleet, "--router", local_endpoint(drone.listen),
              *pki.service("drone", uas)]  # fmt: skip
    for kind in drone.sensors:
        devices = [] if drone.devices == "udev" else ["--devices", str(base / drone.devices)]
        procs.append((f"{uas}-sensor-{kind}", radswarm("sensor", kind, *common, *devices)))
    procs.append((f"{uas}-fusion", radswarm("fusion", *common, "--nav", drone.nav)))
    procs.append((f"{uas}-agent", radswarm("agent", *common, "--autopilot", drone.autopilot)))
    return procs


async def run_fleet(fleet: FleetFile, base: Path, only: str | None, log_dir: Path) -> int:
    """Start the part, wait for a signal, stop it; the exit code (2: the fleet file does not
    hold together or a certificate the part needs is missing or unusable, nothing started)."""
    problems = fleet_problems(fleet, base, only)
    problems += missing_certificates(fleet, base, only, now=dt.datetime.now(dt.UTC))
    if problems:
        print(f"radswarm fleet up: {len(problems)} problem(s), nothing started:",
              *(f"  {problem}" for problem in problems), sep="\n", file=sys.stderr)  # fmt: skip
        return 2
    if fleet.insecure:
        print(
            "radswarm fleet: INSECURE (insecure = true): plain tcp, no access control, commands "
            "and missions unsigned: anyone who reaches a router can command the fleet",
            file=sys.stderr,
            flush=True,
        )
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
            supervision = group.supervise(time.monotonic())
            for line in supervision.lines:
                print(f"radswarm fleet: {line}", file=sys.stderr, flush=True)
            if supervision.given_up:
                names = ", ".join(c.name for c in supervision.given_up)
                print(f"radswarm fleet: stopping, given up: {names}", file=sys.stderr)
                code = 1
                break
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(stop.wait(), 0.5)
    finally:
        await group.shutdown()
    return code
