"""Fleet files: one description of which drones run which services on which endpoints.

The same file drives a real deployment (each host starts its part: `radswarm fleet up
FLEET.toml --only uas0` on a drone's companion computer, `--only ground` on the ground
station) and a laptop fleet (everything in one place). Paths are relative to the file.

The secure profile (mutual TLS, access control by certificate; docs/security.md) is the
default: a fleet file names its PKI directory (`pki`) and uses tls/ endpoints, or says
`insecure = true` to run the plain tcp/ mesh (a lab bench, tests). A file with neither is
refused, so a fleet never runs unauthenticated by omission.

```toml
fleet = "alpha"
mission = "mission.toml"              # served by the ground station
pki = "pki"                           # radswarm pki init/issue; or: insecure = true

[ground]
id = "gs"                             # certificate ground-gs (ground router, ground station)
brain_id = "brain"                    # certificate brain-brain
listen = ["tls/0.0.0.0:7447"]         # the ground router
out = "mission-out"                   # the ground station's products
brain = true

[[drones]]
uas = "uas0"                          # certificate drone-uas0 (its router and services)
ground = "tls/192.0.2.10:7447"        # the drone router dials the ground router here
listen = ["tls/127.0.0.1:7447"]       # the drone router, for its services
sensors = ["czt", "clyc"]
devices = "udev"                      # or a directory of emulated device descriptors
nav = "udpin:127.0.0.1:14550"         # fusion's telemetry link (MAVLink or SBP)
autopilot = "udpout:127.0.0.1:14551"  # the agent's command link
```
"""

from __future__ import annotations

import datetime as dt
from pathlib import Path
from typing import Annotated, Literal

import msgspec
from msgspec import Meta

from shared.config import ConfigError, load_config
from shared.ids import ID_PATTERN
from shared.mesh.profiles import validate_endpoint

Id = Annotated[str, Meta(pattern=ID_PATTERN)]
Endpoints = Annotated[list[str], Meta(min_length=1, max_length=8)]
GROUND_PORT = 7447
"""The default port of the ground and drone routers (the scheme follows the profile)."""


class GroundSpec(msgspec.Struct, forbid_unknown_fields=True, kw_only=True, frozen=True):
    id: Id = "gs"
    """The ground identity (certificate ground-{id}): the ground router and ground station."""
    brain_id: Id = "brain"
    """The brain's id (`radswarm swarm --id`; certificate brain-{brain_id})."""
    listen: Endpoints | None = None
    """Default: {scheme}/0.0.0.0:7447, scheme tls with `pki`, tcp with `insecure = true`."""
    out: str = "mission-out"
    brain: bool = True
    ground_station: bool = True
    estimator: Literal["circle", "lsq", "kalman"] = "lsq"


class DroneSpec(msgspec.Struct, forbid_unknown_fields=True, kw_only=True, frozen=True):
    uas: Id
    ground: str
    listen: Endpoints | None = None
    """Default: {scheme}/127.0.0.1:7447 (loopback: only its own services dial it)."""
    sensors: list[Literal["czt", "clyc"]] = msgspec.field(default_factory=lambda: ["czt", "clyc"])
    devices: str = "udev"
    nav: str
    autopilot: str


class FleetFile(msgspec.Struct, forbid_unknown_fields=True, kw_only=True, frozen=True):
    fleet: Id
    mission: str
    pki: str = ""
    """The PKI directory (relative to the file): every link over mutual TLS. The default."""
    insecure: bool = False
    """True: the plain tcp/ mesh, no authentication (only without `pki`)."""
    ground: GroundSpec = msgspec.field(default_factory=GroundSpec)
    drones: Annotated[list[DroneSpec], Meta(min_length=1, max_length=64)]

    @property
    def scheme(self) -> str:
        """The endpoints' protocol: tls in the secure profile, tcp in the insecure one."""
        return "tcp" if self.insecure else "tls"


def load_fleet(path: Path) -> tuple[FleetFile, Path]:
    """Read and check a fleet file; returns it (listen defaults filled in) and the directory
    its paths are relative to. Refuses a file that is neither secure (`pki`) nor explicitly
    `insecure = true`, and an endpoint whose protocol does not match the profile."""
    fleet = load_config(FleetFile, path)
    where = str(path)
    if fleet.pki and fleet.insecure:
        raise ConfigError(f"{where}: pki and insecure = true contradict each other: keep one")
    if not fleet.pki and not fleet.insecure:
        raise ConfigError(
            f'{where}: no pki: the secure profile is the default. Add pki = "DIR" (made with '
            f"`radswarm pki init DIR --fleet {fleet.fleet}` and `radswarm pki issue`, "
            "docs/security.md) and tls/ endpoints, or insecure = true for a plain tcp/ mesh"
        )
    scheme = fleet.scheme
    ground = fleet.ground
    if ground.listen is None:
        ground = msgspec.structs.replace(ground, listen=[f"{scheme}/0.0.0.0:{GROUND_PORT}"])
    drones: list[DroneSpec] = []
    seen: set[str] = set()
    for k, drone in enumerate(fleet.drones):
        if drone.uas in seen:
            raise ConfigError(f"{where}: UAS {drone.uas!r} is listed twice")
        seen.add(drone.uas)
        if drone.listen is None:
            drone = msgspec.structs.replace(drone, listen=[f"{scheme}/127.0.0.1:{GROUND_PORT}"])
        _endpoint(where, f"drones[{k}].ground", drone.ground, scheme)
        for endpoint in drone.listen or []:
            _endpoint(where, f"drones[{k}].listen", endpoint, scheme)
        drones.append(drone)
    for endpoint in ground.listen or []:
        _endpoint(where, "ground.listen", endpoint, scheme)
    fleet = msgspec.structs.replace(fleet, ground=ground, drones=drones)
    return fleet, path.resolve().parent


