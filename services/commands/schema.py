"""`radswarm schema`: the JSON Schema of every message on the mesh."""

from __future__ import annotations

import argparse


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "schema",
        help="print the JSON Schema of every mesh message",
        description=(
            "Print the JSON Schema (2020-12) of every message type. Payloads on the mesh are "
            "MessagePack maps with these fields; the 'schema' field names the type."
        ),
    )
    parser.set_defaults(handler=main)


def main(args: argparse.Namespace) -> int:
    import json

    from shared.messages import json_schemas

    print(json.dumps(json_schemas(), indent=2, sort_keys=True))
    return 0
