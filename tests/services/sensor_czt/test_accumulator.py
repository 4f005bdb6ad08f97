"""Accumulator: windows, live time (real − n·τ), ROI counts through the calibration, spectrum."""

from __future__ import annotations

import numpy as np
import pytest

from services.sensor_czt.accumulator import (
    MAX_EMPTY_WINDOWS,
    Accumulator,
    Roi,
    default_rois,
    fwhm_keV,
)

CAL = [0.0, 0.75]  # keV per channel
MS = 1_000_000


def _acc(**kw) -> Accumulator:
    args = dict(uas_id="u1", sensor_id="czt-GR1A-1", start_t_ns=1_000 * MS, energy_cal_keV=CAL)
    args.update(kw)
    return Accumulator(**args)


def test_roi_around_a_peak_is_plus_minus_one_and_a_half_fwhm() -> None:
    roi = Roi.around("cs137_662", 662.0, 12.0)
    assert (roi.lo_keV, roi.hi_keV) == (644.0, 680.0)


def test_default_rois_follow_the_fwhm_model() -> None:
    model = [16.0, 0.06, 2.0e-4]
    rois = {r.name: r for r in default_rois(model)}
    cs = rois["cs137_662"]
    assert cs.hi_keV - cs.lo_keV == pytest.approx(3.0 * fwhm_keV(model, 661.66))
    assert {"am241_60", "co60_1173", "co60_1332", "k40_1461"} <= set(rois)


def test_live_time_is_real_minus_n_tau_and_rates_are_corrected() -> None:
    acc = _acc(rois=[Roi.around("cs137_662", 662.0, 12.0)])
    channels = np.full(1000, 883)  # 883 × 0.75 = 662.25 keV: inside the ROI
    assert acc.add(channels, 1_050 * MS) == []
    (batch,) = acc.flush(1_100 * MS)
    assert batch.t_ns == 1_000 * MS and batch.duration_ns == 100 * MS
    assert batch.gross_counts == 1000
    assert batch.live_time_s == pytest.approx(0.1 - 1000 * 10e-6)  # 0.09 s
    assert batch.gross_rate_cps == pytest.approx(1000 / 0.09)
    (roi,) = batch.rois
    assert (roi.name, roi.counts) == ("cs137_662", 1000)
    assert roi.rate_cps == pytest.approx(1000 / 0.09)
    assert batch.gamma_counts == 1000


def test_roi_edges_use_the_energy_calibration() -> None:
    roi = Roi("window", 300.0, 301.5)  # channels 400 and 401 (300.0, 300.75 keV); 402 is out
    acc = _acc(rois=[roi], energy_cal_keV=[0.0, 0.75])
    acc.add(np.array([399, 400, 401, 402]), 1_010 * MS)
    (batch,) = acc.flush(1_100 * MS)
    assert batch.rois[0].counts == 2
    acc2 = _acc(rois=[roi], energy_cal_keV=[-0.75, 0.75])  # an offset moves the window by 1
    acc2.add(np.array([400, 401, 402]), 1_010 * MS)
    assert acc2.flush(1_100 * MS)[0].rois[0].counts == 2


def test_saturated_window_reports_zero_live_time_and_zero_rate() -> None:
    acc = _acc(window_ns=10 * MS)
    acc.add(np.zeros(2000, dtype=np.int64), 1_001 * MS)  # 2000 × 10 µs = 20 ms > 10 ms
    (batch,) = acc.flush(1_010 * MS)
    assert batch.live_time_s == 0.0 and batch.gross_rate_cps == 0.0 and batch.gross_counts == 2000


def test_empty_windows_are_emitted_with_consecutive_seq() -> None:
    acc = _acc(first_seq=7)
    batches = acc.flush(1_350 * MS)
    assert [b.seq for b in batches] == [7, 8, 9]
    assert [b.t_ns for b in batches] == [1_000 * MS, 1_100 * MS, 1_200 * MS]
    assert all(b.gross_counts == 0 and b.live_time_s == pytest.approx(0.1) for b in batches)
    assert acc.window_start_ns == 1_300 * MS


def test_events_go_to_the_window_of_their_read_time() -> None:
    acc = _acc()
    acc.add(np.arange(5), 1_020 * MS)
    closed = acc.add(np.arange(3), 1_130 * MS)  # closes [1000, 1100) first
    assert [b.gross_counts for b in closed] == [5]
    assert acc.flush(1_200 * MS)[0].gross_counts == 3


def test_late_events_are_counted_in_the_open_window() -> None:
    acc = _acc()
    acc.flush(1_100 * MS)
    acc.add(np.arange(4), 1_050 * MS)  # the clock stepped back
    assert acc.late_events == 4
    assert acc.flush(1_200 * MS)[0].gross_counts == 4


def test_dropped_slots_and_out_of_range_channels_are_reported() -> None:
    acc = _acc(n_channels=1024)
    acc.add(np.array([1, 2, 5000]), 1_010 * MS, dropped=3)
    (batch,) = acc.flush(1_100 * MS)
    assert batch.gross_counts == 2 and batch.dropped_events == 4


def test_long_silence_jumps_the_window_grid() -> None:
    acc = _acc(window_ns=MS)
    batches = acc.flush(1_000 * MS + (MAX_EMPTY_WINDOWS + 1000) * MS)
    assert len(batches) == MAX_EMPTY_WINDOWS + 1
    assert acc.skipped_windows == 999
    assert batches[-1].t_ns + MS == acc.window_start_ns


def test_spectrum_accumulates_across_windows_with_its_live_time() -> None:
    acc = _acc()
    acc.add(np.array([10, 10, 20]), 1_010 * MS)
    acc.add(np.array([10]), 1_150 * MS)
    spectrum = acc.spectrum(1_200 * MS, seq=0, fwhm_model_keV=[16.0, 0.06, 2e-4])
    assert spectrum.counts[10] == 3 and spectrum.counts[20] == 1 and sum(spectrum.counts) == 4
    assert spectrum.real_time_s == pytest.approx(0.2)
    assert spectrum.live_time_s == pytest.approx(0.2 - 4 * 10e-6)
    assert spectrum.energy_cal_keV == CAL
    acc.reset_spectrum(1_200 * MS)
    assert sum(acc.spectrum(1_300 * MS, seq=1).counts) == 0


def test_bad_configuration_is_refused() -> None:
    with pytest.raises(ValueError, match="window"):
        _acc(window_ns=0)
    with pytest.raises(ValueError, match="calibration"):
        _acc(energy_cal_keV=[])
    with pytest.raises(ValueError, match="lo < hi"):
        Roi("bad", 10.0, 5.0)
