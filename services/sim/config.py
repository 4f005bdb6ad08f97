"""`AutopilotConfig` and `WorldConfig`: what `radswarm sim autopilot` and `radswarm sim world`
set, each validated once."""

from __future__ import annotations

from typing import Annotated

import msgspec

from services.sim.world import DEFAULT_DATUM
from shared.service_config import Geodetic, LogLevel

Port = Annotated[int, msgspec.Meta(ge=0, le=65535)]
HostPort = tuple[Annotated[str, msgspec.Meta(min_length=1, max_length=255)], Port]
"""A UDP or TCP address: host and port (0: any free port)."""

DEFAULT_HOME: Geodetic = (47.3977, 8.5456, 488.0)
"""The emulator's default home: the PX4/ArduPilot SITL field near Zurich."""


class _Config(msgspec.Struct, kw_only=True, frozen=True, forbid_unknown_fields=True):
    pass


class AutopilotConfig(_Config, frozen=True):
    """One ArduPilot-Copter emulator (and optionally its RTK receiver)."""

    sysid: Annotated[int, msgspec.Meta(ge=1, le=255)] = 1
    out: tuple[HostPort, ...] = ()
    """Telemetry goes to each of these UDP endpoints."""
    home: Geodetic = DEFAULT_HOME
    bind: HostPort = ("127.0.0.1", 0)
    """The local UDP address for commands."""
    sbp: HostPort | None = None
    """Also serve an emulated Swift RTK receiver (SBP over TCP) here."""
    seed: int = 0
    """GPS noise seed."""
    rate_hz: Annotated[float, msgspec.Meta(gt=0.0, le=400.0)] = 20.0
    geoid_undulation_m: Annotated[float, msgspec.Meta(ge=-1000.0, le=1000.0)] = 0.0
    """Ellipsoid − MSL height at home (GPS_RAW_INT.alt is MSL)."""
    duration: Annotated[float, msgspec.Meta(ge=0.0)] = 0.0
    """Stop after this many seconds (0: run until a signal)."""


class WorldConfig(_Config, frozen=True):
    """The laptop fleet's emulated drones, devices and radiation field."""

    scenario: Annotated[str, msgspec.Meta(min_length=1)]
    """The scenario TOML."""
    run_dir: Annotated[str, msgspec.Meta(min_length=1)]
    """Where the manifest, device descriptors and truth go."""
    drones: Annotated[int, msgspec.Meta(ge=1, le=64)] | None = None
    """None: the scenario's n_uas."""
    datum: Geodetic = DEFAULT_DATUM
    seed: int | None = None
    """None: the scenario's seed."""
    log_level: LogLevel = "info"
