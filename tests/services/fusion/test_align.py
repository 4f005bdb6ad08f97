"""The fusion core: interpolation accuracy, clock correction, stale handling, robustness."""

from __future__ import annotations

import math

import numpy as np
import pytest

from services.fusion.align import FusionConfig, FusionEngine
from tests.nav_helpers import DATUM, T0_NS, UAS, circle_enu, make_batch, make_fix

FIX_NS = 50_000_000  # 20 Hz


def feed_circle(engine: FusionEngine, n: int, offset_ns: int = 0, start: int = 0) -> None:
    for k in range(start, start + n):
        pos, vel = circle_enu(k * 0.05)
        engine.on_fix(make_fix(T0_NS + k * FIX_NS, pos, vel, offset_ns=offset_ns, seq=k))


def test_interpolation_error_below_1cm_at_2mps_with_synced_clocks() -> None:
    engine = FusionEngine(FusionConfig(uas_id=UAS), DATUM)
    feed_circle(engine, 200)
    rng = np.random.default_rng(1)
    errors = []
    for j, start_s in enumerate(rng.uniform(0.1, 9.5, 300)):
        start_ns = T0_NS + int(start_s * 1e9)
        m = engine.on_batch(make_batch(start_ns, seq=j))
        assert m is not None and not m.stale and m.fix == "rtk_fixed" and m.flags == []
        truth, _ = circle_enu((m.t_ns - T0_NS) * 1e-9)
        errors.append(math.dist((m.east_m, m.north_m, m.up_m), truth))
        lat, lon, alt = DATUM.from_enu([m.east_m, m.north_m, m.up_m])
        # the engine converts in floats (`from_enu_xyz`), this reference with arrays: the two
        # agree to a few ulp of the ECEF coordinates (1 ulp of 6.4e6 m = 0.9 nm)
        assert (m.lat_deg, m.lon_deg) == pytest.approx((lat, lon), abs=1e-9)
        assert m.alt_m == pytest.approx(float(alt), abs=1e-8)
    assert max(errors) <= 0.01
    assert np.median(errors) < 0.001  # a·Δt²/8 = 0.6 mm at 2 m/s² centripetal


def test_companion_clock_offset_is_corrected() -> None:
    """Batches in a companion clock 37 ms behind GPS land where the drone was in GPS time."""
    offset = 37_000_000
    engine = FusionEngine(FusionConfig(uas_id=UAS), DATUM)
    naive = FusionEngine(FusionConfig(uas_id=UAS, batch_clock="fleet"), DATUM)
    for e in (engine, naive):
        feed_circle(e, 100, offset_ns=offset)
    gps_start = T0_NS + 2_000_000_000
    m = engine.on_batch(make_batch(gps_start - offset))
    bad = naive.on_batch(make_batch(gps_start - offset))
    truth, _ = circle_enu(2.05)
    assert math.dist((m.east_m, m.north_m, m.up_m), truth) < 0.002
    assert math.dist((bad.east_m, bad.north_m, bad.up_m), truth) > 0.05  # 37 ms × 2 m/s
    assert m.t_ns == gps_start + 50_000_000


def test_uncertainty_grows_with_clock_uncertainty_times_speed() -> None:
    engine = FusionEngine(FusionConfig(uas_id=UAS), DATUM)
    for k in range(10):
        pos, vel = circle_enu(k * 0.05)
        engine.on_fix(make_fix(T0_NS + k * FIX_NS, pos, vel, offset_unc_ns=20_000_000))
    m = engine.on_batch(make_batch(T0_NS + 100_000_000))
    expected = math.sqrt(0.01**2 + 0.015**2 + (2.0 * 0.02) ** 2)
    assert m.pos_unc_m == pytest.approx(expected, rel=0.01)


def test_batch_newer_than_last_fix_waits_for_the_next_fix() -> None:
    engine = FusionEngine(FusionConfig(uas_id=UAS), DATUM)
    feed_circle(engine, 10)  # fixes up to T0 + 450 ms
    assert engine.on_batch(make_batch(T0_NS + 420_000_000, seq=7)) is None  # mid 470 ms
    assert engine.pending == 1
    pos, vel = circle_enu(0.5)
    out = engine.on_fix(make_fix(T0_NS + 500_000_000, pos, vel))
    assert [m.batch_seq for m in out] == [7] and not out[0].stale
    assert engine.pending == 0


def test_flush_declares_waiting_batches_stale_without_extrapolating() -> None:
    engine = FusionEngine(FusionConfig(uas_id=UAS, max_wait_ns=300_000_000), DATUM)
    feed_circle(engine, 10)
    last, _ = circle_enu(0.45)
    assert engine.on_batch(make_batch(T0_NS + 600_000_000)) is None
    assert engine.flush(T0_NS + 800_000_000) == []  # waited 150 ms only
    (m,) = engine.flush(T0_NS + 1_000_000_000)
    assert m.stale and m.flags[:2] == ["stale", "no_later_fix"]
    assert (m.east_m, m.north_m, m.up_m) == pytest.approx(last)  # held, not extrapolated
    assert m.pos_unc_m > 2.0 * 0.2  # 200 ms beyond the last fix at 2 m/s
    assert engine.counters["stale"] == 1


