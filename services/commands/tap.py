"""`radswarm tap`: print every sample on a key expression as one JSON line."""

from __future__ import annotations

import argparse

from shared.cli_args import add_pki_arguments, endpoint, positive_int


def register(subparsers: argparse._SubParsersAction) -> None:
    from shared.mesh.profiles import DEFAULT_ROUTER

    parser = subparsers.add_parser(
        "tap",
        help="print every sample on a key expression as JSON lines",
        description=(
            "Subscribe to KEYEXPR (e.g. 'rs/demo/uas/*/fused' or 'rs/**') and print each sample "
            'as one JSON line {"key", "message"}; a payload that does not decode prints '
            '{"key", "error", "payload_bytes"} instead, and tapping goes on.'
        ),
    )
    parser.add_argument("keyexpr", metavar="KEYEXPR")
    parser.add_argument("--router", type=endpoint, default=DEFAULT_ROUTER, metavar="ENDPOINT")
    add_pki_arguments(parser)
    parser.add_argument("--count", type=positive_int, metavar="N", help="stop after N samples")
    parser.add_argument(
        "--timeout", type=float, metavar="S", help="stop after S seconds (exit 0 either way)"
    )
    parser.set_defaults(handler=main)


def main(args: argparse.Namespace) -> int:
    import json
    import queue
    import sys
    import time

    import msgspec
    import zenoh

    from shared.mesh.codec import ANY_DECODER, DecodeError
    from shared.mesh.secure import service_config_factory
    from shared.pki import PkiError

    try:
        key_expr = zenoh.KeyExpr(args.keyexpr)
    except zenoh.ZError as error:
        print(f"radswarm tap: invalid key expression {args.keyexpr!r}: {error}", file=sys.stderr)
        return 2
    try:
        session = zenoh.open(service_config_factory(args.router)())
    except (zenoh.ZError, PkiError) as error:
        print(f"radswarm tap: cannot reach router {args.router}: {error}", file=sys.stderr)
        return 2
    lines: queue.Queue[str] = queue.Queue()

    def on_sample(sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)
        payload = sample.payload.to_bytes()
        try:
            message = msgspec.to_builtins(ANY_DECODER.decode(payload))
            lines.put(json.dumps({"key": key, "message": message}))
        except DecodeError as error:
            lines.put(json.dumps({"key": key, "error": str(error), "payload_bytes": len(payload)}))

    subscriber = session.declare_subscriber(key_expr, on_sample)
    deadline = time.monotonic() + args.timeout if args.timeout else None
    printed = 0
    try:
        while args.count is None or printed < args.count:
            remaining = None if deadline is None else deadline - time.monotonic()
            if remaining is not None and remaining <= 0:
                break
            try:
                line = lines.get(timeout=0.2 if remaining is None else min(0.2, remaining))
            except queue.Empty:
                continue
            print(line, flush=True)
            printed += 1
    except (KeyboardInterrupt, BrokenPipeError):
        pass
    finally:
        subscriber.undeclare()
        session.close()
    return 0
