"""Mission mode `refine`: the orbit it asks for must be flyable whole inside the geofence."""

from __future__ import annotations

import msgspec
import pytest

from shared.messages import Mission, json_schemas

FENCE = {"min_east_m": -50, "max_east_m": 50, "min_north_m": -20, "max_north_m": 60}


def _mission(**changes: object) -> dict[str, object]:
    base: dict[str, object] = {
        "schema": "mission", "t_ns": 0, "seq": 0, "fleet_id": "f", "mission_id": "m",
        "mode": "refine", "datum_lat_deg": 0, "datum_lon_deg": 0, "datum_alt_m": 0,
        "altitude_m": 10, "geofence": FENCE, "refine_east_m": 26.0, "refine_north_m": 38.0,
        "refine_radius_m": 3.5, "refine_channel": "cs137_662",
    }  # fmt: skip
    return {**base, **changes}


def test_a_refine_mission_carries_its_target() -> None:
    mission = msgspec.convert(_mission(), Mission)
    assert (mission.refine_east_m, mission.refine_north_m, mission.refine_radius_m) == (
        26.0, 38.0, 3.5,
    )  # fmt: skip
    assert mission.refine_channel == "cs137_662"


def test_defaults_leave_other_missions_unchanged() -> None:
    data = _mission(mode="seek")
    for name in ("refine_east_m", "refine_north_m", "refine_radius_m", "refine_channel"):
        del data[name]
    mission = msgspec.convert(data, Mission)
    assert (mission.refine_east_m, mission.refine_north_m, mission.refine_radius_m) == (0, 0, 0)
    assert mission.refine_channel == ""


@pytest.mark.parametrize(
    ("changes", "match"),
    [
        ({"refine_radius_m": 0.0}, "refine_radius_m > 0"),
        ({"refine_east_m": 48.0}, "refine_east_m, refine_north_m, refine_radius_m"),
        ({"refine_north_m": -18.0}, "leaves the geofence"),
        ({"refine_radius_m": 1001.0}, r"Expected `float` <= 1000.0 - at `\$.refine_radius_m`"),
        ({"refine_radius_m": -1.0}, r"at `\$.refine_radius_m`"),
        ({"refine_east_m": 2e7}, r"at `\$.refine_east_m`"),
        ({"refine_channel": "x" * 65}, r"at `\$.refine_channel`"),
    ],
)
def test_bad_orbits_are_refused_naming_the_field(changes: dict, match: str) -> None:
    with pytest.raises(msgspec.ValidationError, match=match):
        msgspec.convert(_mission(**changes), Mission)


def test_an_orbit_touching_the_fence_is_accepted() -> None:
    msgspec.convert(_mission(refine_east_m=46.5, refine_north_m=-16.5), Mission)


def test_the_schema_shows_mode_refine_and_its_fields() -> None:
    mission = json_schemas()["$defs"]["Mission"]
    assert "refine" in mission["properties"]["mode"]["enum"]
    for name in ("refine_east_m", "refine_north_m", "refine_radius_m", "refine_channel"):
        assert name in mission["properties"]
