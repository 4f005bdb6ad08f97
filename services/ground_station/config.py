"""`GroundStationConfig`: what `radswarm ground` (or `[ground_station]`) sets, validated once."""

from __future__ import annotations

from typing import Annotated

import msgspec

from services.ground_station.dashboard.address import parse_http_address
from shared.config import ConfigError, apply_overrides
from shared.service_config import ServiceConfig, invalid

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
    http: Annotated[str, msgspec.Meta(min_length=1, max_length=300)] | None = None
    """`HOST:PORT` of the live dashboard and console (port 0: any free port); None: none."""
    staged: bool = False
    """Serve the mission in mode hold until an operator starts it from the console."""
    operators: Path_ | None = None
    """The console's operators file; None: only a one-time login works."""
    one_time_login: bool = False
    """Log a one-time login URL with 'dashboard up'."""
    tls_cert: Path_ | None = None
    tls_key: Path_ | None = None
    """Serve the console over HTTPS with this certificate and key (given together)."""
    live_sources: bool = True
    """Re-estimate the sources live and publish them on `rs/{f}/ground/sources`."""
    refine_s: Annotated[float, msgspec.Meta(ge=0.0, le=86400.0)] = 0.0
    """Spare flight time after the main mission, spent orbiting the least certain source
    estimate (the automatic refiner); 0: off."""
    refine_after_s: Annotated[float, msgspec.Meta(ge=0.0, le=86400.0)] | None = None
    """A contour or seek mission's length before the refinement (a survey's is its lanes)."""
    refine_orbit_cps: Annotated[float, msgspec.Meta(gt=0.0, le=1e7)] = 5000.0
    """Gross counts/s the refined source alone should give on the orbit (sets its radius)."""

    @property
    def http_address(self) -> tuple[str, int] | None:
        """The dashboard's (host, port), or None."""
        return None if self.http is None else parse_http_address(self.http)

    def __post_init__(self) -> None:
        super().__post_init__()
        try:
            apply_overrides({}, self.overrides)
        except ConfigError as error:
            raise invalid("overrides", str(error)) from None
        if (self.tls_cert is None) != (self.tls_key is None):
            raise invalid("tls_cert", "the certificate and its key (tls_key) go together")
        if self.http is not None:
            try:
                parse_http_address(self.http)
            except ValueError as error:
                raise invalid("http", str(error)) from None
        if self.refine_s > 0 and not self.live_sources:
            raise invalid("refine_s", "the refinement needs the live source estimate")
        if self.staged and self.http is None:
            raise invalid("staged", "needs a dashboard address (the console starts the mission)")
