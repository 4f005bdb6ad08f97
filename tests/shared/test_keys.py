"""Key layout: one function per key, parse back, and ids that cannot widen a key."""

from __future__ import annotations

import pytest

from shared import keys
from shared.ids import InvalidIdError, sensor_id, validate_id


def test_key_table() -> None:
    assert keys.uas_alive("f1", "u1") == "rs/f1/uas/u1/alive"
    assert keys.service_token("f1", "u1", "fusion") == "rs/f1/uas/u1/svc/fusion"
    assert keys.sensor_token("f1", "u1", "czt-7") == "rs/f1/uas/u1/sensor/czt-7"
    assert keys.sensor_info("f1", "u1", "czt-7") == "rs/f1/uas/u1/sensor/czt-7/info"
    assert keys.sensor_counts("f1", "u1", "czt-7") == "rs/f1/uas/u1/sensor/czt-7/counts"
    assert keys.sensor_spectrum("f1", "u1", "czt-7") == "rs/f1/uas/u1/sensor/czt-7/spectrum"
    assert keys.sensor_peaks("f1", "u1", "czt-7") == "rs/f1/uas/u1/sensor/czt-7/peaks"
    assert keys.nav_fix("f1", "u1") == "rs/f1/uas/u1/nav/fix"
    assert keys.fused("f1", "u1") == "rs/f1/uas/u1/fused"
    assert keys.health("f1", "u1") == "rs/f1/uas/u1/health"
    assert keys.swarm_cmd("f1") == "rs/f1/swarm/cmd"
    assert keys.swarm_state("f1") == "rs/f1/swarm/state"
    assert keys.mission("f1") == "rs/f1/mission"
    assert keys.ground_sources("f1") == "rs/f1/ground/sources"


def test_wildcards_only_through_any() -> None:
    assert keys.fused("f1", keys.ANY) == "rs/f1/uas/*/fused"
    assert keys.sensor_token("f1", keys.ANY, keys.ANY) == "rs/f1/uas/*/sensor/*"
    assert keys.fleet_all("f1") == "rs/f1/**"


@pytest.mark.parametrize(
    "bad", ["", "a/b", "*", "**", "a*", "$*", "a#b", "a?b", "@admin", " x", "-x", "x" * 65, "é"]
)
def test_bad_ids_are_errors(bad: str) -> None:
    with pytest.raises(InvalidIdError):
        validate_id(bad)
    with pytest.raises(InvalidIdError):
        keys.fused("f1", bad)


def test_sensor_id_from_hardware_serial() -> None:
    assert sensor_id("czt", "GR1 A/123") == "czt-GR1_A_123"
    assert sensor_id("clyc", "") == "clyc-unknown"


@pytest.mark.parametrize(
    ("key", "expected"),
    [
        ("rs/f1/uas/u1/alive", keys.ParsedKey("uas_alive", "f1", uas="u1")),
        ("rs/f1/uas/u1/svc/fusion", keys.ParsedKey("service", "f1", uas="u1", service="fusion")),
        ("rs/f1/uas/u1/sensor/czt-7", keys.ParsedKey("sensor", "f1", uas="u1", sensor="czt-7")),
        (
            "rs/f1/uas/u1/sensor/czt-7/counts",
            keys.ParsedKey("sensor_stream", "f1", uas="u1", sensor="czt-7", stream="counts"),
        ),
        ("rs/f1/uas/u1/nav/fix", keys.ParsedKey("nav_fix", "f1", uas="u1")),
        ("rs/f1/uas/u1/fused", keys.ParsedKey("fused", "f1", uas="u1")),
        ("rs/f1/ground/svc/brain", keys.ParsedKey("ground_service", "f1", service="brain")),
        ("rs/f1/ground/sources", keys.ParsedKey("ground_sources", "f1")),
        ("rs/f1/swarm/cmd", keys.ParsedKey("swarm_cmd", "f1")),
        ("rs/f1/mission", keys.ParsedKey("mission", "f1")),
        ("rs/f1/swarm/leader/b1", keys.ParsedKey("swarm_leader", "f1", service="b1")),
        ("rs/f1/swarm/candidate/b2", keys.ParsedKey("swarm_candidate", "f1", service="b2")),
    ],
)
def test_parse_back(key: str, expected: keys.ParsedKey) -> None:
    assert keys.parse_key(key) == expected


@pytest.mark.parametrize(
    "key", ["rs", "xx/f1/mission", "rs/f1/uas/u1", "rs/f1/uas/u1/sensor/s/bogus", "rs/*/mission"]
)
def test_parse_rejects_foreign_keys(key: str) -> None:
    with pytest.raises(keys.UnknownKeyError):
        keys.parse_key(key)