def test_gap_between_fixes_makes_stale() -> None:
    engine = FusionEngine(FusionConfig(uas_id=UAS), DATUM)
    feed_circle(engine, 5)
    feed_circle(engine, 5, start=20)  # 750 ms gap after the 5th fix
    m = engine.on_batch(make_batch(T0_NS + 500_000_000))
    assert m.stale and "fix_gap" in m.flags


def test_batch_before_history_is_stale() -> None:
    engine = FusionEngine(FusionConfig(uas_id=UAS), DATUM)
    feed_circle(engine, 5, start=10)
    m = engine.on_batch(make_batch(T0_NS))
    assert m.stale and "before_history" in m.flags


def test_out_of_order_and_duplicate_fixes_are_counted_and_used() -> None:
    engine = FusionEngine(FusionConfig(uas_id=UAS), DATUM)
    order = [0, 1, 3, 2, 4, 5, 5, 6]
    for k in order:
        pos, vel = circle_enu(k * 0.05)
        engine.on_fix(make_fix(T0_NS + k * FIX_NS, pos, vel))
    assert engine.counters["fixes_out_of_order"] == 1
    assert engine.counters["fixes_duplicate"] == 1
    m = engine.on_batch(make_batch(T0_NS + 60_000_000, duration_ns=60_000_000))  # mid 90 ms
    truth, _ = circle_enu(0.09)
    assert math.dist((m.east_m, m.north_m, m.up_m), truth) < 0.005


def test_rtk_float_and_lost_rtk_are_flagged() -> None:
    engine = FusionEngine(FusionConfig(uas_id=UAS), DATUM)
    engine.on_fix(make_fix(T0_NS, (0, 0, 10), fix="rtk_fixed"))
    engine.on_fix(make_fix(T0_NS + FIX_NS, (0, 0, 10), fix="rtk_float"))
    engine.on_fix(make_fix(T0_NS + 2 * FIX_NS, (0, 0, 10), fix="3d"))
    a = engine.on_batch(make_batch(T0_NS, duration_ns=50_000_000))
    b = engine.on_batch(make_batch(T0_NS + FIX_NS, duration_ns=50_000_000))
    assert (a.fix, a.flags) == ("rtk_float", ["rtk_float"])
    assert (b.fix, b.flags) == ("3d", ["no_rtk"])


def test_unknown_clock_offset_is_flagged() -> None:
    engine = FusionEngine(FusionConfig(uas_id=UAS), DATUM)
    engine.on_fix(make_fix(T0_NS, (0, 0, 10), offset_unc_ns=0))
    engine.on_fix(make_fix(T0_NS + FIX_NS, (0, 0, 10), offset_unc_ns=0))
    m = engine.on_batch(make_batch(T0_NS, duration_ns=50_000_000))
    assert m.flags == ["clock_unsynced"]


def test_other_uas_is_rejected_and_history_is_bounded() -> None:
    engine = FusionEngine(FusionConfig(uas_id=UAS, history=20), DATUM)
    assert engine.on_batch(make_batch(T0_NS, uas="uas2")) is None
    assert engine.counters["batches_wrong_uas"] == 1
    feed_circle(engine, 100)
    assert len(engine._fixes) == 20
    pos, _ = circle_enu(0.0)
    engine.on_fix(make_fix(T0_NS, pos))  # older than the whole bounded history
    assert engine.counters["fixes_too_old"] == 1


def test_seq_is_consecutive_from_next_seq_and_no_fix_drops() -> None:
    engine = FusionEngine(FusionConfig(uas_id=UAS, max_wait_ns=0), DATUM, next_seq=41)
    assert engine.on_batch(make_batch(T0_NS)) is None
    assert engine.flush(T0_NS + 10**9) == []
    assert engine.counters["dropped_no_fix"] == 1
    feed_circle(engine, 10)
    seqs = [engine.on_batch(make_batch(T0_NS + k * 10_000_000)).seq for k in range(3)]
    assert seqs == [41, 42, 43]


def test_pending_queue_is_bounded() -> None:
    engine = FusionEngine(FusionConfig(uas_id=UAS, max_pending=2), DATUM)
    feed_circle(engine, 2)
    outs = [engine.on_batch(make_batch(T0_NS + 10**9 + k)) for k in range(3)]
    assert outs[:2] == [None, None] and outs[2].stale
    assert engine.counters["pending_overflow"] == 1


def test_bad_config_is_rejected() -> None:
    with pytest.raises(ValueError, match="max_gap_ns"):
        FusionConfig(uas_id=UAS, max_gap_ns=0)
