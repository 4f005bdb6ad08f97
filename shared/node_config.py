"""Node configuration files (`/etc/radswarm/drone.toml`, `ground.toml`).

A deployed service is started by systemd as `radswarm service NAME --config FILE`: the file
holds what differs between machines (fleet and UAS ids, router endpoints, device and
navigation URLs). `node_service` picks the part of it one service needs as the values of that
service's config fields (`NodeService`), each with the TOML key it came from; the launcher
validates them, with the table's `args`, into the same config the service's flags build. So a
unit never repeats a setting and a value is checked once, by the service's config, with the
file and the key in the error. (`radswarm fleet up FLEET.toml`, services/fleet/fleetfile.py,
is the other way to start a fleet: one file for every host, processes instead of units.)

The secure profile is the default (docs/security.md): `[security] pki` (default
`/etc/radswarm/pki`) gives the router its PKI, role, id and fleet and every service the PKI
and its identity, and every endpoint must be tls/. `[security] insecure = true` runs the plain
tcp/ mesh instead; it has to be written down, a config never falls back to it by omission.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Literal

import msgspec

from shared.config import ConfigError, load_config
from shared.ids import ID_PATTERN

Id = Annotated[str, msgspec.Meta(pattern=ID_PATTERN)]
Endpoint = Annotated[str, msgspec.Meta(min_length=5, max_length=256)]
Url = Annotated[str, msgspec.Meta(min_length=1, max_length=512)]
ExtraArgs = Annotated[
    list[Annotated[str, msgspec.Meta(max_length=1024)]], msgspec.Meta(max_length=64)
]

ROUTER_PORT = 7447
DEFAULT_PKI = "/etc/radswarm/pki"


def _scheme(insecure: bool) -> str:
    return "tcp" if insecure else "tls"


class SecuritySection(msgspec.Struct, forbid_unknown_fields=True, kw_only=True, frozen=True):
    """`[security]`: the fleet PKI directory, or the explicit choice of the insecure mesh."""

    pki: Annotated[str, msgspec.Meta(min_length=1, max_length=512)] = DEFAULT_PKI
    """ca.pem, this machine's certificates and keys, the certificates its router admits."""
    insecure: bool = False
    """True: plain tcp/ links, no authentication (lab benches, tests); `pki` is then unused."""


class _Section(msgspec.Struct, forbid_unknown_fields=True, kw_only=True, frozen=True):
    args: ExtraArgs = msgspec.field(default_factory=list)
    """More flags of the verb, verbatim (e.g. `["--gain", "40"]`): the escape hatch for tuning."""


class RouterSection(_Section, frozen=True):
    """`[router]`: where the router listens and which routers it dials."""

    listen: list[Endpoint] | None = None
    """Default: {tls|tcp}/127.0.0.1:7447 on a drone, /0.0.0.0:7447 on the ground."""
    connect: list[Endpoint] = msgspec.field(default_factory=list)
    """A drone router dials the ground router here (its radio-link address)."""


class SensorSection(_Section, frozen=True):
    """`[sensor.czt]`, `[sensor.clyc]`: a sensor service (udev hot plug unless `devices`)."""

    devices: str = ""
    """The emulator's device directory instead of udev (bench and container tests only)."""


class FusionSection(_Section, frozen=True):
    """`[fusion]`: the navigation source and the store (default in the StateDirectory)."""

    nav: Url
    store: str = ""
    """Default: `$STATE_DIRECTORY/fused-{uas}.sqlite` (fusion's own default under systemd)."""
    max_gap_s: float = 0.25


class AgentSection(_Section, frozen=True):
    """`[agent]`: the autopilot's MAVLink connection."""

    autopilot: Url


class DroneConfig(msgspec.Struct, forbid_unknown_fields=True, kw_only=True, frozen=True):
    """`/etc/radswarm/drone.toml`: one drone's companion computer."""

    fleet: Id
    uas: Id
    security: SecuritySection = msgspec.field(default_factory=SecuritySection)
    router: RouterSection = msgspec.field(default_factory=RouterSection)
    sensor: dict[Literal["czt", "clyc"], SensorSection] = msgspec.field(
        default_factory=lambda: {"czt": SensorSection(), "clyc": SensorSection()}
    )
    fusion: FusionSection
    agent: AgentSection

    @property
    def router_listen(self) -> list[str]:
        """Where the drone router listens (loopback: only its own services dial it)."""
        if self.router.listen is not None:
            return self.router.listen
        return [f"{_scheme(self.security.insecure)}/127.0.0.1:{ROUTER_PORT}"]

    @property
    def service_router(self) -> str:
        """The endpoint the drone's services dial: the router's first listen endpoint."""
        listen = self.router_listen
        return listen[0] if listen else f"{_scheme(self.security.insecure)}/127.0.0.1:{ROUTER_PORT}"


