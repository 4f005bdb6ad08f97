"""A nuclide source takes the gross channel's position only when it is unambiguously the
same source; otherwise it keeps its own channel's."""

from __future__ import annotations

import pytest

from services.ground_station.gross_positions import BLEND_M, adopt_gross_positions


def entry(channel: str, e: float, n: float, s: float, major: float | None = 1.0) -> dict:
    return {
        "east_m": e,
        "north_m": n,
        "strength_cps_at_1m": s,
        "ellipse_95": {"major_m": major, "minor_m": None if major is None else major / 2,
                       "angle_deg": 0.0},
        "strength_unc": 0.1 * s,
        "significance": 100.0,
        "open": False,
        "flags": [],
        "channel": channel,
        "nuclide": None if channel == "gross" else channel,
        "channel_strength_cps_at_1m": s / 6,
        "activity_MBq": 1.0,
        "dose_uSv_h_at_1m": 0.1,
    }  # fmt: skip


def test_a_matching_gross_source_gives_position_ellipse_and_strength() -> None:
    cs = entry("Cs137", 19.3, 19.1, 8.5e4, major=1.3)
    gross = entry("gross", 19.99, 19.91, 9.9e4, major=0.5)
    (out,) = adopt_gross_positions([cs], [gross], {"Cs137": 2e-5}, {"Cs137": 0.09})
    assert (out["east_m"], out["north_m"], out["ellipse_95"]) == (19.99, 19.91, gross["ellipse_95"])
    assert out["strength_cps_at_1m"] == 9.9e4 and out["strength_unc"] == gross["strength_unc"]
    assert (out["channel"], out["nuclide"], out["position_channel"]) == ("Cs137", "Cs137", "gross")
    assert out["channel_strength_cps_at_1m"] == cs["channel_strength_cps_at_1m"]
    assert out["activity_MBq"] == pytest.approx(9.9e4 * 2e-5)
    assert out["dose_uSv_h_at_1m"] == pytest.approx(9.9e4 * 2e-5 * 0.09)


def test_nearest_pairs_first_one_to_one() -> None:
    near, far = entry("Cs137", 0.0, 0.0, 1e5), entry("Cs137", 10.0, 0.0, 5e4)
    g_near, g_far = entry("gross", 0.3, 0.0, 1.1e5), entry("gross", 10.2, 0.0, 5.5e4)
    out = adopt_gross_positions([near, far], [g_far, g_near], {}, {})
    assert [o["east_m"] for o in out] == [0.3, 10.2]
    assert all(o["position_channel"] == "gross" for o in out)
    assert out[0]["activity_MBq"] == 1.0  # no detector model: the channel's own stays


def test_too_far_or_blended_keeps_its_own_channel() -> None:
    cs = entry("Cs137", 0.0, 0.0, 1e5, major=0.5)
    out = adopt_gross_positions([cs], [entry("gross", 2.5, 0.0, 1e5)], {}, {})
    assert out[0]["east_m"] == 0.0 and out[0]["position_channel"] == "Cs137"
    co = entry("Co60", 0.5 * BLEND_M, 0.0, 1e5)
    out = adopt_gross_positions([cs, co], [entry("gross", 0.2, 0.0, 2e5)], {}, {})
    assert [o["position_channel"] for o in out] == ["Cs137", "Co60"]


def test_an_unbounded_nuclide_ellipse_reaches_two_metres() -> None:
    cs = entry("Cs137", 0.0, 0.0, 1e5, major=None)
    out = adopt_gross_positions([cs], [entry("gross", 1.5, 0.0, 1e5)], {}, {})
    assert out[0]["position_channel"] == "gross"
