"""`radswarm pki`: the fleet's certificate authority and its identities' certificates."""

from __future__ import annotations

import argparse
from pathlib import Path

from shared.cli_args import identifier, positive_int


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "pki",
        help="create the fleet CA and issue certificates for the secure mesh",
        description=(
            "`pki init DIR --fleet F` writes the fleet CA (DIR/ca.pem, DIR/ca.key); `pki issue "
            "DIR --role drone|brain|ground|view --id ID` writes DIR/ROLE-ID.pem and "
            "DIR/ROLE-ID.key (certificate common name ROLE-ID, which the routers' access "
            "control matches; a view identity may only read). "
            "Keys are EC P-256, written 0600; nothing is overwritten without --force. "
            "See docs/security.md."
        ),
    )
    verbs = parser.add_subparsers(dest="pki_verb", metavar="ACTION")
    verbs.required = True
    init = verbs.add_parser("init", help="create the fleet CA")
    init.add_argument("dir", type=Path, metavar="DIR")
    init.add_argument("--fleet", required=True, type=identifier, metavar="F")
    init.add_argument("--days", type=positive_int, default=3650, help="validity (default 3650)")
    init.add_argument("--force", action="store_true", help="replace an existing CA")
    init.set_defaults(handler=_init)
    issue = verbs.add_parser("issue", help="issue an identity's certificate and key")
    issue.add_argument("dir", type=Path, metavar="DIR")
    issue.add_argument("--role", required=True, choices=["drone", "brain", "ground", "view"])
    issue.add_argument("--id", required=True, type=identifier, metavar="ID")
    issue.add_argument("--days", type=positive_int, default=365, help="validity (default 365)")
    issue.add_argument(
        "--san", action="append", default=[], metavar="HOST",
        help="extra subject alternative name (DNS name or IP address) for a router that "
        "clients reach by that name, repeatable; 127.0.0.1 and localhost are always included",
    )  # fmt: skip
    issue.add_argument("--force", action="store_true", help="re-issue an existing identity")
    issue.set_defaults(handler=_issue)


def _init(args: argparse.Namespace) -> int:
    import datetime as dt
    import sys

    from shared.pki import PkiError, init_ca

    try:
        path = init_ca(
            args.dir, args.fleet, now=dt.datetime.now(dt.UTC), valid_days=args.days,
            force=args.force,
        )  # fmt: skip
    except (PkiError, OSError) as error:
        print(f"radswarm pki init: {error}", file=sys.stderr)
        return 2
    print(f"fleet {args.fleet} CA: {path} (keep {path.with_suffix('.key')} offline)")
    return 0


def _issue(args: argparse.Namespace) -> int:
    import datetime as dt
    import sys

    from shared.pki import PkiError, issue

    try:
        identity = issue(
            args.dir, args.role, args.id, now=dt.datetime.now(dt.UTC), valid_days=args.days,
            extra_sans=tuple(args.san), force=args.force,
        )  # fmt: skip
    except (PkiError, OSError) as error:
        print(f"radswarm pki issue: {error}", file=sys.stderr)
        return 2
    print(f"{identity.common_name}: {identity.cert_path}, {identity.key_path}")
    return 0
