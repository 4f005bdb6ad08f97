"""The key-expression layout of the mesh: one function per key, and the parser back.

The table of keys is in docs/architecture.md.

Every function validates its ids (see `shared.ids`), so a bad id is an error here and can never
produce a key that matches more than it should. Wildcards are only produced on purpose, by
passing the `ANY` sentinel instead of an id (for subscriptions and liveliness queries).

    rs/{f}/uas/{u}/alive                      UAS agent present        liveliness token
    rs/{f}/uas/{u}/svc/{name}                 a service is up          liveliness token
    rs/{f}/uas/{u}/sensor/{s}                 sensor plugged           liveliness token
    rs/{f}/uas/{u}/sensor/{s}/info            model, serial, cal.      queryable
    rs/{f}/uas/{u}/sensor/{s}/counts          count batches            pub/sub
    rs/{f}/uas/{u}/sensor/{s}/spectrum        accumulated spectrum     pub/sub + queryable
    rs/{f}/uas/{u}/sensor/{s}/peaks           peaks + isotope IDs      pub/sub
    rs/{f}/uas/{u}/sensor/{s}/psd             PSD summary (CLYC)       pub/sub
    rs/{f}/uas/{u}/nav/fix                    RTK position, 20 Hz      pub/sub
    rs/{f}/uas/{u}/fused                      geotagged measurement    pub/sub + history queryable
    rs/{f}/uas/{u}/health                     service health           pub/sub
    rs/{f}/uas/{u}/preflight                  go/no-go checks          queryable
    rs/{f}/uas/{u}/returning                  left the formation       liveliness token
    rs/{f}/ground/svc/{name}                  a ground service is up   liveliness token
    rs/{f}/ground/health                      ground service health    pub/sub
    rs/{f}/ground/sources                     live source estimates    pub/sub
    rs/{f}/swarm/cmd                          formation command        pub/sub
    rs/{f}/swarm/state                        T_avg, gradient, mode    pub/sub
    rs/{f}/swarm/candidate/{b}                a brain replica is up    liveliness token
    rs/{f}/swarm/leader/{b}                   the active brain replica liveliness token
    rs/{f}/mission                            mission parameters       put + queryable
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Final, Literal

from shared.ids import InvalidIdError, validate_id

ROOT: Final = "rs"


class _AnyId:
    """Sentinel for 'any id' in a key pattern: the only way to get a wildcard chunk."""

    def __repr__(self) -> str:
        return "ANY"


ANY: Final = _AnyId()
IdOrAny = str | _AnyId

SENSOR_STREAMS: Final = ("info", "counts", "spectrum", "peaks", "psd")
SensorStream = Literal["info", "counts", "spectrum", "peaks", "psd"]


def _chunk(value: IdOrAny, what: str) -> str:
    if isinstance(value, _AnyId):
        return "*"
    return validate_id(value, what)


def _name(value: IdOrAny) -> str:
    return _chunk(value, "service name")


def fleet_prefix(fleet: IdOrAny) -> str:
    """`rs/{f}`: the root of one fleet."""
    return f"{ROOT}/{_chunk(fleet, 'fleet id')}"


def fleet_all(fleet: IdOrAny) -> str:
    """`rs/{f}/**`: everything of a fleet (for `radswarm tap` and the recorder)."""
    return f"{fleet_prefix(fleet)}/**"


def uas_prefix(fleet: IdOrAny, uas: IdOrAny) -> str:
    """`rs/{f}/uas/{u}`: the root of one UAS."""
    return f"{fleet_prefix(fleet)}/uas/{_chunk(uas, 'UAS id')}"


def uas_alive(fleet: IdOrAny, uas: IdOrAny) -> str:
    """Liveliness token of a UAS agent."""
    return f"{uas_prefix(fleet, uas)}/alive"


def service_token(fleet: IdOrAny, uas: IdOrAny, name: IdOrAny) -> str:
    """Liveliness token of an onboard service."""
    return f"{uas_prefix(fleet, uas)}/svc/{_name(name)}"


def ground_service_token(fleet: IdOrAny, name: IdOrAny) -> str:
    """Liveliness token of a ground service (brain, ground station)."""
    return f"{fleet_prefix(fleet)}/ground/svc/{_name(name)}"


def sensor_token(fleet: IdOrAny, uas: IdOrAny, sensor: IdOrAny) -> str:
    """Liveliness token of a plugged sensor (hot swap)."""
    return f"{uas_prefix(fleet, uas)}/sensor/{_chunk(sensor, 'sensor id')}"


def sensor_info(fleet: IdOrAny, uas: IdOrAny, sensor: IdOrAny) -> str:
    """Queryable with the sensor's model, serial and calibration."""
    return f"{sensor_token(fleet, uas, sensor)}/info"


