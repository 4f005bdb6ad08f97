"""metrics.json's `refine` entry from the recorded mission revisions, and the main mission's
end that the contour scores stop at."""

from __future__ import annotations

import msgspec
import pytest

from services.ground_station.refine_products import main_mission_end_ns, refine_entry
from shared.messages import Geofence, Mission, Recall

S = 1_000_000_000
T0 = 1_700_000_000 * S
FENCE = Geofence(min_east_m=-100, min_north_m=-100, max_east_m=100, max_north_m=100)
PLAN = Mission(
    t_ns=T0, seq=0, fleet_id="f", mission_id="m1", mode="contour", datum_lat_deg=36.0,
    datum_lon_deg=-115.0, datum_alt_m=700.0, altitude_m=10.0, contour_cps=400.0, geofence=FENCE,
)  # fmt: skip


def _rev(t_s: float, seq: int, mode: str = "refine", target=(26.0, 38.0, 3.5), **kw) -> Mission:
    e, n, r = target if mode == "refine" else (0.0, 0.0, 0.0)
    return msgspec.structs.replace(
        PLAN, t_ns=T0 + round(t_s * S), seq=seq, mode=mode, refine_east_m=e, refine_north_m=n,
        refine_radius_m=r, issued_by=kw.pop("issued_by", "auto-refiner"), **kw,
    )  # fmt: skip


def test_no_refinement_no_entry() -> None:
    assert main_mission_end_ns([PLAN]) is None
    assert refine_entry([PLAN, _rev(50, 1, "hold")], T0 + 100 * S) is None


def test_legs_from_the_revisions_a_recall_keeps_a_leg() -> None:
    revisions = [
        PLAN,
        _rev(100, 1),
        _rev(110, 2, recalled=[Recall("u2", "rtl")], issued_by="alice"),  # same orbit
        _rev(125, 3, target=(35.0, 28.0, 4.0)),
        _rev(150, 4, "contour"),
        _rev(150, 4, "contour"),  # the station may hold the last revision twice
    ]
    assert main_mission_end_ns(revisions) == T0 + 100 * S
    entry = refine_entry(list(reversed(revisions)), T0 + 160 * S, t0_ns=T0 + 5 * S)
    assert entry is not None
    assert entry["seconds"] == pytest.approx(50.0) and entry["t_start_s"] == 95.0
    first, second = entry["legs"]
    assert first == {
        "east_m": 26.0, "north_m": 38.0, "radius_m": 3.5, "channel": "gross",
        "issued_by": "auto-refiner", "t_s": 95.0, "duration_s": 25.0,
    }  # fmt: skip
    assert (second["east_m"], second["radius_m"], second["duration_s"]) == (35.0, 4.0, 25.0)


def test_a_leg_cut_by_the_end_of_the_recording_lasts_until_it() -> None:
    entry = refine_entry([PLAN, _rev(100, 1)], T0 + 130 * S)
    assert entry is not None and entry["seconds"] == pytest.approx(30.0)
    assert entry["legs"][0]["t_s"] == pytest.approx(100.0)  # from the first revision
    assert entry["t_start_s"] == entry["legs"][0]["t_s"]
