"""Search + fit against synthetic spectra of known lines (seeded, deterministic)."""

from __future__ import annotations

import numpy as np
import pytest

from shared.spectra import EnergyCalibration, Spectrum, analyze, fit_peaks, search_peaks
from shared.spectra.presets import get_preset
from shared.spectra.synthetic import (
    Line,
    compton_edge_keV,
    expected_counts,
    norm_background,
    synthesize,
)

CZT = get_preset("czt").resolution
CAL = EnergyCalibration.linear(0.75)
LINES_KEV = (122.1, 356.0, 661.7, 898.0, 1173.2, 1332.5, 1460.8, 1836.1, 2614.5)


def _true_significance(line: Line, mu_bg: np.ndarray) -> float:
    """A / sqrt(A + B), B the expected continuum within ±1.25 FWHM of the line."""
    f = float(CZT.fwhm_keV(line.energy_keV))
    e = CAL.centers_keV(mu_bg.size)
    b = mu_bg[np.abs(e - line.energy_keV) <= 1.25 * f].sum()
    return line.area / np.sqrt(line.area + b)


def _trials(n_trials: int, rng: np.random.Generator):
    for _ in range(n_trials):
        lines = [Line(e, float(rng.uniform(60, 3000))) for e in LINES_KEV]
        yield lines, synthesize(rng, lines, calibration=CAL, resolution=CZT)


def test_recall_centroid_and_area_at_5_sigma() -> None:
    rng = np.random.default_rng(20261214)
    found = total = 0
    centroid_err, pulls = [], []
    for lines, sp in _trials(40, rng):
        peaks = fit_peaks(sp.counts, search_peaks(sp), CAL, min_significance=3.0)
        e_found = np.array([p.energy_keV for p in peaks])
        for line in lines:
            others = [ln for ln in lines if ln is not line]
            bg = expected_counts(sp.n_channels, CAL, CZT, others)
            bg += expected_counts(sp.n_channels, CAL, CZT, [Line(line.energy_keV, 0.0)])
            if _true_significance(line, bg) < 5.0:
                continue
            total += 1
            f = float(CZT.fwhm_keV(line.energy_keV))
            if e_found.size == 0:
                continue
            i = int(np.argmin(np.abs(e_found - line.energy_keV)))
            if abs(e_found[i] - line.energy_keV) <= 0.5 * f:
                found += 1
                centroid_err.append(abs(e_found[i] - line.energy_keV) / f)
                pulls.append((peaks[i].net_area - line.area) / peaks[i].net_area_unc)
    assert total > 200
    assert found / total >= 0.98, f"recall {found}/{total}"
    assert np.percentile(centroid_err, 95) <= 0.1
    assert np.mean(np.abs(pulls) <= 2.0) >= 0.9, f"area pulls {np.percentile(np.abs(pulls), 90)}"
    assert abs(np.median(pulls)) < 0.5


@pytest.mark.parametrize("energy", [661.7, 1173.2, 1460.8])
def test_no_compton_edge_reported(energy: float) -> None:
    rng = np.random.default_rng(7)
    edge = compton_edge_keV(energy)
    for _ in range(10):
        sp = synthesize(rng, [Line(energy, 20000.0)], calibration=CAL, resolution=CZT)
        peaks = fit_peaks(sp.counts, search_peaks(sp), CAL)
        f = float(CZT.fwhm_keV(edge))
        assert not [p for p in peaks if abs(p.energy_keV - edge) < 2 * f], edge
        assert any(abs(p.energy_keV - energy) < 0.1 * CZT.fwhm_keV(energy) for p in peaks)


def test_flat_background_gives_few_false_peaks() -> None:
    rng = np.random.default_rng(3)
    false = 0
    for _ in range(10):
        sp = synthesize(rng, [], calibration=CAL, resolution=CZT, background_per_keV=200.0)
        false += len(fit_peaks(sp.counts, search_peaks(sp), CAL, min_significance=3.5))
    assert false <= 10


def test_analyze_cs137_czt_identifies_cs137_and_not_a_threat_from_background() -> None:
    rng = np.random.default_rng(11)
    bg_lines = norm_background(400.0, 250.0, 150.0, get_preset("czt").efficiency)
    sp = synthesize(rng, [*bg_lines, Line(661.7, 5000.0)], calibration=CAL, resolution=CZT)
    result = analyze(sp, "czt")
    names = [n.name for n in result.nuclides]
    assert names[0] == "Cs137", names
    d = result.to_dict()
    assert {"live_time_s", "peaks", "nuclides"} <= set(d)
    assert {"energy_keV", "fwhm_keV", "net_area", "net_area_unc", "significance"} <= set(
        d["peaks"][0]
    )
    conf = [n["confidence"] for n in d["nuclides"]]
    assert conf == sorted(conf, reverse=True) and all(0 <= c <= 1 for c in conf)
    bg = synthesize(rng, bg_lines, calibration=CAL, resolution=CZT)
    assert all(n.is_norm for n in analyze(bg, "czt").nuclides)


def test_resolution_estimated_when_not_given() -> None:
    rng = np.random.default_rng(5)
    lines = [Line(e, 8000.0) for e in (122.1, 661.7, 1173.2, 1332.5)]
    sp = synthesize(rng, lines, calibration=CAL, resolution=CZT)
    sp = Spectrum(sp.counts, sp.live_time_s, sp.real_time_s, calibration=CAL)
    result = analyze(sp)
    assert result.resolution_source == "estimated"
    assert abs(result.resolution.fwhm_keV(661.7) / CZT.fwhm_keV(661.7) - 1) < 0.15


def test_fwhm_override_scales_the_preset() -> None:
    rng = np.random.default_rng(9)
    sp = synthesize(rng, [Line(661.7, 5000.0)], calibration=CAL, resolution=CZT)
    result = analyze(sp, "clyc", fwhm_662_keV=12.6)
    assert result.resolution_source == "fwhm_662"
    assert abs(float(result.resolution.fwhm_keV(662.0)) - 12.6) < 1e-9


def test_cdte_escape_peak_is_labelled_and_not_a_nuclide() -> None:
    rng = np.random.default_rng(12)
    lines = [Line(122.1, 30000.0), Line(122.1 - 27.5, 1500.0), Line(122.1 - 23.2, 900.0)]
    sp = synthesize(rng, lines, calibration=CAL, resolution=CZT)
    result = analyze(sp, "czt")
    pairs = zip(result.peaks, result.peak_labels, strict=True)
    labels = {round(p.energy_keV): lab for p, lab in pairs}
    escapes = [e for e, lab in labels.items() if lab and lab.startswith("escape")]
    assert any(abs(e - 94.6) < 2 for e in escapes), labels
    assert [n.name for n in result.nuclides][:1] == ["Co57"]
