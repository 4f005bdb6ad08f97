"""`radswarm sim world`: the emulated drones, devices and radiation field of the laptop fleet."""

from __future__ import annotations

import argparse
import asyncio
import signal
from pathlib import Path


def _datum(text: str) -> tuple[float, float, float]:
    try:
        lat, lon, alt = (float(part) for part in text.split(","))
    except ValueError as error:
        raise argparse.ArgumentTypeError(
            f"{text!r}: expected LAT,LON,ALT in degrees and m"
        ) from error
    if not (-90 <= lat <= 90 and -180 <= lon <= 180):
        raise argparse.ArgumentTypeError(f"{text!r}: latitude or longitude out of range")
    return lat, lon, alt


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from services.sim.world import DEFAULT_DATUM

    parser.add_argument("--scenario", required=True, metavar="FILE", help="scenario TOML")
    parser.add_argument("--run-dir", required=True, metavar="DIR", help="manifest, devices, truth")
    parser.add_argument("--drones", type=int, metavar="N", help="default: the scenario's n_uas")
    parser.add_argument(
        "--datum",
        type=_datum,
        default=DEFAULT_DATUM,
        metavar="LAT,LON,ALT",
        help="fleet datum (local ENU origin), WGS-84 degrees and ellipsoidal metres",
    )
    parser.add_argument("--seed", type=int, metavar="K", help="default: the scenario's seed")
    parser.add_argument("--log-level", default="info", choices=["debug", "info", "warning"])


def main(args: argparse.Namespace) -> int:
    import sys

    from services.sim.world import World
    from shared.geo import Datum
    from shared.log import setup_logging
    from shared.mesh.runtime import run_event_loop
    from shared.scenario import ScenarioError, build_field, load_scenario

    setup_logging("world", level=args.log_level)
    try:
        scenario, base_dir = load_scenario(args.scenario)
        gamma_field = build_field(scenario, base_dir)
        n = args.drones or scenario.swarm.n_uas
        if not 1 <= n <= 64:
            raise ScenarioError(f"--drones {n}: must be 1..64")
        world = World(
            scenario,
            gamma_field,
            Path(args.run_dir),
            n,
            Datum(*args.datum),
            seed=scenario.seed if args.seed is None else args.seed,
        )
    except (ScenarioError, ValueError) as error:
        print(f"radswarm sim world: {error}", file=sys.stderr)
        return 2
    world.build()
    return run_event_loop(_run(world))


async def _run(world: object) -> int:
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for signum in (signal.SIGTERM, signal.SIGINT):
        loop.add_signal_handler(signum, stop.set)
    await world.run(stop)  # type: ignore[attr-defined]
    return 0
