"""`radswarm sim world`: the emulated drones, devices and radiation field of the laptop fleet.

Flags: services/commands/sim.py; settings: `WorldConfig`.
"""

from __future__ import annotations

import asyncio
import signal
from pathlib import Path

from services.sim.config import WorldConfig


def run(config: WorldConfig) -> int:
    """Build the world and run it until SIGTERM/SIGINT; 2 on a bad scenario."""
    import sys

    from services.sim.world import World
    from shared.geo import Datum
    from shared.log import setup_logging
    from shared.mesh.runtime import run_event_loop
    from shared.scenario import ScenarioError, build_field, load_scenario

    setup_logging("world", level=config.log_level)
    try:
        scenario, base_dir = load_scenario(config.scenario)
        gamma_field = build_field(scenario, base_dir)
        n = config.drones or scenario.swarm.n_uas
        if not 1 <= n <= 64:
            raise ScenarioError(f"--drones {n}: must be 1..64")
        world = World(
            scenario,
            gamma_field,
            Path(config.run_dir),
            n,
            Datum(*config.datum),
            seed=scenario.seed if config.seed is None else config.seed,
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
