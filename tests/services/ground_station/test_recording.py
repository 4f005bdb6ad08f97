"""Ground-station recording: gap accounting and the track resampled from fixes."""

from __future__ import annotations

import math

import numpy as np

from services.ground_station.recording import Recording
from services.ground_station.track import track_from_fixes
from shared.messages import FusedMeasurement, NavFix


def _fused(uas: str, seq: int) -> FusedMeasurement:
    return FusedMeasurement(
        t_ns=seq * 100_000_000, seq=seq, uas_id=uas, sensor_id="czt-1", batch_seq=seq,
        duration_ns=100_000_000, live_time_s=0.1, gross_counts=10, gross_rate_cps=100.0,
        lat_deg=36.0, lon_deg=-115.0, alt_m=700.0, east_m=0.0, north_m=0.0, up_m=10.0,
        pos_unc_m=0.02, fix="rtk_fixed",
    )  # fmt: skip


def _fix(uas: str, t_s: float, east: float, north: float) -> NavFix:
    return NavFix(
        t_ns=int(t_s * 1e9), seq=0, uas_id=uas, lat_deg=36.0, lon_deg=-115.0, alt_m=700.0,
        east_m=east, north_m=north, up_m=10.0, fix="rtk_fixed", h_acc_m=0.01, v_acc_m=0.015,
    )  # fmt: skip


def test_missing_ranges_and_duplicates() -> None:
    rec = Recording()
    for seq in (0, 1, 2, 5, 6, 9):
        assert rec.add(_fused("u0", seq))
    assert not rec.add(_fused("u0", 5))
    assert rec.duplicates == 1
    assert rec.missing_ranges("u0") == [(3, 5), (7, 9)]
    rec.note_newest("u0", 12)
    assert rec.missing_ranges("u0") == [(3, 5), (7, 9), (10, 13)]
    assert rec.missing_ranges("u0", first_seq=6) == [(7, 9), (10, 13)]
    assert rec.lost() == 2 + 2 + 3
    for seq in (3, 4, 7, 8, 10, 11, 12):
        rec.add(_fused("u0", seq))
    assert rec.lost() == 0
    assert [m.seq for m in rec.sorted_fused()] == list(range(13))


def test_track_resamples_fixes_and_marks_gaps() -> None:
    rec = Recording()
    for k in range(21):  # u0 moves east at 1 m/s for 1 s, 20 Hz
        rec.add(_fix("u0", 10.0 + k * 0.05, k * 0.05, 0.0))
    for k in (0, 20):  # u1: two fixes 1 s apart (no gap beyond the limit)
        rec.add(_fix("u1", 10.0 + k * 0.05, 0.0, 2.0))
    rec.add(_fix("u1", 13.0, 0.0, 2.0))  # 2 s gap: not interpolated
    result, t0_ns = track_from_fixes(rec)
    assert t0_ns == 10_000_000_000
    assert result.ids == ["u0", "u1"]
    row = round(0.5 / 0.05)
    assert math.isclose(result.members_m[row, 0, 0], 0.5, abs_tol=1e-9)
    assert math.isclose(result.centers_m[row, 1], 1.0, abs_tol=1e-9)
    after = round(2.0 / 0.05)
    assert np.isnan(result.members_m[after, 1]).all()
    assert np.isnan(result.members_m[after, 0]).all()  # u0 has no fix there either