class BrainSection(_Section, frozen=True):
    """`[brain]`: the swarm brain."""

    id: Id = "brain"
    estimator: Literal["circle", "lsq", "kalman"] = "lsq"
    sensor: Literal["czt", "clyc"] = "czt"
    rate_hz: float = 10.0


class GroundStationSection(_Section, frozen=True):
    """`[ground_station]`: the mission file and where the products go."""

    mission: str = "/etc/radswarm/mission.toml"
    out: str = ""
    """Default: `$STATE_DIRECTORY/products` (the unit's StateDirectory)."""
    http: str = ""
    """`HOST:PORT` of the dashboard and operator's console; "" for none. Off loopback it is
    served over HTTPS with the ground's certificate (docs/dashboard.md, "Access")."""
    operators: str = ""
    """The console's operators file (`radswarm operator add`); "" for none."""
    staged: bool = False
    """Serve the mission in mode hold until an operator starts it from the console."""


class GroundConfig(msgspec.Struct, forbid_unknown_fields=True, kw_only=True, frozen=True):
    """`/etc/radswarm/ground.toml`: the ground computer (router, brain, ground station)."""

    fleet: Id
    id: Id = "gs"
    """The ground identity (certificate ground-{id}): the ground router and ground station."""
    security: SecuritySection = msgspec.field(default_factory=SecuritySection)
    router: RouterSection = msgspec.field(default_factory=RouterSection)
    services_dial: Endpoint | None = msgspec.field(default=None, name="service_router")
    """`service_router`: where the ground services dial the ground router (same machine);
    default {tls|tcp}/127.0.0.1:7447."""
    brain: BrainSection = msgspec.field(default_factory=BrainSection)
    ground_station: GroundStationSection = msgspec.field(default_factory=GroundStationSection)

    @property
    def router_listen(self) -> list[str]:
        """Where the ground router listens: every interface, the drones dial in by radio."""
        if self.router.listen is not None:
            return self.router.listen
        return [f"{_scheme(self.security.insecure)}/0.0.0.0:{ROUTER_PORT}"]

    @property
    def service_router(self) -> str:
        if self.services_dial is not None:
            return self.services_dial
        return f"{_scheme(self.security.insecure)}/127.0.0.1:{ROUTER_PORT}"


DRONE_SERVICES = ("router", "sensor-czt", "sensor-clyc", "fusion", "agent")
GROUND_SERVICES = ("ground-router", "brain", "ground-station")
SERVICES = DRONE_SERVICES + GROUND_SERVICES


def load_node_config(
    service: str, path: str | Path, overrides: tuple[str, ...] = ()
) -> DroneConfig | GroundConfig:
    """Load the config file a service's unit names (drone.toml or ground.toml) and check its
    endpoints against its profile (errors name the file and the field)."""
    config: DroneConfig | GroundConfig
    if service in DRONE_SERVICES:
        config = load_config(DroneConfig, path, overrides)
    elif service in GROUND_SERVICES:
        config = load_config(GroundConfig, path, overrides)
    else:
        raise ConfigError(f"unknown service {service!r} (one of {', '.join(SERVICES)})")
    try:
        check_endpoints(config)
    except ConfigError as error:
        raise ConfigError(f"{path}: {error}") from error
    return config


def check_endpoints(config: DroneConfig | GroundConfig) -> None:
    """Every endpoint uses the profile's protocol: tls/ (secure, the default) or tcp/ (only
    with `[security] insecure = true`). A tcp/ endpoint in a secure config would be refused
    by the router anyway, later and less clearly; a tls/ one without certificates cannot work.
    """
    scheme = _scheme(config.security.insecure)
    fields = [("router.listen", config.router_listen), ("router.connect", config.router.connect)]
    if isinstance(config, GroundConfig):
        fields.append(("service_router", [config.service_router]))
    for key, endpoints in fields:
        for endpoint in endpoints:
            if endpoint.startswith(f"{scheme}/"):
                continue
            if scheme == "tls":
                why = "the secure profile uses tls/ only (or set [security] insecure = true)"
            else:
                why = "[security] insecure = true has no certificates: use tcp/"
            raise ConfigError(f"{key}: {endpoint!r}: {why}")


@dataclass(frozen=True)
class NodeService:
    """What one service of a node config runs with, before its config validates it."""

    table: str
    """The TOML table of the service (`fusion`, `sensor.czt`, `brain`, …)."""
    fields: dict[str, Any]
    """The service config's field values read from the file."""
    keys: dict[str, str]
    """Each field's TOML key, for errors."""
    args: list[str] = field(default_factory=list)
    """The table's `args`: more flags of the verb, verbatim."""
    pki: str | None = None
    """The secure profile's PKI directory for a service (None: insecure, or a router, which
    takes its PKI as fields)."""
    identity: str | None = None
    """The certificate the service connects with (`ROLE-ID`)."""


