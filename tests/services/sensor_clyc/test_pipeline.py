"""The service's pure data path: chunks of raw buffers + device counters → message contents."""

from __future__ import annotations

import numpy as np
import pytest

from services.sensor_clyc.driver import DeviceInfo, Statistics
from services.sensor_clyc.pipeline import (
    ClycPipeline,
    DeviceClock,
    PipelineConfig,
    psd_health,
    roi_counts,
    roi_windows,
    sensor_info,
)
from shared.devices.emorpho.listmode import BUFFER_BYTES, decode_buffers
from shared.devices.emorpho.psd import PsdEstimate
from shared.spectra import analyze
from tests.clyc_helpers import as_bytes, buffer_words, capture

UNIT_S = 65536 * 25e-9
T0 = 1_800_000_000 * 10**9
INFO = DeviceInfo("EMU-1", 3, 12, 1, 0, 40e6, 1.25)


def _stats(units: int, dead_units: int = 0) -> Statistics:
    return Statistics(units * UNIT_S, dead_units * UNIT_S, 0, 0)


def _pipeline(config: PipelineConfig | None = None, gain: float | None = 1.25) -> ClycPipeline:
    return ClycPipeline(
        config or PipelineConfig(window_s=0.1, spectrum_period_s=0.5, peaks_window_s=1.0),
        uas_id="u1",
        sensor_id="clyc-EMU-1",
        device_gain_keV_per_bin=gain,
        baseline=_stats(0),
        t0_ns=T0,
    )


def _feed(pl: ClycPipeline, data: bytes, per_chunk: int = 6, units_per_chunk: int = 61):
    """Feed `data` in chunks; the device clock advances `units_per_chunk` ticks per chunk and
    its dead time 3 µs per event in the chunk."""
    results = []
    n = len(data) // BUFFER_BYTES
    units = dead_ns = 0
    for i, k in enumerate(range(0, n, per_chunk)):
        chunk = data[k * BUFFER_BYTES : (k + per_chunk) * BUFFER_BYTES]
        units += units_per_chunk
        dead_ns += 3000 * decode_buffers(chunk).counts.triggers
        stats = _stats(units, round(dead_ns * 1e-9 / UNIT_S))
        buffers = [chunk[j : j + BUFFER_BYTES] for j in range(0, len(chunk), BUFFER_BYTES)]
        results.append(pl.add_chunk(buffers, stats, T0 + (i + 1) * 100_000_000))
    return results


def test_config_validation_and_cadence() -> None:
    config = PipelineConfig(window_s=0.1, spectrum_period_s=5.0, peaks_window_s=30.0)
    assert (config.windows_per_spectrum, config.segments_per_peaks) == (50, 6)
    for bad in (
        dict(window_s=0.0),
        dict(window_s=float("nan")),
        dict(spectrum_period_s=0.05),
        dict(peaks_window_s=1.0),
        dict(kev_per_bin=-1.0),
        dict(roi_lines_keV=(("a", 1.0), ("a", 2.0))),
        dict(roi_lines_keV=(("a", 0.0),)),
    ):
        with pytest.raises(ValueError):
            PipelineConfig(**bad)  # type: ignore[arg-type]


def test_device_clock_differences_and_wrap() -> None:
    clock = DeviceClock(_stats(10, 1))
    assert clock.advance(_stats(71, 3)) == pytest.approx((61 * UNIT_S, 2 * UNIT_S))
    span = 2**32 * UNIT_S
    clock = DeviceClock(Statistics(span - UNIT_S, 0.0, 0, 0))
    real, _ = clock.advance(_stats(2))  # the u32 counter wrapped
    assert real == pytest.approx(3 * UNIT_S)


