"""`radswarm preflight`: every drone's go / no-go checks, from its `uas/{u}/preflight` queryable.

Exit code 0 only when every check of every drone is go; 1 when a drone is no-go or did not
answer; 3 when the worst is a warning; 2 when the router cannot be reached.
"""

from __future__ import annotations

import argparse

from shared.cli_args import add_pki_arguments, endpoint, identifier

EXIT_GO, EXIT_NO_GO, EXIT_UNREACHABLE, EXIT_WARN = 0, 1, 2, 3


def register(subparsers: argparse._SubParsersAction) -> None:
    from shared.mesh.profiles import DEFAULT_ROUTER

    parser = subparsers.add_parser(
        "preflight",
        help="ask every drone (or --uas ones) for its go / no-go checks",
        description=(
            "Query rs/FLEET/uas/UAS/preflight of each drone (the drones alive, or each --uas) "
            "and print its checks: services, sensors, nav fix, clock, autopilot, battery, "
            "home in the geofence, certificate, disk, round trip to the ground. Exit code 0 "
            "only when every check is go; 1 on a no-go or a drone that does not answer; 3 "
            "when the worst is a warning; 2 when the router cannot be reached."
        ),
    )
    parser.add_argument(
        "--uas", action="append", type=identifier, metavar="ID",
        help="this drone (repeat); default: every drone whose agent is alive",
    )  # fmt: skip
    parser.add_argument("--fleet", default="default", type=identifier, metavar="F")
    parser.add_argument("--router", type=endpoint, default=DEFAULT_ROUTER, metavar="ENDPOINT")
    add_pki_arguments(parser)
    parser.add_argument("--timeout", type=float, default=3.0, metavar="S", help="query timeout")
    parser.add_argument("--json", action="store_true", help="one JSON object per drone and line")
    parser.set_defaults(handler=main)


def main(args: argparse.Namespace) -> int:
    import json
    import sys

    import msgspec
    import zenoh

    from shared import keys
    from shared.mesh.codec import Codec, DecodeError
    from shared.mesh.secure import service_config_factory
    from shared.messages import Preflight
    from shared.pki import PkiError

    try:
        session = zenoh.open(service_config_factory(args.router)())
    except (zenoh.ZError, PkiError) as error:
        print(f"radswarm preflight: cannot reach router {args.router}: {error}", file=sys.stderr)
        return EXIT_UNREACHABLE
    codec = Codec(Preflight)
    answers: dict[str, Preflight] = {}
    errors: dict[str, str] = {}
    try:
        drones = list(args.uas or [])
        if not drones:
            alive = session.liveliness().get(
                keys.uas_alive(args.fleet, keys.ANY), timeout=args.timeout
            )
            drones = sorted(
                {keys.parse_key(str(r.ok.key_expr)).uas for r in alive if r.ok is not None}
            )
        for uas in drones:
            for reply in session.get(keys.preflight(args.fleet, uas), timeout=args.timeout):
                if reply.ok is None:
                    errors[uas] = f"error reply: {reply.err.payload.to_string()}"
                    continue
                try:
                    answers[uas] = codec.decode(reply.ok.payload.to_bytes())
                except DecodeError as error:
                    errors[uas] = f"undecodable answer: {error}"
    finally:
        session.close()
    if not drones:
        print(f"radswarm preflight: no drone of fleet {args.fleet} is alive", file=sys.stderr)
        return EXIT_NO_GO
    worst = EXIT_GO
    for uas in drones:
        answer = answers.get(uas)
        if answer is None:
            reason = errors.get(uas, f"no answer in {args.timeout:g} s")
            worst = EXIT_NO_GO
            if args.json:
                print(json.dumps({"uas_id": uas, "verdict": "no-go", "error": reason}))
            else:
                print(f"{uas}  NO-GO  {reason}")
            continue
        if answer.verdict == "no-go" or any(c.verdict == "no-go" for c in answer.checks):
            worst = EXIT_NO_GO
        elif answer.verdict == "warn" and worst == EXIT_GO:
            worst = EXIT_WARN
        if args.json:
            print(json.dumps(msgspec.to_builtins(answer), ensure_ascii=False))
            continue
        print(f"{uas}  {answer.verdict.upper()}")
        width = max((len(c.name) for c in answer.checks), default=0)
        for check in answer.checks:
            print(f"  {check.name:<{width}}  {check.verdict:<5}  {check.reason}")
    return worst