def _endpoint(where: str, field: str, endpoint: str, scheme: str) -> None:
    try:
        validate_endpoint(endpoint)
    except ValueError as error:
        raise ConfigError(f"{where}: {field}: {error}") from error
    if not endpoint.startswith(f"{scheme}/"):
        why = "the secure profile (pki) uses tls/ only" if scheme == "tls" else (
            "insecure = true has no certificates: use tcp/"
        )  # fmt: skip
        raise ConfigError(f"{where}: {field}: {endpoint!r}: {why}")


def identities(fleet: FleetFile, only: str | None) -> list[tuple[str, str]]:
    """(role, id) of every certificate the selected part needs, in start order."""
    found: list[tuple[str, str]] = []
    if only in (None, "ground"):
        found.append(("ground", fleet.ground.id))  # the ground router (and ground station)
        if fleet.ground.brain:
            found.append(("brain", fleet.ground.brain_id))
    found += [("drone", d.uas) for d in fleet.drones if only in (None, d.uas)]
    return found


def missing_certificates(
    fleet: FleetFile, base: Path, only: str | None, *, now: dt.datetime
) -> list[str]:
    """Why each certificate the selected part needs cannot be used (empty: all are fine).

    Checked before any process starts, so a missing key is one clear list, not a router that
    exits and takes the fleet down. Empty for an insecure fleet.
    """
    from shared.pki import PkiError, load_identity

    if not fleet.pki:
        return []
    problems: list[str] = []
    for role, ident in identities(fleet, only):
        try:
            load_identity(base / fleet.pki, role, ident, now=now)
        except PkiError as error:
            problems.append(str(error))
    return list(dict.fromkeys(problems))  # a missing ca.pem once, not once per identity


def fleet_problems(fleet: FleetFile, base: Path, only: str | None) -> list[str]:
    """Everything else that would make a process of the selected part fail at start, checked
    before any starts (empty: nothing found): the mission the ground station serves, each
    drone's device directory, navigation and autopilot links, and two routers of this host on
    one listen endpoint. Certificates are `missing_certificates`."""
    from shared.mission import load_mission
    from shared.transport import ConnectionStringError, parse_connection

    problems: list[str] = []
    g = fleet.ground
    listens: list[tuple[str, str]] = []
    if only in (None, "ground"):
        listens += [(endpoint, "ground.listen") for endpoint in g.listen or []]
        if g.ground_station:
            try:
                load_mission(base / fleet.mission)
            except ConfigError as error:
                problems.append(f"mission: {error}")
    for k, drone in enumerate(fleet.drones):
        if only not in (None, drone.uas):
            continue
        where = f"drones[{k}] ({drone.uas})"
        listens += [(endpoint, f"{where}.listen") for endpoint in drone.listen or []]
        if drone.devices != "udev" and not (base / drone.devices).is_dir():
            problems.append(f"{where}.devices: {base / drone.devices} is not a directory")
        for name, text in (("nav", drone.nav), ("autopilot", drone.autopilot)):
            try:
                protocol = parse_connection(text).protocol
            except ConnectionStringError as error:
                problems.append(f"{where}.{name}: {error}")
                continue
            if name == "autopilot" and protocol != "mavlink":
                problems.append(f"{where}.autopilot: {text!r}: the autopilot link is MAVLink")
    seen: dict[str, str] = {}
    for endpoint, where in listens:
        if endpoint in seen:
            problems.append(f"{where}: {endpoint} is also {seen[endpoint]} (one router per port)")
        seen.setdefault(endpoint, where)
    return problems


def local_endpoint(listen: list[str] | None) -> str:
    """Where a local client reaches a router listening on `listen` (0.0.0.0 → 127.0.0.1)."""
    if not listen:
        raise ValueError("a router with no listen endpoint (load the file with load_fleet)")
    proto, _, address = listen[0].partition("/")
    host, _, port = address.rpartition(":")
    if host in ("0.0.0.0", "[::]"):
        host = "127.0.0.1"
    return f"{proto}/{host}:{port}"
