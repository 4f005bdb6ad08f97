"""The wire schema: every type round-trips, and decoding rejects what it must, saying where."""

from __future__ import annotations

import json
import re

import msgspec
import msgspec.inspect as mi
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from shared.ids import ID_PATTERN
from shared.mesh.codec import ANY_DECODER, Codec, encode
from shared.messages import (
    _ID_FIELDS,
    ALL_MESSAGES,
    CountBatch,
    Geofence,
    Message,
    Mission,
    Slot,
    SwarmState,
    json_schemas,
)
from tests.strategies import messages


@pytest.mark.parametrize("message_type", ALL_MESSAGES, ids=lambda t: t.__name__)
@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_every_schema_round_trips(message_type: type[Message], data: st.DataObject) -> None:
    message = data.draw(messages(message_type))
    payload = encode(message)
    assert Codec(message_type).decode(payload) == message
    assert ANY_DECODER.decode(payload) == message


def _count_batch(**changes: object) -> dict[str, object]:
    base = CountBatch(
        t_ns=1,
        seq=0,
        uas_id="uas1",
        sensor_id="czt-1",
        duration_ns=100_000_000,
        live_time_s=0.099,
        gross_counts=12,
        gross_rate_cps=121.2,
    )
    return {**msgspec.to_builtins(base), **changes}


@pytest.mark.parametrize(
    ("changes", "path"),
    [
        ({"seq": -1}, "$.seq"),
        ({"t_ns": "soon"}, "$.t_ns"),
        ({"uas_id": "uas/*"}, "uas_id 'uas/*'"),
        ({"uas_id": "uas1\n"}, "uas_id 'uas1\\n'"),
        ({"uas_id": ""}, "$.uas_id"),
        ({"gross_rate_cps": float("nan")}, "$.gross_rate_cps"),
        ({"live_time_s": float("inf")}, "$.live_time_s"),
        ({"duration_ns": 0}, "$.duration_ns"),
        ({"rois": [{"name": "x", "lo_keV": 1.0}]}, "$.rois[0]"),
    ],
)
def test_bad_fields_are_rejected_with_their_path(changes: dict[str, object], path: str) -> None:
    payload = msgspec.msgpack.encode(_count_batch(**changes))
    with pytest.raises(msgspec.ValidationError, match=re.escape(path)):
        Codec(CountBatch).decode(payload)


def test_unknown_major_version_is_rejected() -> None:
    payload = msgspec.msgpack.encode(_count_batch(version=2))
    with pytest.raises(msgspec.ValidationError, match=r"Invalid enum value 2 - at `\$\.version`"):
        Codec(CountBatch).decode(payload)


def test_unknown_fields_from_newer_publishers_are_ignored() -> None:
    payload = msgspec.msgpack.encode(_count_batch(new_field_from_the_future=1))
    assert Codec(CountBatch).decode(payload).gross_counts == 12


def test_wrong_schema_tag_is_rejected() -> None:
    payload = msgspec.msgpack.encode(_count_batch(schema="nav_fix"))
    with pytest.raises(msgspec.ValidationError):
        Codec(CountBatch).decode(payload)


def test_geofence_and_mission_cross_field_rules() -> None:
    with pytest.raises(msgspec.ValidationError, match="min must be below max"):
        msgspec.convert(
            {"min_east_m": 5, "max_east_m": 1, "min_north_m": 0, "max_north_m": 1}, Geofence
        )
    mission = {
        "schema": "mission",
        "t_ns": 0,
        "seq": 0,
        "fleet_id": "f",
        "mission_id": "m",
        "mode": "contour",
        "datum_lat_deg": 0,
        "datum_lon_deg": 0,
        "datum_alt_m": 0,
        "altitude_m": 10,
        "geofence": {"min_east_m": 0, "max_east_m": 1, "min_north_m": 0, "max_north_m": 1},
    }
    with pytest.raises(msgspec.ValidationError, match="contour_cps"):
        msgspec.convert(mission, Mission)
    mission["contour_cps"] = 50.0
    fence = mission["geofence"]
    assert isinstance(fence, dict)
    fence["max_up_m"] = 10.0  # the altitude may equal the ceiling ...
    assert msgspec.convert(mission, Mission).altitude_m == 10.0
    fence["max_up_m"] = 9.5  # ... but never exceed it
    with pytest.raises(msgspec.ValidationError, match=r"altitude_m 10\.0 exceeds .* max_up_m 9\.5"):
        msgspec.convert(mission, Mission)


def test_json_schema_covers_every_message() -> None:
    schema = json_schemas()
    assert {ref["$ref"].rsplit("/", 1)[1] for ref in schema["oneOf"]} == {
        t.__name__ for t in ALL_MESSAGES
    }
    assert schema["$defs"]["CountBatch"]["properties"]["seq"]["minimum"] == 0
    json.dumps(schema)


def _id_fields_in_schema() -> dict[type, set[str]]:
    """Every struct reachable from the wire schema, with the fields whose type is an `Id`."""
    found: dict[type, set[str]] = {}

    def is_id(info: mi.Type) -> bool:
        if isinstance(info, mi.ListType):
            return is_id(info.item_type)
        if isinstance(info, mi.Metadata):
            return (info.extra_json_schema or {}).get("pattern") == ID_PATTERN or is_id(info.type)
        return False

    def walk(info: mi.Type) -> None:
        if isinstance(info, mi.Metadata):
            walk(info.type)
        elif isinstance(info, mi.ListType | mi.UnionType):
            for inner in [info.item_type] if isinstance(info, mi.ListType) else info.types:
                walk(inner)
        elif isinstance(info, mi.StructType) and info.cls not in found:
            found[info.cls] = {f.name for f in info.fields if is_id(f.type)}
            for field in info.fields:
                walk(field.type)

    for info in mi.multi_type_info(ALL_MESSAGES):
        walk(info)
    return found


def test_every_id_field_is_checked_on_decode() -> None:
    """A struct with an id field but no `__post_init__` check would let `uas/*` through."""
    for struct_type, names in _id_fields_in_schema().items():
        if names:
            assert set(_ID_FIELDS.get(struct_type, ())) == names, struct_type.__name__
            assert "__post_init__" in vars(struct_type) or issubclass(struct_type, Message)


def test_bad_ids_in_lists_and_nested_structs_are_rejected() -> None:
    state = msgspec.to_builtins(
        SwarmState(
            t_ns=1, seq=0, brain_id="b1", mode="seek", members=["u1", "u2"], t_avg_cps=1.0,
            grad_east_cps_per_m=0.0, grad_north_cps_per_m=0.0, theta_h_rad=0.0, heading_rad=0.0,
            error_cps=0.0, r_c=0.0, spin_rate_radps=0.0,
        )
    )  # fmt: skip
    state["members"] = ["u1", "u2/**"]
    with pytest.raises(msgspec.ValidationError, match=re.escape("members 'u2/**'")):
        Codec(SwarmState).decode(msgspec.msgpack.encode(state))
    with pytest.raises(ValueError, match=re.escape("uas_id 'u#1'")):
        Slot(uas_id="u#1", index=0, east_m=0.0, north_m=0.0)
