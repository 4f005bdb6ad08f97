"""Sources on background at scintillator resolution: the nuclide is the first threat.

Synthetic spectra from the line table (seeded), the source's strongest line 2000–16000
counts on K/U/Th background, as in `bench/spectra.py --id-sweep`. These are the cases that
sweep lost: U-235 in CsI and NaI (its 143.8 keV line taken for a Cs escape peak of
185.7 keV and then for Tc-99m; a residual refit that made the 185.7 keV multiplet
degenerate and dropped it), Ba-133 in NaI (Xe-133 on the 81 keV peak alone first).
"""

from __future__ import annotations

import numpy as np
import pytest

from shared.spectra import EnergyCalibration, analyze
from shared.spectra.fit import fit_channels
from shared.spectra.presets import get_preset
from shared.spectra.synthetic import Line, norm_background, nuclide_lines, synthesize

_CAL = EnergyCalibration.linear(0.75)


def _first_threats(detector: str, nuclide: str, seed: int, n: int) -> list[list[str]]:
    preset = get_preset(detector)
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        lines = nuclide_lines(nuclide, float(rng.uniform(2000, 16000)), preset.efficiency)
        lines += norm_background(300.0, 200.0, 120.0, preset.efficiency)
        spectrum = synthesize(rng, lines, calibration=_CAL, resolution=preset.resolution)
        out.append([m.name for m in analyze(spectrum, detector).nuclides if not m.is_norm])
    return out


@pytest.mark.parametrize(
    ("detector", "nuclide"), [("csi", "U235"), ("nai", "U235"), ("nai", "Ba133")]
)
def test_source_is_the_first_threat(detector: str, nuclide: str) -> None:
    results = _first_threats(detector, nuclide, seed=500, n=6)
    assert all(r[:1] == [nuclide] for r in results), results


def test_multiplet_centroids_do_not_meet() -> None:
    """Two candidates 1.2 FWHM apart beside a strong peak: each Gaussian stays on its side
    of the midpoint between their starts, so the pair cannot become one degenerate peak."""
    preset = get_preset("csi")
    lines = [Line(185.7, 10000.0), Line(205.3, 800.0), Line(163.4, 1000.0)]
    rng = np.random.default_rng(7)
    counts = synthesize(rng, lines, calibration=_CAL, resolution=preset.resolution).counts
    fwhm = float(preset.resolution.fwhm_keV(np.array([195.0]))[0]) / 0.75
    start = np.array([185.7, 206.9]) / 0.75 - 0.5
    fit = fit_channels(counts, start, np.full(2, fwhm), iterations=3)
    mid = start.mean()
    assert fit["centroid"][0] <= mid <= fit["centroid"][1], fit["centroid"]


def test_am241_on_the_emulated_gr1_with_the_czt_preset() -> None:
    """The emulator's GR1 response (CZT tail, escape peaks, Klein–Nishina continuum) has
    4.5 keV FWHM at 59.5 keV where the CZT preset says 3.2 keV: with the width held within
    ±10 % of the preset the 59.5 keV peak fitted at χ²/dof 25 and Am-241 was lost."""
    from services.sim.gamma_response import Background, GammaLine, expected_spectrum, gr1_czt
    from shared.spectra.model import Spectrum

    detector = gr1_czt()
    lines = [GammaLine(59.54, 32.0), GammaLine(26.34, 0.8)]
    mu = expected_spectrum(detector, lines, Background()).total_cps * 300.0
    mu[: int(25.0 / 0.75)] = 0.0  # LLD
    for seed in range(3):
        counts = np.random.default_rng(seed).poisson(mu).astype(float)
        spectrum = Spectrum(counts, 300.0, 303.0, 0, _CAL, None, "CZT", "emulated GR1")
        names = [m.name for m in analyze(spectrum, "czt").nuclides if not m.is_norm]
        assert names[:1] == ["Am241"], (seed, names)


def test_ba133_behind_steel_in_czt() -> None:
    """Ba-133 behind 2 cm of steel keeps 276/303/356/384 keV and all but loses 81 keV
    (×0.002). Counting the lost 81 keV line as missed (its response is the largest of all
    in CZT) left Ba-133 at 0.2 and Hg-203 (279 keV) first. (In CsI the shielded 303/356/384
    keV blend on Pb-214 352 keV is still lost in 4 of 4 sweep spectra: not solved.)"""
    detector = "czt"
    preset = get_preset(detector)
    rng = np.random.default_rng(600)
    mu_81, mu_356 = 0.56 * 7.87 * 2.0, 0.10 * 7.87 * 2.0  # iron, cm²/g × g/cm³ × cm
    for _ in range(3):
        lines = nuclide_lines("Ba133", 1.0, preset.efficiency)
        lines = [
            Line(x.energy_keV, x.area * np.exp(-(mu_81 if x.energy_keV < 100 else mu_356)))
            for x in lines
        ]
        scale = float(rng.uniform(3000, 12000)) / max(x.area for x in lines)
        lines = [Line(x.energy_keV, x.area * scale) for x in lines]
        lines += norm_background(300.0, 200.0, 120.0, preset.efficiency)
        spectrum = synthesize(rng, lines, calibration=_CAL, resolution=preset.resolution)
        threats = [m.name for m in analyze(spectrum, detector).nuclides if not m.is_norm]
        assert threats[:1] == ["Ba133"], threats
