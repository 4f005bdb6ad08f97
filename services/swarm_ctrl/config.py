"""`AgentConfig` and `BrainConfig`: what `radswarm agent` and `radswarm swarm` (or their node
tables, `[agent]` and `[brain]`) set, each validated once."""

from __future__ import annotations

from typing import Annotated, Any, Literal

import msgspec

from shared.config import ConfigError, apply_overrides
from shared.service_config import Id, OnboardConfig, ServiceConfig, invalid
from shared.transport import ConnectionStringError, parse_connection


class AgentConfig(OnboardConfig, frozen=True):
    """The agent of one drone: its autopilot link."""

    autopilot: Annotated[str, msgspec.Meta(min_length=1, max_length=512)]
    """The autopilot's MAVLink connection string, e.g. udpout:127.0.0.1:5762."""
    expect_service: tuple[Id, ...] = ()
    """The onboard services preflight requires; empty: sensor-czt, sensor-clyc and fusion."""
    store: Annotated[str, msgspec.Meta(max_length=4096)] = ""
    """Fusion's store, where preflight checks the free disk; empty: ./fused-{uas}.sqlite."""
    state_dir: Annotated[str, msgspec.Meta(max_length=4096)] = ""
    """Where the replay protection is kept across restarts; "" = `$STATE_DIRECTORY` or `.`."""

    def __post_init__(self) -> None:
        super().__post_init__()
        try:
            endpoint = parse_connection(self.autopilot)
        except ConnectionStringError as error:
            raise invalid("autopilot", str(error)) from None
        if endpoint.protocol != "mavlink":
            raise invalid("autopilot", f"{self.autopilot!r}: an autopilot speaks MAVLink")


class BrainConfig(ServiceConfig, frozen=True):
    """The swarm brain: which replica, what it follows, how fast, the controller's tuning."""

    fleet: Id
    id: Id = "brain"
    """This replica's id (certificate brain-{id})."""
    estimator: Literal["circle", "lsq", "kalman"] = "lsq"
    sensor: Literal["czt", "clyc"] = "czt"
    """Which sensor kind the swarm follows."""
    rate_hz: Annotated[float, msgspec.Meta(ge=0.5, le=100.0)] = 10.0
    tuning: tuple[str, ...] = ()
    """Controller tuning overrides, `KEY=VALUE` each (docs/swarm.md)."""

    def __post_init__(self) -> None:
        super().__post_init__()
        try:
            self.tuning_values()
        except ConfigError as error:
            raise invalid("tuning", str(error)) from None

    def tuning_values(self) -> dict[str, Any]:
        """The tuning overrides as a table of values."""
        return apply_overrides({}, self.tuning)
