"""The shared part of every service's config and the error it gives: the field, then why."""

from __future__ import annotations

import msgspec
import pytest

from shared.service_config import (
    ID_RULE,
    OnboardConfig,
    ServiceConfig,
    check_rois,
    decode_config,
    error_field,
)


def _error(config_type: type[msgspec.Struct], **fields: object) -> tuple[str | None, str]:
    with pytest.raises(msgspec.ValidationError) as info:
        decode_config(config_type, fields)
    return error_field(info.value)


def test_defaults_and_a_valid_onboard_config() -> None:
    config = decode_config(OnboardConfig, {"uas": "u1"})
    assert (config.fleet, config.router, config.log_level) == (
        "default", "tcp/127.0.0.1:7447", "info",
    )  # fmt: skip


@pytest.mark.parametrize(
    ("fields", "field", "reason"),
    [
        ({"uas": "u/1"}, "uas", ID_RULE),
        ({"uas": "u1", "fleet": "a b"}, "fleet", ID_RULE),
        ({"uas": "u1", "router": "tcp/nohost"}, "router", "HOST:PORT"),
        ({"uas": "u1", "router": "ftp/h:1"}, "router", "not a Zenoh endpoint"),
        ({"uas": "u1", "log_level": "loud"}, "log_level", "Invalid enum value 'loud'"),
        ({}, None, "missing required field `uas`"),
    ],
)
def test_errors_name_the_field(fields: dict, field: str | None, reason: str) -> None:
    got_field, got_reason = _error(OnboardConfig, **fields)
    assert got_field == field and reason in got_reason
    assert "$." not in got_reason


def test_rois_are_unique_and_few() -> None:
    check_rois(None)
    check_rois((("a", 1.0), ("b", 2.0)))
    with pytest.raises(ValueError, match=r"repeated: a - at `\$\.roi`"):
        check_rois((("a", 1.0), ("a", 2.0)))
    with pytest.raises(ValueError, match="at most 64"):
        check_rois(tuple((f"r{i}", 100.0 + i) for i in range(65)))


def test_a_service_config_has_no_uas() -> None:
    assert not hasattr(decode_config(ServiceConfig, {}), "uas")
    assert _error(ServiceConfig, uas="u1")[1].startswith("Object contains unknown field")
