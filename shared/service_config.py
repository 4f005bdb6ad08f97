"""What every service's config has in common, and the one way a config is validated.

Every service takes one msgspec Struct (`services/<name>/config.py`); its launcher builds it
from flags or from the node's TOML and calls `decode_config`, so the constraints (`Meta` on each
field, `__post_init__` for the rules between fields) are checked once, in one place, whatever
the source. A `ValidationError` names the field (`... - at $.max_gap_s`); `error_field` splits
it off so the launcher can say which flag or TOML key it came from.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from typing import Annotated, Any, Literal, TypeVar

import msgspec

from shared.ids import ID_PATTERN
from shared.mesh.profiles import DEFAULT_ROUTER, validate_endpoint

Id = Annotated[str, msgspec.Meta(pattern=ID_PATTERN)]
"""A fleet, UAS, brain or sensor id (shared/ids.py)."""
ID_RULE = (
    "not an id: ASCII letters, digits, '_', '-', '.', starting with a letter or digit, "
    "at most 64 characters"
)
LogLevel = Literal["debug", "info", "warning"]
Seconds = Annotated[float, msgspec.Meta(gt=0.0, le=3600.0)]
"""A duration in (0, 3600] s."""
RoiEnergy = Annotated[float, msgspec.Meta(gt=0.0, le=10_000.0)]
Roi = tuple[Id, RoiEnergy]
"""A region of interest: its name and line energy in keV (KEV ± 1.5 FWHM)."""
Latitude = Annotated[float, msgspec.Meta(ge=-90.0, le=90.0)]
Longitude = Annotated[float, msgspec.Meta(ge=-180.0, le=180.0)]
Altitude = Annotated[float, msgspec.Meta(ge=-1000.0, le=100_000.0)]
Geodetic = tuple[Latitude, Longitude, Altitude]
"""WGS-84 latitude, longitude (degrees) and ellipsoidal height (m)."""

MAX_ROIS = 64
"""A count batch carries at most 64 ROIs."""

C = TypeVar("C", bound=msgspec.Struct)

_AT = re.compile(r" - at `\$\.([A-Za-z_][A-Za-z0-9_]*)[^`]*`$")


def invalid(field: str, message: str) -> ValueError:
    """An error from a `__post_init__` rule, naming `field` the way msgspec names its own."""
    return ValueError(f"{message} - at `$.{field}`")


def check_rois(rois: tuple[Roi, ...] | None) -> None:
    """ROI names are unique (they key the count batch's rates) and at most `MAX_ROIS`."""
    if rois is None:
        return
    names = [name for name, _ in rois]
    repeated = sorted({n for n in names if names.count(n) > 1})
    if repeated:
        raise invalid("roi", f"ROI names must be unique, repeated: {', '.join(repeated)}")
    if len(names) > MAX_ROIS:
        raise invalid("roi", f"at most {MAX_ROIS} ROIs fit a count batch, got {len(names)}")


def error_field(error: msgspec.ValidationError | ValueError) -> tuple[str | None, str]:
    """Split a validation error into the top-level field it is about (if any) and the reason."""
    text = str(error)
    match = _AT.search(text)
    if match is None:
        return None, text
    reason = text[: match.start()]
    if ID_PATTERN in reason.replace("\\\\", "\\"):
        reason = ID_RULE
    return match.group(1), reason


def decode_config(config_type: type[C], fields: Mapping[str, Any]) -> C:
    """Validate `fields` into `config_type`; raises `msgspec.ValidationError` naming the field."""
    return msgspec.convert(dict(fields), config_type, strict=True)


class ServiceConfig(msgspec.Struct, kw_only=True, frozen=True, forbid_unknown_fields=True):
    """The mesh side of every service: its fleet, the router it dials, its log level.

    The secure profile is not here: `--pki`/`--identity` (or the node's `[security]`) are put
    in the environment, where the runtime's session factory and any child process read them.
    """

    fleet: Id = "default"
    router: str = DEFAULT_ROUTER
    log_level: LogLevel = "info"

    def __post_init__(self) -> None:
        try:
            validate_endpoint(self.router)
        except ValueError as error:
            raise invalid("router", str(error)) from None


class OnboardConfig(ServiceConfig, frozen=True):
    """An onboard service also names its UAS."""

    uas: Id
