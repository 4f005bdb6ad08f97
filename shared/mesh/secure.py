"""The secure mesh profile: mutual TLS on every link and access control at every router.

Facts measured on eclipse-zenoh 1.10.2 (see docs/security.md):
- `tls/` endpoints take `transport/link/tls` {root_ca_certificate, listen_* or connect_*
  certificate and private key, enable_mtls}; without `enable_mtls` on the client it never sends
  its certificate. A client without a fleet certificate, and any plain-tcp client, cannot open
  a session with a router that listens on `tls/` only.
- `access_control` matches a link by its peer's certificate common name (`cert_common_names`,
  with `link_protocols: ["tls"]`: a subject without it would also admit plain links). With
  `default_permission: "deny"`, every message kind has to be allowed explicitly, per flow:
  *ingress* is what a link may send into this router, *egress* what this router may deliver to
  it (a subscriber receives nothing unless egress `put` is allowed to it).
- Denials are silent to the sender; only the router logs them (trace level).

The rules are written per identity (`{role}-{id}`, see `shared.pki`), from the certificates in
the router's PKI directory: a certificate removed there loses every right at the next start.

    identity       may write (put, delete, tokens, queryables, replies)   may read
    drone-{u}      rs/{f}/uas/{u}/**                                       own, swarm/**, mission
    brain-{b}      swarm/cmd, swarm/state, swarm/leader/{b}, swarm/candidate/{b},
                   ground health/svc                                        rs/{f}/**
    ground-{g}     mission, ground health/svc                              rs/{f}/**
    view-{v}       nothing                                                 rs/{f}/**

Routers relay: on a *drone* router the upstream ground router's link carries the brain's
commands, so there (only) ground identities may also write `swarm/**`. A drone router admits
only its own drone identity and ground identities; the ground router admits the whole fleet.
Declarations that only reveal interest (subscribers, queryables, liveliness interest, queries)
may flow out to every admitted link so that routing works across routers.
"""

from __future__ import annotations

import datetime as dt
import json
import os
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any, Final

import zenoh

from shared.mesh.profiles import _base, _endpoints
from shared.pki import ROLES, Identity, PkiError, Role, common_name, fleet_identities, load_identity

ENV_PKI: Final = "RADSWARM_PKI"
"""Environment variable: the PKI directory of a service (set by `--pki`)."""
ENV_IDENTITY: Final = "RADSWARM_IDENTITY"
"""Environment variable: the service's identity `{role}-{id}` (set by `--identity`)."""

_WRITE: Final = ["put", "delete", "liveliness_token", "declare_queryable", "reply"]
_DELIVER: Final = ["put", "delete", "reply", "liveliness_token"]
_READ_DECLARE: Final = [
    "declare_subscriber",
    "query",
    "declare_liveliness_subscriber",
    "liveliness_query",
]
_INTEREST_OUT: Final = [*_READ_DECLARE, "declare_queryable"]


def parse_identity(text: str) -> tuple[Role, str]:
    """`drone-u1` → ("drone", "u1"); raise PkiError saying why not."""
    role, sep, ident = text.partition("-")
    if not sep or role not in ROLES:
        raise PkiError(f"identity {text!r} is not ROLE-ID with ROLE one of {', '.join(ROLES)}")
    common_name(role, ident)
    return role, ident  # type: ignore[return-value]


def _with_adv(prefixes: Sequence[str]) -> list[str]:
    """Key expressions plus their `@adv` sub-keys (advanced pub/sub's tokens and caches live
    in a verbatim `@adv` chunk, which `**` does not match)."""
    out: list[str] = []
    for prefix in prefixes:
        out.append(prefix)
        if prefix.endswith("/**"):
            out.append(f"{prefix}/@adv/**")
    return out


def _write_keys(fleet: str, role: Role, ident: str, *, relay: bool) -> list[str]:
    f = f"rs/{fleet}"
    ground_own = [f"{f}/ground/health", f"{f}/ground/svc/*"]
    swarm = [f"{f}/swarm/cmd", f"{f}/swarm/state", f"{f}/swarm/leader/*", f"{f}/swarm/candidate/*"]
    if role == "drone":
        return _with_adv([f"{f}/uas/{ident}/**"])
    if role == "brain":
        # its own election tokens only: a brain cannot declare another one the leader
        own = [f"{f}/swarm/cmd", f"{f}/swarm/state"]
        return [*own, f"{f}/swarm/leader/{ident}", f"{f}/swarm/candidate/{ident}", *ground_own]
    if role == "view":
        return []
    return [f"{f}/mission", f"{f}/ground/sources", *ground_own, *(swarm if relay else [])]


def _read_keys(fleet: str, role: Role, ident: str) -> list[str]:
    f = f"rs/{fleet}"
    if role == "drone":
        return [*_with_adv([f"{f}/uas/{ident}/**", f"{f}/swarm/**"]), f"{f}/mission"]
    return _with_adv([f"{f}/**"])


