"""Node configuration files (`/etc/radswarm/drone.toml`, `ground.toml`).

A deployed service is started by systemd as `radswarm service NAME --config FILE`: the file
holds what differs between machines (fleet and UAS ids, router endpoints, device and
navigation URLs), and `service_argv` turns the part of it that service needs into the flags of
its ordinary verb. So a unit never repeats a setting, the verbs keep one set of flags, and a
config value is checked twice: here (errors name the file and field) and by the verb's own
argparse types. (`radswarm fleet up FLEET.toml`, services/fleet/fleetfile.py, is the other
way to start a fleet: one file for every host, processes instead of units.)
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Literal

import msgspec

from shared.config import ConfigError, load_config
from shared.ids import ID_PATTERN

Id = Annotated[str, msgspec.Meta(pattern=ID_PATTERN)]
Endpoint = Annotated[str, msgspec.Meta(min_length=5, max_length=256)]
Url = Annotated[str, msgspec.Meta(min_length=1, max_length=512)]
ExtraArgs = Annotated[
    list[Annotated[str, msgspec.Meta(max_length=1024)]], msgspec.Meta(max_length=64)
]

DRONE_ROUTER = "tcp/127.0.0.1:7447"
"""Where a drone's services dial their own router (loopback: nothing else listens there)."""


class _Section(msgspec.Struct, forbid_unknown_fields=True, kw_only=True, frozen=True):
    args: ExtraArgs = msgspec.field(default_factory=list)
    """More flags of the verb, verbatim (e.g. `["--gain", "40"]`): the escape hatch for tuning."""


class RouterSection(_Section, frozen=True):
    """`[router]`: where the router listens and which routers it dials."""

    listen: list[Endpoint] = msgspec.field(default_factory=lambda: [DRONE_ROUTER])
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
    router: RouterSection = msgspec.field(default_factory=RouterSection)
    sensor: dict[Literal["czt", "clyc"], SensorSection] = msgspec.field(
        default_factory=lambda: {"czt": SensorSection(), "clyc": SensorSection()}
    )
    fusion: FusionSection
    agent: AgentSection

    @property
    def service_router(self) -> str:
        """The endpoint the drone's services dial: the router's first listen endpoint."""
        return self.router.listen[0] if self.router.listen else DRONE_ROUTER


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


class GroundConfig(msgspec.Struct, forbid_unknown_fields=True, kw_only=True, frozen=True):
    """`/etc/radswarm/ground.toml`: the ground computer (router, brain, ground station)."""

    fleet: Id
    router: RouterSection = msgspec.field(
        default_factory=lambda: RouterSection(listen=["tcp/0.0.0.0:7447"])
    )
    service_router: Endpoint = DRONE_ROUTER
    """The endpoint the ground services dial (the ground router, on the same machine)."""
    brain: BrainSection = msgspec.field(default_factory=BrainSection)
    ground_station: GroundStationSection = msgspec.field(default_factory=GroundStationSection)


DRONE_SERVICES = ("router", "sensor-czt", "sensor-clyc", "fusion", "agent")
GROUND_SERVICES = ("ground-router", "brain", "ground-station")
SERVICES = DRONE_SERVICES + GROUND_SERVICES


def load_node_config(
    service: str, path: str | Path, overrides: tuple[str, ...] = ()
) -> DroneConfig | GroundConfig:
    """Load the config file a service's unit names (drone.toml or ground.toml)."""
    if service in DRONE_SERVICES:
        return load_config(DroneConfig, path, overrides)
    if service in GROUND_SERVICES:
        return load_config(GroundConfig, path, overrides)
    raise ConfigError(f"unknown service {service!r} (one of {', '.join(SERVICES)})")


def service_argv(
    service: str, config: DroneConfig | GroundConfig, state_directory: str = ""
) -> list[str]:
    """The `radswarm` argv (verb and flags) that runs `service` as `config` says.

    `state_directory` is systemd's `$STATE_DIRECTORY` (first entry): default place of the
    ground station's products (fusion finds its own store there by itself).
    """
    if isinstance(config, DroneConfig):
        return _drone_argv(service, config)
    return _ground_argv(service, config, state_directory)


def _router_argv(section: RouterSection) -> list[str]:
    argv = ["router"]
    for endpoint in section.listen:
        argv += ["--listen", endpoint]
    for endpoint in section.connect:
        argv += ["--connect", endpoint]
    return [*argv, *section.args]


def _drone_argv(service: str, config: DroneConfig) -> list[str]:
    if service == "router":
        return _router_argv(config.router)
    common = ["--uas", config.uas, "--fleet", config.fleet, "--router", config.service_router]
    if service.startswith("sensor-"):
        kind = service.removeprefix("sensor-")
        section = config.sensor.get(kind)  # type: ignore[call-overload]
        if section is None:
            raise ConfigError(f"no [sensor.{kind}] table: this drone carries no {kind} sensor")
        devices = ["--devices", section.devices] if section.devices else []
        return ["sensor", kind, *common, *devices, *section.args]
    if service == "fusion":
        f = config.fusion
        argv = ["fusion", *common, "--nav", f.nav, "--max-gap-s", repr(f.max_gap_s)]
        return [*argv, *(["--store", f.store] if f.store else []), *f.args]
    if service == "agent":
        return ["agent", *common, "--autopilot", config.agent.autopilot, *config.agent.args]
    raise ConfigError(f"{service!r} is not a drone service (one of {', '.join(DRONE_SERVICES)})")


def _ground_argv(service: str, config: GroundConfig, state_directory: str) -> list[str]:
    if service == "ground-router":
        return _router_argv(config.router)
    common = ["--fleet", config.fleet, "--router", config.service_router]
    if service == "brain":
        b = config.brain
        argv = ["swarm", *common, "--id", b.id, "--estimator", b.estimator, "--sensor", b.sensor]
        return [*argv, "--rate-hz", repr(b.rate_hz), *b.args]
    if service == "ground-station":
        g = config.ground_station
        out = g.out or (f"{state_directory}/products" if state_directory else "")
        if not out:
            raise ConfigError("[ground_station] out is not set and there is no $STATE_DIRECTORY")
        return ["ground", *common, "--mission", g.mission, "--out", out, *g.args]
    raise ConfigError(f"{service!r} is not a ground service (one of {', '.join(GROUND_SERVICES)})")
