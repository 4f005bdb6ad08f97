"""The pure peak pipeline: calibration coordinates, sliding window, gain drift, PeakReport."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from services.sensor_czt.gr1 import NOMINAL_ENERGY_CAL_KEV, NOMINAL_FWHM_MODEL_KEV
from services.sensor_czt.peaks import (
    Chunk,
    PeakAnalyzer,
    WindowAnalysis,
    centre_to_edge_coeffs,
    corrected_calibration,
    peak_report,
)
from services.sim.emulators.gr1 import GR1Device
from services.sim.gamma_response import Background, GammaLine, gr1_czt
from shared.devices.gr1 import protocol as proto
from shared.mesh.codec import encode
from shared.spectra import GainCorrection
from shared.spectra.analysis import Analysis
from shared.spectra.fit import FittedPeak
from shared.spectra.identify import NuclideMatch
from shared.spectra.model import EnergyCalibration, ResolutionModel


def _chunks(device: GR1Device, n: int, period_s: float) -> list[Chunk]:
    out = []
    for k in range(n):
        channels = proto.decode_reports(device.generate(period_s)).channels
        counts = np.bincount(channels, minlength=proto.N_CHANNELS).astype(np.int64)
        live = period_s - counts.sum() * proto.DEAD_TIME_PER_EVENT_S
        out.append(Chunk(int(k * period_s * 1e9), period_s, live, counts))
    return out


def _analyzer(n_chunks: int = 3) -> PeakAnalyzer:
    return PeakAnalyzer(
        n_chunks=n_chunks,
        n_channels=proto.N_CHANNELS,
        energy_cal_keV=NOMINAL_ENERGY_CAL_KEV,
        fwhm_model_keV=NOMINAL_FWHM_MODEL_KEV,
    )


@pytest.mark.parametrize("coeffs", [(0.0, 0.75), (1.5, 0.74, 2e-6), (-3.0, 0.8, 1e-5, -1e-9)])
def test_edge_coefficients_are_the_centre_polynomial_half_a_channel_on(coeffs) -> None:
    edge = EnergyCalibration(centre_to_edge_coeffs(coeffs))
    ch = np.array([0.0, 10.0, 883.0, 4095.0])
    centre_energy = np.polynomial.polynomial.polyval(ch, coeffs)
    np.testing.assert_allclose(edge.energy(ch + 0.5), centre_energy, rtol=1e-12, atol=1e-9)


def test_cs137_is_found_at_its_energy_in_the_sliding_window() -> None:
    device = GR1Device("T1", seed=11)
    device.set_rates([GammaLine(661.657, 1.0)], source_cps=1500.0)
    analyzer = _analyzer(n_chunks=3)
    chunks = _chunks(device, 5, 1.0)
    result = analyzer.update(chunks[:4])
    result = analyzer.update(chunks[4:])
    assert result.start_t_ns == chunks[2].start_t_ns  # the last three periods
    assert result.real_time_s == pytest.approx(3.0)
    assert result.live_time_s == pytest.approx(sum(c.live_time_s for c in chunks[2:]))
    assert [n.name for n in result.analysis.nuclides][:1] == ["Cs137"]
    energies = [p.energy_keV for p in result.analysis.peaks]
    assert min(abs(e - 661.66) for e in energies) < 1.5
    assert result.correction is None and result.energy_cal_keV == NOMINAL_ENERGY_CAL_KEV


def test_gain_drift_from_k40_corrects_the_calibration_and_the_peaks() -> None:
    """A unit whose gain is 2 % high puts 662 keV at 649 keV under the nominal calibration;
    the K-40 line gives the correction and the analysis finds Cs-137 at 662 again."""
    drifted = gr1_czt(keV_per_channel=0.75 * 1.02)
    device = GR1Device("T2", seed=12, detector=drifted)
    device.set_rates(
        [GammaLine(661.657, 1.0)],
        source_cps=300.0,
        background=Background(k40_incident_cps=400.0),
    )
    analyzer = _analyzer(n_chunks=4)
    result = None
    for chunk in _chunks(device, 12, 5.0):
        result = analyzer.update([chunk])
    assert result is not None and result.correction is not None
    assert 1460.8 in result.correction.lines_keV
    assert result.energy_cal_keV[1] == pytest.approx(0.75 * 1.02, rel=0.003)
    energies = [p.energy_keV for p in result.analysis.peaks]
    assert min(abs(e - 661.66) for e in energies) < 2.0
    assert "Cs137" in [n.name for n in result.analysis.nuclides]


def _correction(gain: float, gain_unc: float = 1e-4, offset: float = 0.0) -> GainCorrection:
    return GainCorrection(gain, gain_unc, offset, 0.0, (1460.8,), (1460.8 / gain,), 60.0)


def test_untrustworthy_corrections_are_not_applied() -> None:
    nominal = (0.0, 0.75)
    kw = {"max_drift": 0.06, "max_gain_unc": 0.005}
    assert corrected_calibration(nominal, _correction(1.01, offset=0.5), **kw) == pytest.approx(
        (0.5, 0.7575)
    )
    assert corrected_calibration(nominal, _correction(1.07), **kw) is None
    assert corrected_calibration(nominal, _correction(0.99, gain_unc=0.01), **kw) is None
    assert corrected_calibration(nominal, _correction(math.nan), **kw) is None


def _peak(energy_keV: float, significance: float = 10.0) -> FittedPeak:
    return FittedPeak(
        energy_keV=energy_keV, energy_unc_keV=0.1, fwhm_keV=12.0, net_area=500.0,
        net_area_unc=30.0, significance=significance, centroid_ch=energy_keV / 0.75,
        fwhm_ch=16.0, height=40.0, background_per_ch=3.0, chi2_per_dof=1.0, multiplet=1,
    )  # fmt: skip


def test_peak_report_carries_peaks_and_nuclides_and_counts_what_it_leaves_out() -> None:
    numpy_valued = dataclasses.replace(
        _peak(661.7, 40.0), fwhm_keV=np.float64(12.0), net_area=np.float64(500.0)
    )
    analysis = Analysis(
        live_time_s=29.0,
        peaks=[_peak(1460.8, 6.0), numpy_valued, _peak(math.nan)],
        nuclides=[
            NuclideMatch("Cs137", "Cs-137", "industrial", 0.97, (661.657,), (661.7,)),
            NuclideMatch("Bad", "Bad", "x", 1.5, (), ()),
        ],
        peak_labels=[None, None, None],
        calibration=EnergyCalibration((-0.375, 0.75)),
        calibration_source="file",
        resolution=ResolutionModel(16.0, 0.06, 2e-4),
        resolution_source="fwhm_662",
        detector="czt",
    )
    result = WindowAnalysis(5_000_000_000, 30.0, 29.0, (0.0, 0.75), None, analysis)
    report, rejected = peak_report(result, uas_id="u1", sensor_id="czt-T1", seq=4)
    assert rejected == 2
    assert [p.energy_keV for p in report.peaks] == [661.7, 1460.8]
    assert report.peaks[0].channel == pytest.approx(661.7 / 0.75)
    assert [(n.name, n.confidence) for n in report.nuclides] == [("Cs137", 0.97)]
    assert (report.t_ns, report.seq, report.live_time_s, report.real_time_s) == (
        5_000_000_000, 4, 29.0, 30.0,
    )  # fmt: skip
    assert encode(report)  # numpy scalars from the analysis became floats the wire takes


def test_a_chunk_of_the_wrong_size_is_refused() -> None:
    analyzer = _analyzer()
    with pytest.raises(ValueError, match="channels"):
        analyzer.update([Chunk(0, 1.0, 1.0, np.zeros(1024, dtype=np.int64))])
    with pytest.raises(ValueError, match="at least one chunk"):
        analyzer.update([])