def sensor_counts(fleet: IdOrAny, uas: IdOrAny, sensor: IdOrAny) -> str:
    """Count batches of a sensor."""
    return f"{sensor_token(fleet, uas, sensor)}/counts"


def sensor_spectrum(fleet: IdOrAny, uas: IdOrAny, sensor: IdOrAny) -> str:
    """Accumulated spectrum of a sensor (published and queryable)."""
    return f"{sensor_token(fleet, uas, sensor)}/spectrum"


def sensor_peaks(fleet: IdOrAny, uas: IdOrAny, sensor: IdOrAny) -> str:
    """Peaks and nuclide identifications of a sensor."""
    return f"{sensor_token(fleet, uas, sensor)}/peaks"


def sensor_psd(fleet: IdOrAny, uas: IdOrAny, sensor: IdOrAny) -> str:
    """Pulse-shape discrimination summary of a CLYC sensor."""
    return f"{sensor_token(fleet, uas, sensor)}/psd"


def nav_fix(fleet: IdOrAny, uas: IdOrAny) -> str:
    """Position fixes of a UAS."""
    return f"{uas_prefix(fleet, uas)}/nav/fix"


def fused(fleet: IdOrAny, uas: IdOrAny) -> str:
    """Geotagged measurements of a UAS (published, and served as history by seq range)."""
    return f"{uas_prefix(fleet, uas)}/fused"


def health(fleet: IdOrAny, uas: IdOrAny) -> str:
    """Health of the services of a UAS."""
    return f"{uas_prefix(fleet, uas)}/health"


def preflight(fleet: IdOrAny, uas: IdOrAny) -> str:
    """Queryable of a UAS's preflight checks (answered by its agent)."""
    return f"{uas_prefix(fleet, uas)}/preflight"


def uas_returning(fleet: IdOrAny, uas: IdOrAny) -> str:
    """Liveliness token of a UAS that left the formation on its own (battery below the
    mission's reserve): the brain gives it no slot, as for a lost drone."""
    return f"{uas_prefix(fleet, uas)}/returning"


def ground_health(fleet: IdOrAny) -> str:
    """Health of the ground services."""
    return f"{fleet_prefix(fleet)}/ground/health"


def ground_sources(fleet: IdOrAny) -> str:
    """The ground station's live source estimates (`SourceEstimates`)."""
    return f"{fleet_prefix(fleet)}/ground/sources"


def swarm_cmd(fleet: IdOrAny) -> str:
    """Formation commands of the active brain."""
    return f"{fleet_prefix(fleet)}/swarm/cmd"


def swarm_state(fleet: IdOrAny) -> str:
    """The brain's estimate and control state."""
    return f"{fleet_prefix(fleet)}/swarm/state"


def swarm_candidate(fleet: IdOrAny, brain: IdOrAny) -> str:
    """Liveliness token of a brain replica that is up (active or standby)."""
    return f"{fleet_prefix(fleet)}/swarm/candidate/{_chunk(brain, 'brain id')}"


def swarm_leader(fleet: IdOrAny, brain: IdOrAny) -> str:
    """Liveliness token held by the active brain replica only."""
    return f"{fleet_prefix(fleet)}/swarm/leader/{_chunk(brain, 'brain id')}"