def node_service(
    service: str, config: DroneConfig | GroundConfig, state_directory: str = ""
) -> NodeService:
    """What runs `service` as `config` says.

    `state_directory` is systemd's `$STATE_DIRECTORY` (first entry): default place of the
    ground station's products (fusion finds its own store there by itself).
    """
    check_endpoints(config)
    if isinstance(config, DroneConfig):
        return _drone_service(service, config)
    return _ground_service(service, config, state_directory)


def _router(config: DroneConfig | GroundConfig, role: str, ident: str) -> NodeService:
    fields: dict[str, Any] = {"listen": config.router_listen, "connect": config.router.connect}
    keys = {"listen": "router.listen", "connect": "router.connect"}
    sec = config.security
    if not sec.insecure:
        fields |= {"pki": sec.pki, "role": role, "id": ident, "fleet": config.fleet}
        keys |= {"pki": "security.pki", "fleet": "fleet", "id": "uas" if role == "drone" else "id"}
    return NodeService("router", fields, keys, list(config.router.args))


def _secure(config: DroneConfig | GroundConfig, role: str, ident: str) -> dict[str, str]:
    """A service's PKI and identity (none in the insecure profile)."""
    if config.security.insecure:
        return {}
    return {"pki": config.security.pki, "identity": f"{role}-{ident}"}


def _drone_service(service: str, config: DroneConfig) -> NodeService:
    if service == "router":
        return _router(config, "drone", config.uas)
    fields: dict[str, Any] = {
        "uas": config.uas, "fleet": config.fleet, "router": config.service_router,
    }  # fmt: skip
    keys = {"uas": "uas", "fleet": "fleet", "router": "router.listen"}
    secure = _secure(config, "drone", config.uas)
    if service.startswith("sensor-"):
        kind = service.removeprefix("sensor-")
        section = config.sensor.get(kind)  # type: ignore[call-overload]
        if section is None:
            raise ConfigError(f"no [sensor.{kind}] table: this drone carries no {kind} sensor")
        if section.devices:
            fields["devices"] = section.devices
        keys["devices"] = f"sensor.{kind}.devices"
        return NodeService(f"sensor.{kind}", fields, keys, list(section.args), **secure)
    if service == "fusion":
        f = config.fusion
        fields |= {"nav": f.nav, "max_gap_s": f.max_gap_s}
        if f.store:
            fields["store"] = f.store
        keys |= {"nav": "fusion.nav", "max_gap_s": "fusion.max_gap_s", "store": "fusion.store"}
        return NodeService("fusion", fields, keys, list(f.args), **secure)
    if service == "agent":
        fields["autopilot"] = config.agent.autopilot
        keys["autopilot"] = "agent.autopilot"
        return NodeService("agent", fields, keys, list(config.agent.args), **secure)
    raise ConfigError(f"{service!r} is not a drone service (one of {', '.join(DRONE_SERVICES)})")


def _ground_service(service: str, config: GroundConfig, state_directory: str) -> NodeService:
    if service == "ground-router":
        return _router(config, "ground", config.id)
    fields: dict[str, Any] = {"fleet": config.fleet, "router": config.service_router}
    keys = {"fleet": "fleet", "router": "service_router"}
    if service == "brain":
        b = config.brain
        fields |= {"id": b.id, "estimator": b.estimator, "sensor": b.sensor, "rate_hz": b.rate_hz}
        keys |= {k: f"brain.{k}" for k in ("id", "estimator", "sensor", "rate_hz")}
        return NodeService("brain", fields, keys, list(b.args), **_secure(config, "brain", b.id))
    if service == "ground-station":
        g = config.ground_station
        out = g.out or (f"{state_directory}/products" if state_directory else "")
        if not out:
            raise ConfigError("[ground_station] out is not set and there is no $STATE_DIRECTORY")
        fields |= {"mission": g.mission, "out": out}
        if g.http:
            fields["http"] = g.http
        if g.operators:
            fields["operators"] = g.operators
        if g.staged:
            fields["staged"] = True
        keys |= {
            k: f"ground_station.{k}" for k in ("mission", "out", "http", "operators", "staged")
        }
        secure = _secure(config, "ground", config.id)
        return NodeService("ground_station", fields, keys, list(g.args), **secure)
    raise ConfigError(f"{service!r} is not a ground service (one of {', '.join(GROUND_SERVICES)})")
