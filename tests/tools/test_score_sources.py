"""tools/score_sources.py: matching, ellipse membership, spurious estimates (hand-made cases)."""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
_spec = importlib.util.spec_from_file_location("score_sources", REPO / "tools" / "score_sources.py")
assert _spec is not None and _spec.loader is not None
score_sources = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(score_sources)


def _entry(east: float, north: float, strength: float, major: float | None = 2.0) -> dict:
    return {
        "east_m": east, "north_m": north, "strength_cps_at_1m": strength, "nuclide": None,
        "channel": "gross",
        "ellipse_95": {"major_m": major, "minor_m": None if major is None else 0.5,
                       "angle_deg": 90.0},
    }  # fmt: skip


def test_ellipse_membership_follows_its_axes() -> None:
    e = _entry(0.0, 0.0, 1.0)  # major axis north, 2 m; minor east, 0.5 m
    assert score_sources.inside_ellipse(e, 0.0, 1.9)
    assert not score_sources.inside_ellipse(e, 0.6, 0.0)
    assert score_sources.inside_ellipse(_entry(0, 0, 1, major=None), 0, 0) is None


def test_each_truth_takes_its_nearest_estimate_and_the_rest_are_spurious() -> None:
    metrics = {"sources_estimated": [_entry(10.3, 0.0, 90.0), _entry(0.0, 0.4, 220.0),
                                     _entry(50.0, 50.0, 5.0)]}  # fmt: skip
    truth = [
        {"position_m": [0.0, 0.0], "strength_cps_at_1m": 200.0},
        {"position_m": [10.0, 0.0], "strength_cps_at_1m": 100.0, "nuclide": "Co60"},
    ]
    result = score_sources.score(metrics, truth)
    first, second = result["sources"]
    assert math.isclose(first["position_error_m"], 0.4) and math.isclose(
        first["strength_error"], 0.1
    )
    assert first["inside_ellipse_95"] is True and second["true_nuclide"] == "Co60"
    assert math.isclose(second["position_error_m"], 0.3)
    assert [e["east_m"] for e in result["spurious"]] == [50.0]
    assert score_sources.score({"sources_estimated": []}, truth)["sources"][0]["found"] is False
