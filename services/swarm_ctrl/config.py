"""`AgentConfig`: everything `radswarm agent` (or `[agent]`) sets, validated once."""

from __future__ import annotations

from typing import Annotated

import msgspec

from services.fusion.transport import ConnectionStringError, parse_connection
from shared.service_config import OnboardConfig, invalid


class AgentConfig(OnboardConfig, frozen=True):
    """The agent of one drone: its autopilot link."""

    autopilot: Annotated[str, msgspec.Meta(min_length=1, max_length=512)]
    """The autopilot's MAVLink connection string, e.g. udpout:127.0.0.1:5762."""

    def __post_init__(self) -> None:
        super().__post_init__()
        try:
            endpoint = parse_connection(self.autopilot)
        except ConnectionStringError as error:
            raise invalid("autopilot", str(error)) from None
        if endpoint.protocol != "mavlink":
            raise invalid("autopilot", f"{self.autopilot!r}: an autopilot speaks MAVLink")