def test_windows_conserve_counts_and_rates_are_per_live_second() -> None:
    data, truth = capture()
    pl = _pipeline()
    results = _feed(pl, data)
    batches = [pl.count_batch(r, i) for i, r in enumerate(results)]
    assert all(b is not None for b in batches)
    total = sum(b.gross_counts for b in batches if b)
    assert total == truth.events  # every valid event lands in exactly one window
    assert pl.gammas + pl.neutrons == truth.events
    b = batches[10]
    assert b is not None
    assert b.duration_ns == round(61 * UNIT_S * 1e9)
    assert b.t_ns == T0 + 11 * 100_000_000 - b.duration_ns
    assert b.gamma_rate_cps == pytest.approx(b.gamma_counts / b.live_time_s)
    assert b.neutron_rate_cps == pytest.approx(b.neutron_counts / b.live_time_s)
    assert 0 < b.live_time_s < b.duration_ns * 1e-9
    rois = {r.name: r for r in b.rois}
    assert rois["cs137_662"].counts > 0
    assert rois["cs137_662"].lo_keV < 661.66 < rois["cs137_662"].hi_keV
    # after the model formed, the neutron count follows the truth
    late = batches[len(batches) // 2 :]
    neutrons = sum(b.neutron_counts for b in late if b)
    events = sum(b.gross_counts for b in late if b)
    assert neutrons / events == pytest.approx(truth.neutrons / truth.events, rel=0.1)


def test_clock_that_did_not_tick_carries_counts_over() -> None:
    data, _ = capture()
    pl = _pipeline()
    two = [data[:BUFFER_BYTES], data[BUFFER_BYTES : 2 * BUFFER_BYTES]]
    first = pl.add_chunk(two[:1], _stats(0), T0)
    assert first.window is None and pl.count_batch(first, 0) is None
    second = pl.add_chunk(two[1:], _stats(2), T0 + 10**6)
    batch = pl.count_batch(second, 0)
    assert batch is not None
    assert batch.gross_counts == len(decode_buffers(b"".join(two)))


def test_corrupt_input_is_counted_not_raised() -> None:
    pl = _pipeline()
    bad_tail = buffer_words([(800, 500, 1)], tail=0x0FFF)
    zero = buffer_words([(0, 0, 1), (800, 500, 20), (800, 900, 30)])
    result = pl.add_chunk([as_bytes(bad_tail), as_bytes(zero)], _stats(3), T0)
    assert result.decoded.bad_count_buffers == 1
    assert result.decoded.zero_energy_events == 1
    assert result.decoded.short_sum_gt_energy_events == 1
    batch = pl.count_batch(result, 0)
    assert batch is not None and batch.gross_counts == 1 and batch.dropped_events == 2


def test_spectrum_psd_and_sliding_peak_window() -> None:
    data, truth = capture()
    pl = _pipeline()
    results = _feed(pl, data)
    closed = [i for i, r in enumerate(results) if r.period_closed]
    assert closed[:3] == [4, 9, 14]  # every 5 windows (0.5 s / 0.1 s)
    spectrum = pl.spectrum(seq=0)
    assert len(spectrum.counts) == 4096 and sum(spectrum.counts) == pl.gammas
    assert spectrum.energy_cal_keV == [0.0, 1.25] and spectrum.t_ns == T0
    assert spectrum.real_time_s == pytest.approx(len(results) * 61 * UNIT_S)
    psd = pl.psd_summary(T0, seq=0)
    assert psd.fom == pytest.approx(2.3, rel=0.05)
    assert psd.neutron_peak_keVee == pytest.approx(3200, rel=0.01)
    assert psd.events == truth.events and 0 < psd.neutron_fraction < 0.1
    window = pl.peaks_input()
    assert window is not None
    assert window.real_time_s == pytest.approx(10 * 61 * UNIT_S)  # the last 2 periods
    report = pl.peak_report(window, analyze(window, "clyc"), seq=0)
    assert any(abs(p.energy_keV - 661.7) < 5 for p in report.peaks)
    assert "Cs137" in {n.name for n in report.nuclides}
    assert report.t_ns == T0 + (closed[-3] + 1) * 100_000_000  # start of the older period


def test_uncalibrated_device_self_calibrates_from_the_neutron_peak() -> None:
    data, _ = capture()
    pl = _pipeline(gain=None)
    first = pl.add_chunk([data[:BUFFER_BYTES]], _stats(10), T0)
    assert pl.spectrum(0).energy_cal_keV == []
    batch = pl.count_batch(first, 0)
    assert batch is not None and batch.rois == []
    _feed(pl, data[BUFFER_BYTES:])
    gain = pl.gain_keV_per_bin
    assert gain == pytest.approx(1.25, rel=0.01)


def test_sensor_info_calibration_precedence() -> None:
    kwargs = dict(uas_id="u1", sensor_id="clyc-EMU-1", model="", devnode="/dev/x", t_ns=T0)
    assert sensor_info(INFO, kev_per_bin=None, **kwargs).energy_cal_keV == [0.0, 1.25]
    assert sensor_info(INFO, kev_per_bin=2.0, **kwargs).energy_cal_keV == [0.0, 2.0]
    bare = DeviceInfo("EMU-1", 3, 12, 1, 0, 40e6, None)
    info = sensor_info(bare, kev_per_bin=None, **kwargs)
    assert info.energy_cal_keV == [] and info.kind == "clyc" and info.n_channels == 4096
    assert len(info.fwhm_model_keV) == 3


def test_roi_counts_use_channel_centres() -> None:
    spectrum = np.zeros(4096, dtype=np.int64)
    spectrum[[9, 10, 11, 12]] = [1, 2, 3, 4]  # centres 9.5, 10.5, 11.5, 12.5 keV at 1 keV/bin
    (roi,) = roi_counts(spectrum, 1.0, [("x", 10.0, 12.0)], live_s=2.0)
    assert (roi.counts, roi.rate_cps) == (5, 2.5)
    (name, lo, hi), *_ = roi_windows((("cs137_662", 661.66),))
    assert name == "cs137_662" and hi - lo == pytest.approx(3.0 * 0.05 * 661.66, rel=0.01)


def test_psd_health_flags_poor_separation_only() -> None:
    assert psd_health("clyc-A", PsdEstimate(status="no neutron peak")) == ""
    assert psd_health("clyc-A", PsdEstimate(status="ok", fom=2.3, fom_unc=0.05)) == ""
    assert psd_health("clyc-A", PsdEstimate(status="ok", fom=0.8, fom_unc=0.2)) == ""  # unsure
    problem = psd_health("clyc-A", PsdEstimate(status="ok", fom=0.6, fom_unc=0.05))
    assert problem.startswith("clyc-A: PSD FOM 0.60")
