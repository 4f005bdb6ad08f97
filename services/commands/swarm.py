"""`radswarm swarm`: the swarm brain (gradient, heading PID, spin, slots) on the mesh."""

from __future__ import annotations

import argparse

from shared.cli_args import add_pki_arguments, endpoint, identifier


def register(subparsers: argparse._SubParsersAction) -> None:
    from shared.mesh.profiles import DEFAULT_ROUTER

    parser = subparsers.add_parser(
        "swarm",
        help="run the swarm brain: fused measurements in, formation commands out (10 Hz)",
        description=(
            "Follow the fleet's mission, track members from their agents' liveliness tokens, "
            "run the swarm controller at --rate-hz on each member's latest fused measurement "
            "and publish rs/F/swarm/cmd and rs/F/swarm/state."
        ),
    )
    parser.add_argument("--fleet", required=True, type=identifier, metavar="F")
    parser.add_argument("--router", type=endpoint, default=DEFAULT_ROUTER, metavar="ENDPOINT")
    add_pki_arguments(parser)
    parser.add_argument("--id", default="brain", type=identifier, help="this brain's id")
    parser.add_argument("--estimator", default="lsq", choices=["circle", "lsq", "kalman"])
    parser.add_argument("--sensor", default="czt", choices=["czt", "clyc"],
                        help="which sensor kind the swarm follows")  # fmt: skip
    parser.add_argument("--rate-hz", type=float, default=10.0, metavar="HZ")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="controller tuning override (see docs/swarm.md)")  # fmt: skip
    parser.add_argument("--log-level", default="info", choices=["debug", "info", "warning"])
    parser.set_defaults(handler=main)


def main(args: argparse.Namespace) -> int:
    import sys

    from services.swarm_ctrl.brain import Brain
    from shared.config import ConfigError, apply_overrides
    from shared.log import setup_logging
    from shared.mesh.runtime import ServiceIdentity, ServiceRuntime, run_event_loop, serve

    setup_logging("brain", level=args.log_level)
    if not 0.5 <= args.rate_hz <= 100:
        print("radswarm swarm: --rate-hz must be in [0.5, 100]", file=sys.stderr)
        return 2
    try:
        tuning = apply_overrides({}, args.set)
    except ConfigError as error:
        print(f"radswarm swarm: {error}", file=sys.stderr)
        return 2

    async def run(runtime: ServiceRuntime) -> None:
        brain = Brain(
            runtime, args.fleet, args.id, args.sensor, args.estimator, args.rate_hz, tuning
        )
        await brain.run()

    return run_event_loop(serve(ServiceIdentity(args.id, args.fleet), run, router=args.router))
