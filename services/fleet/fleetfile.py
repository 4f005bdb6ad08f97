"""Fleet files: one description of which drones run which services on which endpoints.

The same file drives a real deployment (each host starts its part: `radswarm fleet up
FLEET.toml --only uas0` on a drone's companion computer, `--only ground` on the ground
station) and a laptop fleet (everything in one place). Paths are relative to the file.

```toml
fleet = "alpha"
mission = "mission.toml"              # served by the ground station

[ground]
listen = ["tcp/0.0.0.0:7447"]         # the ground router
out = "mission-out"                   # the ground station's products
brain = true

[[drones]]
uas = "uas0"
ground = "tcp/192.0.2.10:7447"        # the drone router dials the ground router here
listen = ["tcp/127.0.0.1:7447"]       # the drone router, for its services
sensors = ["czt", "clyc"]
devices = "udev"                      # or a directory of emulated device descriptors
nav = "udpin:127.0.0.1:14550"         # fusion's telemetry link (MAVLink or SBP)
autopilot = "udpout:127.0.0.1:14551"  # the agent's command link
```
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Literal

import msgspec
from msgspec import Meta

from shared.config import ConfigError, load_config
from shared.ids import ID_PATTERN
from shared.mesh.profiles import validate_endpoint

Id = Annotated[str, Meta(pattern=ID_PATTERN)]
Endpoints = Annotated[list[str], Meta(min_length=1, max_length=8)]


class GroundSpec(msgspec.Struct, forbid_unknown_fields=True, kw_only=True, frozen=True):
    listen: Endpoints = msgspec.field(default_factory=lambda: ["tcp/0.0.0.0:7447"])
    out: str = "mission-out"
    brain: bool = True
    ground_station: bool = True
    estimator: Literal["circle", "lsq", "kalman"] = "lsq"


class DroneSpec(msgspec.Struct, forbid_unknown_fields=True, kw_only=True, frozen=True):
    uas: Id
    ground: str
    listen: Endpoints = msgspec.field(default_factory=lambda: ["tcp/127.0.0.1:7447"])
    sensors: list[Literal["czt", "clyc"]] = msgspec.field(default_factory=lambda: ["czt", "clyc"])
    devices: str = "udev"
    nav: str
    autopilot: str


class FleetFile(msgspec.Struct, forbid_unknown_fields=True, kw_only=True, frozen=True):
    fleet: Id
    mission: str
    ground: GroundSpec = msgspec.field(default_factory=GroundSpec)
    drones: Annotated[list[DroneSpec], Meta(min_length=1, max_length=64)]


def load_fleet(path: Path) -> tuple[FleetFile, Path]:
    """Read and check a fleet file; returns it and the directory its paths are relative to."""
    fleet = load_config(FleetFile, path)
    where = str(path)
    seen: set[str] = set()
    for drone in fleet.drones:
        if drone.uas in seen:
            raise ConfigError(f"{where}: UAS {drone.uas!r} is listed twice")
        seen.add(drone.uas)
        for endpoint in [drone.ground, *drone.listen]:
            _endpoint(where, f"drones[{drone.uas}]", endpoint)
    for endpoint in fleet.ground.listen:
        _endpoint(where, "ground.listen", endpoint)
    return fleet, path.resolve().parent


def _endpoint(where: str, field: str, endpoint: str) -> None:
    try:
        validate_endpoint(endpoint)
    except ValueError as error:
        raise ConfigError(f"{where}: {field}: {error}") from error


def local_endpoint(listen: list[str]) -> str:
    """Where a local client reaches a router listening on `listen` (0.0.0.0 → 127.0.0.1)."""
    proto, _, address = listen[0].partition("/")
    host, _, port = address.rpartition(":")
    if host in ("0.0.0.0", "[::]"):
        host = "127.0.0.1"
    return f"{proto}/{host}:{port}"
