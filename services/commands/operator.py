"""`radswarm operator add|remove|list`: the people who may use the ground station's console."""

from __future__ import annotations

import argparse
from pathlib import Path

DEFAULT_FILE = "/etc/radswarm/operators.json"
ENV_FILE = "RADSWARM_OPERATORS"


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "operator",
        help="add, remove or list the console's operators (scrypt-hashed passwords)",
        description=(
            "Operators of the ground station's console, in an operators file (mode 0600) that "
            "`radswarm ground --operators FILE` reads. Only an scrypt hash of each password is "
            f"stored. The file defaults to ${ENV_FILE} or {DEFAULT_FILE}."
        ),
    )
    verbs = parser.add_subparsers(dest="operator_verb", metavar="ACTION", required=True)
    add = verbs.add_parser("add", help="add an operator (the password is asked for)")
    add.add_argument("name", metavar="NAME")
    add.add_argument("--role", required=True, choices=["viewer", "operator"],
                     help="viewer: watches; operator: also commands the mission")  # fmt: skip
    add.add_argument("--replace", action="store_true", help="change an existing operator")
    add.add_argument(
        "--password-stdin", action="store_true",
        help="read the password from the first line of stdin (scripts) instead of asking",
    )  # fmt: skip
    remove = verbs.add_parser("remove", help="remove an operator")
    remove.add_argument("name", metavar="NAME")
    verbs.add_parser("list", help="list operators and roles")
    for sub in (add, remove, verbs.choices["list"]):
        sub.add_argument("--file", type=Path, metavar="FILE", help="the operators file")
    parser.set_defaults(handler=main)


def main(args: argparse.Namespace) -> int:
    import os
    import sys

    from services.ground_station.console.operators import OperatorError, OperatorStore

    path = args.file or Path(os.environ.get(ENV_FILE) or DEFAULT_FILE)
    try:
        store = OperatorStore.load(path) if path.exists() else OperatorStore()
        if args.operator_verb == "list":
            for operator in sorted(store.operators.values(), key=lambda o: o.name):
                print(f"{operator.name}\t{operator.role}")
            return 0
        if args.operator_verb == "remove":
            store.remove(args.name)
        else:
            store.add(args.name, args.role, _password(args.password_stdin), replace=args.replace)
        store.save(path)
    except (OperatorError, OSError) as error:
        print(f"radswarm operator: {error}", file=sys.stderr)
        return 2
    print(f"radswarm operator: {args.operator_verb} {args.name}: {path}")
    return 0


def _password(from_stdin: bool) -> str:
    import getpass
    import sys

    from services.ground_station.console.operators import OperatorError

    if from_stdin:
        return sys.stdin.readline().rstrip("\r\n")
    first = getpass.getpass("password: ")
    if getpass.getpass("again: ") != first:
        raise OperatorError("the passwords differ")
    return first