def access_control(
    fleet: str,
    identities: Sequence[tuple[Role, str]],
    *,
    router_role: Role,
    router_id: str,
) -> dict[str, Any]:
    """The `access_control` section of a router (pure: identities in, JSON-able dict out).

    A drone router admits its own drone identity and the ground identities (its upstream);
    the ground router admits every identity given.
    """
    if router_role not in ("drone", "ground"):
        raise PkiError(f"a router is a drone or ground router, not {router_role!r}")
    relay = router_role == "drone"
    admitted = [
        (role, ident)
        for role, ident in identities
        if router_role == "ground" or role == "ground" or (role, ident) == ("drone", router_id)
    ]
    if not admitted:
        raise PkiError("no identity would be admitted: issue certificates first")
    rules: list[dict[str, Any]] = [
        {
            "id": "interest-out",
            "messages": _INTEREST_OUT,
            "flows": ["egress"],
            "permission": "allow",
            "key_exprs": _with_adv([f"rs/{fleet}/**"]),
        }
    ]
    subjects: list[dict[str, Any]] = []
    policies: list[dict[str, Any]] = []
    for role, ident in admitted:
        cn = common_name(role, ident)
        writes = _write_keys(fleet, role, ident, relay=relay)
        reads = _read_keys(fleet, role, ident)
        if writes:
            rules.append(
                {
                    "id": f"{cn}/write",
                    "messages": _WRITE,
                    "flows": ["ingress"],
                    "permission": "allow",
                    "key_exprs": writes,
                }
            )
        rules += [
            {
                "id": f"{cn}/read",
                "messages": _READ_DECLARE,
                "flows": ["ingress"],
                "permission": "allow",
                "key_exprs": reads,
            },
            {
                "id": f"{cn}/deliver",
                "messages": _DELIVER,
                "flows": ["egress"],
                "permission": "allow",
                "key_exprs": reads,
            },
        ]
        subjects.append({"id": cn, "cert_common_names": [cn], "link_protocols": ["tls"]})
        policies.append(
            {
                "id": f"{cn}/policy",
                "rules": [
                    "interest-out",
                    *([f"{cn}/write"] if writes else []),
                    f"{cn}/read",
                    f"{cn}/deliver",
                ],
                "subjects": [cn],
            }
        )
    return {
        "enabled": True,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    }


def _require_tls(endpoints: Sequence[str], what: str) -> None:
    for endpoint in endpoints:
        if not endpoint.startswith("tls/"):
            raise PkiError(f"{what} {endpoint!r}: the secure profile uses tls/ endpoints only")


def _tls(config: zenoh.Config, identity: Identity, sides: Sequence[str]) -> None:
    section: dict[str, Any] = {"root_ca_certificate": str(identity.ca_path), "enable_mtls": True}
    for side in sides:
        section[f"{side}_certificate"] = str(identity.cert_path)
        section[f"{side}_private_key"] = str(identity.key_path)
    config.insert_json5("transport/link/tls", json.dumps(section))


def secure_router_config(
    pki_dir: str | Path,
    role: Role,
    ident: str,
    fleet: str,
    listen: Sequence[str],
    connect: Sequence[str] = (),
    *,
    now: dt.datetime,
) -> zenoh.Config:
    """A router in the secure profile: tls/ endpoints with mTLS, access control from the PKI.

    The same certificate serves the router's listening side and its upstream link (a drone
    router is a TLS client of the ground router).
    """
    _require_tls(listen, "--listen")
    _require_tls(connect, "--connect")
    identity = load_identity(pki_dir, role, ident, now=now)
    acl = access_control(
        fleet, fleet_identities(pki_dir, now=now), router_role=role, router_id=ident
    )
    config = _base("router")
    _endpoints(config, "listen", listen)
    _endpoints(config, "connect", connect)
    config.insert_json5("adminspace/enabled", "true")
    _tls(config, identity, ("listen", "connect"))
    config.insert_json5("access_control", json.dumps(acl))
    return config


def secure_client_config(
    pki_dir: str | Path, role: Role, ident: str, router: str | Sequence[str], *, now: dt.datetime
) -> zenoh.Config:
    """A service session in the secure profile: a mutually authenticated TLS client."""
    routers = [router] if isinstance(router, str) else list(router)
    _require_tls(routers, "--router")
    identity = load_identity(pki_dir, role, ident, now=now)
    config = _base("client")
    _endpoints(config, "connect", routers)
    _tls(config, identity, ("connect",))
    return config


def env_identity(environ: Mapping[str, str], *, uas: str = "") -> tuple[Path, Role, str] | None:
    """The service's PKI directory and identity from the environment, or None (plain mesh).

    `RADSWARM_IDENTITY` may be left out for an onboard service: it is then `drone-{uas}`.
    """
    pki_dir = environ.get(ENV_PKI, "")
    name = environ.get(ENV_IDENTITY, "")
    if not pki_dir:
        if name:
            raise PkiError(f"{ENV_IDENTITY}={name} is set but {ENV_PKI} (--pki) is not")
        return None
    if not name:
        if not uas:
            raise PkiError(f"{ENV_PKI} is set: give --identity ROLE-ID ({ENV_IDENTITY})")
        name = common_name("drone", uas)
    role, ident = parse_identity(name)
    return Path(pki_dir), role, ident


def service_config_factory(
    router: str | Sequence[str], *, uas: str = ""
) -> Callable[[], zenoh.Config]:
    """The session config a service opens: secure when the environment names a PKI identity,
    else the plain client profile. The identity is checked now, so a bad one fails at start."""
    from shared.mesh.profiles import client_config

    found = env_identity(os.environ, uas=uas)
    if found is None:
        return lambda: client_config(router)
    pki_dir, role, ident = found
    now = dt.datetime.now(dt.UTC)
    secure_client_config(pki_dir, role, ident, router, now=now)  # fail fast, clearly
    return lambda: secure_client_config(pki_dir, role, ident, router, now=dt.datetime.now(dt.UTC))
