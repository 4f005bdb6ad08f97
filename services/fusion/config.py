"""`FusionServiceConfig`: everything `radswarm fusion` (or `[fusion]`) sets, validated once."""

from __future__ import annotations

from typing import Annotated

import msgspec

from shared.service_config import Geodetic, OnboardConfig, invalid
from shared.transport import ConnectionStringError, parse_connection


class FusionServiceConfig(OnboardConfig, frozen=True):
    """The fusion service of one drone."""

    nav: Annotated[str, msgspec.Meta(min_length=1, max_length=512)]
    """The navigation source's connection string (MAVLink or SBP, docs/navigation.md)."""
    store: str | None = None
    """The sqlite store; None: `$STATE_DIRECTORY/fused-{uas}.sqlite` under systemd, else ./."""
    datum: Geodetic | None = None
    """The fleet ENU datum; None: the mission's, from the ground station."""
    max_gap_s: Annotated[float, msgspec.Meta(gt=0.0, le=10.0)] = 0.25
    """Bracketing fixes further apart than this make a measurement stale."""

    def __post_init__(self) -> None:
        super().__post_init__()
        try:
            parse_connection(self.nav)
        except ConnectionStringError as error:
            raise invalid("nav", str(error)) from None
