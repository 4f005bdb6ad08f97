"""`RouterConfig`: what `radswarm router` (or a node's `[router]`) sets, validated once."""

from __future__ import annotations

from typing import Literal

import msgspec

from shared.mesh.profiles import validate_endpoint
from shared.service_config import Id, LogLevel, invalid


class RouterConfig(msgspec.Struct, kw_only=True, frozen=True, forbid_unknown_fields=True):
    """A Zenoh router: where it listens, whom it dials, and its secure profile if any."""

    listen: tuple[str, ...] | None = None
    """None: tcp/127.0.0.1:7447, or tls/127.0.0.1:7447 with a PKI."""
    connect: tuple[str, ...] = ()
    pki: str | None = None
    """The fleet PKI directory: the secure profile (mutual TLS, access control)."""
    role: Literal["ground", "drone"] | None = None
    id: Id | None = None
    """This router's id (its certificate is ROLE-ID)."""
    fleet: Id | None = None
    log_level: LogLevel = "info"

    def __post_init__(self) -> None:
        for name in ("listen", "connect"):
            for endpoint in getattr(self, name) or ():
                try:
                    validate_endpoint(endpoint)
                except ValueError as error:
                    raise invalid(name, str(error)) from None
        secure = {"role": self.role, "id": self.id, "fleet": self.fleet}
        if self.pki is None:
            given = [name for name, value in secure.items() if value is not None]
            if given:
                raise invalid(given[0], "only in the secure profile, which needs pki")
        else:
            missing = [name for name, value in secure.items() if value is None]
            if missing:
                raise invalid("pki", f"the secure profile needs {', '.join(missing)} as well")
