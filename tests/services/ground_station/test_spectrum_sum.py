"""The per-sensor spectrum sum of the recording: per-period and cumulative publishers."""

from __future__ import annotations

import numpy as np

from services.ground_station.recording import Recording
from services.ground_station.spectrum_sum import SpectrumSum
from shared.messages import Spectrum
from tests.services.ground_station.synthetic import N_CHANNELS, T0_NS, czt_period

S_NS = 1_000_000_000


def _cumulative(start_ns: int, seconds: float, level: int, seq: int) -> Spectrum:
    return Spectrum(
        t_ns=start_ns,
        seq=seq,
        uas_id="uas0",
        sensor_id="clyc-B2",
        real_time_s=seconds,
        live_time_s=seconds * 0.9,
        counts=[level] * N_CHANNELS,
        energy_cal_keV=[0.0, 2.0],
    )


def test_periods_are_summed_counts_and_times() -> None:
    rec = Recording()
    parts = [np.arange(N_CHANNELS) * (k + 1) for k in range(4)]
    for k, counts in enumerate(parts):
        assert rec.add(czt_period("uas0", T0_NS + 10 * k * S_NS, 10.0, counts.tolist(), k))
    total = rec.spectrum_sums[("uas0", "czt-A1")]
    np.testing.assert_array_equal(total.counts(), sum(parts))
    assert total.real_time_s == 40.0
    assert abs(total.live_time_s - 4 * 9.9) < 1e-9
    assert total.accumulations == 4
    assert total.first_start_ns == T0_NS
    assert rec.spectra[("uas0", "czt-A1")].seq == 3  # the latest message is still kept


def test_cumulative_messages_supersede_and_a_replug_adds() -> None:
    total = SpectrumSum()
    for k in range(1, 6):  # one plug, growing: only the newest counts
        assert total.add(_cumulative(T0_NS, 10.0 * k, k, k))
    np.testing.assert_array_equal(total.counts(), np.full(N_CHANNELS, 5))
    assert total.real_time_s == 50.0
    replug = T0_NS + 60 * S_NS
    for k in range(1, 3):
        total.add(_cumulative(replug, 10.0 * k, 10 * k, 10 + k))
    np.testing.assert_array_equal(total.counts(), np.full(N_CHANNELS, 5 + 20))
    assert total.real_time_s == 50.0 + 20.0
    assert total.accumulations == 2


def test_repeats_late_and_foreign_spectra() -> None:
    total = SpectrumSum()
    ones = [1] * N_CHANNELS
    assert total.add(czt_period("uas0", T0_NS, 10.0, ones, 0))
    assert total.add(czt_period("uas0", T0_NS + 20 * S_NS, 10.0, ones, 2))
    assert total.add(czt_period("uas0", T0_NS + 10 * S_NS, 10.0, ones, 1))  # late: summed
    assert not total.add(czt_period("uas0", T0_NS, 10.0, ones, 0))  # a repeat: not twice
    assert not total.add(czt_period("uas0", T0_NS + 10 * S_NS, 10.0, ones, 1))
    assert not total.add(czt_period("uas0", T0_NS + 30 * S_NS, 10.0, [1] * 32, 3))
    older = _cumulative(T0_NS + 20 * S_NS, 5.0, 1, 4)  # same start as current, shorter
    assert not total.add(older)
    np.testing.assert_array_equal(total.counts(), np.full(N_CHANNELS, 3))
    assert total.real_time_s == 30.0
    assert total.rejected == {
        "accumulation_already_summed": 2,
        "channel_count_changed": 1,
        "older_than_held": 1,
    }
