"""`world.json`: what the simulator's world tells its launcher about the drones it built.

Why a file in shared: the world (`radswarm world`) writes it and the fleet launcher and the
chaos harness read it, each in its own process; the format is the one thing they share.
"""

from __future__ import annotations

from pathlib import Path

import msgspec


class DroneManifest(msgspec.Struct, frozen=True):
    """What the orchestrator needs to start one drone's services."""

    uas_id: str
    sysid: int
    autopilot_port: int
    """The autopilot's own UDP port: the agent connects with `udpout:127.0.0.1:PORT`."""
    telemetry_port: int
    """Where the autopilot streams telemetry: fusion listens with `udpin:127.0.0.1:PORT`."""
    device_dir: str
    home_lat_deg: float
    home_lon_deg: float
    home_alt_m: float


class WorldManifest(msgspec.Struct, frozen=True):
    datum_lat_deg: float
    datum_lon_deg: float
    datum_alt_m: float
    drones: list[DroneManifest]


def load_manifest(run_dir: Path) -> WorldManifest:
    """Read the world's manifest (written atomically by `World.build`)."""
    return msgspec.json.decode((run_dir / "world.json").read_bytes(), type=WorldManifest)
