"""`radswarm mission start|pause|resume|abort|refine|refine-end`: mission control from a shell.

It uses the console's HTTP API (the path the dashboard's buttons take: same login, same
checks, the action recorded in mission.mcap with the operator's name), so the ground station
must serve its dashboard (`radswarm ground --http …`).
"""

from __future__ import annotations

import argparse
from pathlib import Path

DEFAULT_CONSOLE = "http://127.0.0.1:8080/"
ENV_OPERATOR = "RADSWARM_OPERATOR"
ENV_PASSWORD = "RADSWARM_PASSWORD"


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "mission",
        help="start, pause, resume, abort or refine the mission through the ground station's "
        "console",
        description=(
            "Log in to the ground station's console and run one mission-control action. "
            f"The operator is --operator (or ${ENV_OPERATOR}); the password is asked for, or "
            f"read from ${ENV_PASSWORD}."
        ),
    )
    verbs = parser.add_subparsers(dest="mission_verb", metavar="ACTION", required=True)
    start = verbs.add_parser("start", help="start the mission (optionally set from FILE first)")
    start.add_argument("file", nargs="?", type=Path, metavar="FILE", help="mission.toml")
    start.add_argument(
        "--override", default="", metavar="REASON",
        help="start although a drone's preflight is no-go or unknown, for this reason",
    )  # fmt: skip
    verbs.add_parser("pause", help="every drone holds where it is")
    verbs.add_parser("resume", help="go on with the mission after a pause")
    refine = verbs.add_parser(
        "refine", help="orbit a source estimate (default: the least certain one) for a leg"
    )
    refine.add_argument(
        "--target", type=_target, metavar="EAST,NORTH,RADIUS",
        help="orbit this point (local ENU m) at this radius instead of the least certain estimate",
    )  # fmt: skip
    refine.add_argument("--channel", metavar="NAME", help="the estimate's channel, for the record")
    verbs.add_parser("refine-end", help="end a refine leg: back to the plan's mode")
    abort = verbs.add_parser("abort", help="end the mission: land or return to launch")
    abort.add_argument(
        "--action", choices=["land", "rtl"],
        help="land, or return to launch (default: the mission's on_abort; with --uas: land)",
    )  # fmt: skip
    abort.add_argument(
        "--uas", action="append", default=[], metavar="ID",
        help="only this drone (repeatable): it lands or returns, the others fly on",
    )  # fmt: skip
    for sub in verbs.choices.values():
        sub.add_argument(
            "--console", default=DEFAULT_CONSOLE, metavar="URL",
            help=f"the ground station's dashboard (default {DEFAULT_CONSOLE})",
        )  # fmt: skip
        sub.add_argument("--operator", metavar="NAME", help=f"who acts (default ${ENV_OPERATOR})")
        sub.add_argument("--ca", type=Path, metavar="PEM",
                         help="trust this CA for HTTPS (the fleet's ca.pem)")  # fmt: skip
    parser.set_defaults(handler=main)


def main(args: argparse.Namespace) -> int:
    import json
    import os
    import sys

    from services.ground_station.console.client import ConsoleClient, ConsoleError
    from shared.config import ConfigError

    operator = args.operator or os.environ.get(ENV_OPERATOR)
    if not operator:
        print(f"radswarm mission: give --operator NAME (or ${ENV_OPERATOR})", file=sys.stderr)
        return 2
    try:
        requests = _requests(args)
        client = ConsoleClient(args.console, ca=args.ca)
        client.login(operator, os.environ.get(ENV_PASSWORD) or _ask(operator))
        for path, body in requests:
            print(json.dumps(client.post(path, body)["event"], sort_keys=True))
    except ConfigError as error:
        print(f"radswarm mission: {error}", file=sys.stderr)
        return 2
    except ConsoleError as error:
        print(f"radswarm mission: {error}", file=sys.stderr)
        return 1 if error.status else 2
    return 0


def _requests(args: argparse.Namespace) -> list[tuple[str, dict[str, object]]]:
    """The API calls for the action (a start from FILE sets the plan first)."""
    verb = args.mission_verb
    if verb == "start":
        calls: list[tuple[str, dict[str, object]]] = []
        if args.file is not None:
            calls.append(("api/mission", _plan(args.file)))
        calls.append(("api/mission/start", {"override_reason": args.override}))
        return calls
    if verb == "abort" and args.uas:
        kind = "return" if args.action == "rtl" else "land"
        return [(f"api/uas/{uas}/{kind}", {}) for uas in args.uas]
    if verb == "abort":
        return [("api/mission/abort", {"action": args.action} if args.action else {})]
    if verb == "refine":
        body: dict[str, object] = {}
        if args.target is not None:
            body = dict(zip(("east_m", "north_m", "radius_m"), args.target, strict=True))
        if args.channel:
            body["channel"] = args.channel
        return [("api/mission/refine", body)]
    if verb == "refine-end":
        return [("api/mission/refine_end", {})]
    return [(f"api/mission/{verb}", {})]


def _target(text: str) -> tuple[float, float, float]:
    """argparse type for `--target EAST,NORTH,RADIUS` (the console checks the values)."""
    parts = text.split(",")
    try:
        east, north, radius = (float(p) for p in parts)
    except ValueError:
        message = f"expected EAST,NORTH,RADIUS in metres, got {text!r}"
        raise argparse.ArgumentTypeError(message) from None
    return east, north, radius


def _plan(path: Path) -> dict[str, object]:
    """mission.toml as the console's edit body (validated here first, errors name the file)."""
    import msgspec

    from shared.mission import load_mission

    mission = load_mission(path)
    plan = msgspec.to_builtins(mission)
    for name in ("schema", "version", "t_ns", "seq", "fleet_id", "recalled", "issued_by"):
        plan.pop(name, None)
    for name in ("refine_east_m", "refine_north_m", "refine_radius_m", "refine_channel"):
        plan.pop(name, None)  # a refine leg's target, not the plan's
    return plan


def _ask(operator: str) -> str:
    import getpass

    return getpass.getpass(f"password for {operator}: ")
