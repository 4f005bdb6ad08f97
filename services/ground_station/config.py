"""`GroundStationConfig`: what `radswarm ground` (or `[ground_station]`) sets, validated once."""

from __future__ import annotations

from typing import Annotated

import msgspec

from shared.config import ConfigError, apply_overrides
from shared.service_config import ServiceConfig, invalid

Port = Annotated[int, msgspec.Meta(ge=0, le=65535)]
Path_ = Annotated[str, msgspec.Meta(min_length=1, max_length=4096)]


class GroundStationConfig(ServiceConfig, frozen=True):
    """The ground station: the mission it serves, where the products go, the dashboard."""

    mission: Path_
    """mission.toml."""
    out: Path_
    """The products' directory."""
    scenario: Path_ | None = None
    """A simulated mission: score the products against this scenario's field."""
    overrides: tuple[str, ...] = ()
    """`dotted.key=VALUE` overrides of mission.toml values."""
    http: tuple[str, Port] | None = None
    """Where the live dashboard listens (host, port; port 0: any free port); None: nowhere."""

    def __post_init__(self) -> None:
        super().__post_init__()
        try:
            apply_overrides({}, self.overrides)
        except ConfigError as error:
            raise invalid("overrides", str(error)) from None