def mission(fleet: IdOrAny) -> str:
    """Mission parameters (put by the ground, served by a queryable)."""
    return f"{fleet_prefix(fleet)}/mission"


# --- parsing back ----------------------------------------------------------------------------

KeyKind = Literal[
    "uas_alive",
    "service",
    "ground_service",
    "sensor",
    "sensor_stream",
    "nav_fix",
    "fused",
    "health",
    "preflight",
    "uas_returning",
    "ground_health",
    "ground_sources",
    "swarm_cmd",
    "swarm_state",
    "swarm_candidate",
    "swarm_leader",
    "mission",
]


@dataclass(frozen=True, slots=True)
class ParsedKey:
    """What a concrete key is about; fields not part of the key are empty strings."""

    kind: KeyKind
    fleet: str
    uas: str = ""
    sensor: str = ""
    service: str = ""
    stream: str = ""


class UnknownKeyError(ValueError):
    """A key that is not part of the radswarm layout."""


_FLEET_KEYS: Final[dict[tuple[str, ...], KeyKind]] = {
    ("swarm", "cmd"): "swarm_cmd",
    ("swarm", "state"): "swarm_state",
    ("mission",): "mission",
    ("ground", "health"): "ground_health",
    ("ground", "sources"): "ground_sources",
}
_UAS_KEYS: Final[dict[tuple[str, ...], KeyKind]] = {
    ("alive",): "uas_alive",
    ("nav", "fix"): "nav_fix",
    ("fused",): "fused",
    ("health",): "health",
    ("preflight",): "preflight",
    ("returning",): "uas_returning",
}


def parse_key(key: str) -> ParsedKey:
    """Parse a concrete radswarm key back into its parts; raise `UnknownKeyError` otherwise."""
    chunks = key.split("/")
    if len(chunks) < 3 or chunks[0] != ROOT:
        raise UnknownKeyError(f"{key!r} is not a radswarm key (expected 'rs/{{fleet}}/...')")
    try:
        fleet = validate_id(chunks[1], "fleet id")
        rest = tuple(chunks[2:])
        if rest in _FLEET_KEYS:
            return ParsedKey(_FLEET_KEYS[rest], fleet)
        if len(rest) == 3 and rest[:2] == ("ground", "svc"):
            return ParsedKey("ground_service", fleet, service=validate_id(rest[2], "service"))
        if len(rest) == 3 and rest[0] == "swarm" and rest[1] in ("candidate", "leader"):
            kind: KeyKind = "swarm_candidate" if rest[1] == "candidate" else "swarm_leader"
            return ParsedKey(kind, fleet, service=validate_id(rest[2], "brain id"))
        if rest[0] == "uas" and len(rest) >= 3:
            return _parse_uas_key(fleet, validate_id(rest[1], "UAS id"), rest[2:], key)
    except InvalidIdError as error:
        raise UnknownKeyError(f"{key!r}: {error}") from error
    raise UnknownKeyError(f"{key!r} is not a radswarm key")


def _parse_uas_key(fleet: str, uas: str, rest: tuple[str, ...], key: str) -> ParsedKey:
    if rest in _UAS_KEYS:
        return ParsedKey(_UAS_KEYS[rest], fleet, uas=uas)
    if len(rest) == 2 and rest[0] == "svc":
        return ParsedKey("service", fleet, uas=uas, service=validate_id(rest[1], "service"))
    if rest[0] == "sensor" and len(rest) in (2, 3):
        sensor = validate_id(rest[1], "sensor id")
        if len(rest) == 2:
            return ParsedKey("sensor", fleet, uas=uas, sensor=sensor)
        if rest[2] in SENSOR_STREAMS:
            return ParsedKey("sensor_stream", fleet, uas=uas, sensor=sensor, stream=rest[2])
    raise UnknownKeyError(f"{key!r} is not a radswarm key")
