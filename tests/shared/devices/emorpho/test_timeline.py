"""Unwrapping the 16-bit 25 ns clock across events and buffers; duration and live time."""

from __future__ import annotations

import numpy as np
import pytest

from services.sim.emulators.emorpho.capture import generate_capture
from services.sim.emulators.emorpho.model import ClycModel
from shared.devices.emorpho.listmode import decode_buffers
from shared.devices.emorpho.timeline import (
    CLOCK_NS,
    ROLLOVER_CLOCKS,
    TimelineUnwrapper,
    _folded_mean,
    _solve_folded_mean,
    live_time_s,
)
from tests.clyc_helpers import as_bytes, buffer_words


def test_rollover_unwrap_across_buffers() -> None:
    # buffer 1 ends just before the rollover, buffer 2 starts just after it
    b1 = buffer_words([(100, 10, 65000), (100, 10, 65500)])
    b2 = buffer_words([(100, 10, 20), (100, 10, 700)])
    b3 = buffer_words([(100, 10, 65530), (100, 10, 3)])
    ev = decode_buffers(as_bytes(b1, b2, b3))
    tl = TimelineUnwrapper(dead_time_clocks=0)
    t = tl.unwrap(ev.time_raw)
    assert t.tolist() == [0, 500, 556, 1236, 66066, 66075]
    assert np.all(np.diff(t) >= 0)
    assert tl.span_clocks == 66075


def test_unwrap_state_carries_between_calls() -> None:
    rng = np.random.default_rng(5)
    true = np.cumsum(rng.integers(0, 60000, 5000))
    raw = (true & 0xFFFF).astype(np.uint16)
    whole = TimelineUnwrapper(0).unwrap(raw)
    tl = TimelineUnwrapper(0)
    parts = [tl.unwrap(raw[i : i + 340]) for i in range(0, raw.size, 340)]
    assert np.array_equal(np.concatenate(parts), whole)
    assert np.array_equal(whole, true - true[0])


def test_high_rate_duration_needs_no_correction() -> None:
    data, truth = generate_capture(ClycModel(), 2.0, 30000, 1000, seed=2)
    ev = decode_buffers(data)
    tl = TimelineUnwrapper(ClycModel().dead_time_ns // CLOCK_NS)
    tl.unwrap(ev.time_raw)
    assert tl.hidden_rollovers() < 1e-3
    assert tl.duration_clocks() * CLOCK_NS * 1e-9 == pytest.approx(truth.duration_s, rel=2e-3)


@pytest.mark.parametrize("rate_cps", [300.0, 1000.0])
def test_hidden_rollovers_are_restored_statistically(rate_cps: float) -> None:
    # at 300 cps 61 % of gaps hide a rollover: the naive span is far too short
    data, truth = generate_capture(ClycModel(), 60.0, rate_cps, 0.0, seed=4)
    ev = decode_buffers(data)
    tl = TimelineUnwrapper(ClycModel().dead_time_ns // CLOCK_NS)
    tl.unwrap(ev.time_raw)
    span_s = tl.span_clocks * CLOCK_NS * 1e-9
    est_s = tl.duration_clocks() * CLOCK_NS * 1e-9
    assert span_s < 0.95 * truth.duration_s
    assert est_s == pytest.approx(truth.duration_s, rel=0.03)
    unc_s = tl.duration_unc_clocks() * CLOCK_NS * 1e-9
    assert abs(est_s - truth.duration_s) < 3 * unc_s
    assert not tl.ambiguous()


def test_uniform_gaps_are_flagged_ambiguous() -> None:
    tl = TimelineUnwrapper(0)
    rng = np.random.default_rng(1)
    tl.unwrap(rng.integers(0, ROLLOVER_CLOCKS, 20000).astype(np.uint16))
    assert tl.ambiguous()
    unc = tl.duration_unc_clocks()
    assert unc is None or unc > tl.duration_clocks()


def test_low_rate_duration_comes_with_its_uncertainty() -> None:
    data, truth = generate_capture(ClycModel(), 300.0, 50.0, 0.0, seed=3)
    tl = TimelineUnwrapper(ClycModel().dead_time_ns // CLOCK_NS)
    tl.unwrap(decode_buffers(data).time_raw)
    est_s = tl.duration_clocks() * CLOCK_NS * 1e-9
    unc_s = tl.duration_unc_clocks() * CLOCK_NS * 1e-9
    assert tl.ambiguous()  # 50 cps: 92 % of gaps hide a rollover
    assert abs(est_s - truth.duration_s) < 3 * unc_s
    assert tl.span_clocks * CLOCK_NS * 1e-9 < 0.1 * truth.duration_s


def test_live_time_is_real_minus_dead_per_trigger() -> None:
    assert live_time_s(2.0, 100_000, 3000) == pytest.approx(1.7)
    assert live_time_s(0.1, 10**9, 3000) == 0.0


@pytest.mark.parametrize("x", [1e-2, 0.1, 1.0, 7.5, 42.0, 900.0, 5e5])
def test_folded_mean_inverts_exactly(x: float) -> None:
    """The rate solver (bisection, no scipy onboard) inverts the folded-gap mean."""
    assert _solve_folded_mean(_folded_mean(x)) == pytest.approx(x, rel=1e-9)
