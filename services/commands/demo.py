"""`radswarm demo`: the whole emulated fleet on one laptop, over the real mesh."""

from __future__ import annotations

import argparse
from pathlib import Path

from services.ground_station.dashboard.address import DEFAULT_DEMO_HTTP, http_address
from shared.cli_args import positive_int


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "demo",
        help="run the emulated fleet mapping a radiation contour, with its mission report",
        description=(
            "Start the ground router, the world (autopilot and device emulators), the ground "
            "station, the swarm brain, and per drone a router, the CZT and CLYC sensor "
            "services, fusion and the agent, as separate processes over Zenoh; follow the "
            "mission live; write the products to --out. With no arguments: three drones "
            "mapping a Cs-137 contour in about two minutes. Exit code 0 when the mission "
            "succeeded."
        ),
    )
    parser.add_argument("--scenario", type=Path, metavar="FILE", help="scenario TOML")
    parser.add_argument("--drones", type=positive_int, metavar="N", help="default: the scenario's")
    parser.add_argument("--duration", type=float, metavar="S", help="default: the scenario's")
    parser.add_argument("--out", type=Path, default=Path("out"), metavar="DIR")
    parser.add_argument("--seed", type=int, metavar="K", help="default: the scenario's seed")
    parser.add_argument("--fleet", default="demo", metavar="F")
    parser.add_argument("--no-live", action="store_true", help="plain progress lines, no table")
    security = parser.add_mutually_exclusive_group()
    security.add_argument(
        "--secure", action="store_true",
        help="the default: every link over mutual TLS with access control, commands and "
        "missions signed, from a fresh fleet PKI in OUT/run/pki (docs/security.md)",
    )  # fmt: skip
    security.add_argument(
        "--insecure", action="store_true",
        help="plain tcp, no access control, nothing signed: any local process can command "
        "the fleet (said on the terminal and the dashboard)",
    )  # fmt: skip
    parser.add_argument(
        "--http", type=http_address, default=argparse.SUPPRESS, metavar="HOST:PORT",
        help=f"serve the live dashboard here (default {DEFAULT_DEMO_HTTP}, or a free port when "
        "that one is taken; port 0: any free port; 'off': none); the URL is printed",
    )  # fmt: skip
    parser.add_argument(
        "--staged", action="store_true",
        help="the drones wait on the ground until the mission is started from the dashboard "
        "(or `radswarm mission start`)",
    )  # fmt: skip
    parser.add_argument(
        "--operators", type=Path, metavar="FILE",
        help="operators file for the dashboard's logins (radswarm operator add), besides the "
        "printed one-time login URL",
    )  # fmt: skip
    parser.set_defaults(handler=main)


def main(args: argparse.Namespace) -> int:
    import sys

    from services.fleet.demo import DemoOptions, run_demo
    from services.ground_station.dashboard.server import DashboardBindError, check_bindable
    from shared.ids import InvalidIdError, validate_id
    from shared.mesh.runtime import run_event_loop
    from shared.scenario import ScenarioError

    if args.duration is not None and not 0 < args.duration <= 86400:
        print("radswarm demo: --duration must be in (0, 86400] s", file=sys.stderr)
        return 2
    try:
        validate_id(args.fleet, "--fleet")
        http = _default_http() if not hasattr(args, "http") else args.http
        options = DemoOptions(
            scenario=args.scenario,
            drones=args.drones,
            duration_s=args.duration,
            out_dir=args.out,
            seed=args.seed,
            fleet=args.fleet,
            live=not args.no_live,
            http=http,
            secure=not args.insecure,
            staged=args.staged,
            operators=args.operators,
        )
        if http is not None:
            check_bindable(*http)  # before starting any process
        return run_event_loop(run_demo(options))
    except (ScenarioError, InvalidIdError, DashboardBindError) as error:
        print(f"radswarm demo: {error}", file=sys.stderr)
        return 2


def _default_http() -> tuple[str, int] | None:
    """The default dashboard address; a free port when the default one is taken, so that the
    first `radswarm demo` on a machine never fails because something else holds 8080."""
    import sys

    from services.ground_station.dashboard.server import DashboardBindError, check_bindable

    host_port = http_address(DEFAULT_DEMO_HTTP)
    assert host_port is not None
    try:
        check_bindable(*host_port)
    except DashboardBindError:
        print(
            f"radswarm demo: {DEFAULT_DEMO_HTTP} is taken; the dashboard gets a free port "
            "(its URL follows; choose one with --http HOST:PORT)",
            file=sys.stderr,
        )
        return host_port[0], 0
    return host_port
