"""Identification against synthetic spectra built from the line table on NORM background.

Self-consistent by construction (same table and efficiency curve make and read the spectra),
so it tests the matching, missed-line and explain-away logic, not the table itself.
"""

from __future__ import annotations

import numpy as np
import pytest

from shared.spectra import EnergyCalibration, analyze
from shared.spectra.presets import get_preset
from shared.spectra.synthetic import (
    SOURCE_NUCLIDES,
    Line,
    norm_background,
    nuclide_lines,
    synthesize,
)

SOURCES = SOURCE_NUCLIDES


def _setup(detector: str):
    preset = get_preset(detector)
    if detector == "hpge":
        return preset, EnergyCalibration.linear(0.25), 12000
    return preset, EnergyCalibration.linear(0.75), 4096


@pytest.mark.parametrize("detector", ["czt", "hpge"])
def test_sources_on_background_are_identified_first(detector: str) -> None:
    preset, cal, n_ch = _setup(detector)
    rng = np.random.default_rng(42)
    wrong = []
    for src in SOURCES:
        lines = nuclide_lines(src, float(rng.uniform(800, 20000)), preset.efficiency)
        lines += norm_background(300.0, 200.0, 120.0, preset.efficiency)
        sp = synthesize(rng, lines, n_channels=n_ch, calibration=cal, resolution=preset.resolution)
        threats = [n.name for n in analyze(sp, detector).nuclides if not n.is_norm]
        if not threats or threats[0] != src:
            wrong.append((src, threats))
    assert len(wrong) <= 1, wrong


@pytest.mark.parametrize("detector", ["czt", "hpge", "clyc"])
def test_background_alone_is_no_threat(detector: str) -> None:
    preset, cal, n_ch = _setup(detector)
    rng = np.random.default_rng(7)
    threats = []
    reported_norm = 0
    for _ in range(12):
        areas = rng.uniform(100, 3000), rng.uniform(80, 2000), rng.uniform(50, 1500)
        lines = norm_background(*(float(a) for a in areas), preset.efficiency)
        sp = synthesize(rng, lines, n_channels=n_ch, calibration=cal, resolution=preset.resolution)
        nuclides = analyze(sp, detector).nuclides
        threats += [n.name for n in nuclides if not n.is_norm]
        reported_norm += any(n.name == "K40" for n in nuclides)
    assert not threats
    assert reported_norm >= 10


def test_weak_radium_chain_claims_its_peaks_before_a_threat_can() -> None:
    """CLYC background whose U chain shows Pb-214 352 and Bi-214 609/1120 keV but stays
    below 0.5 confidence (its 295 keV line is lost next to 352): the chain still accounts for
    two peaks, so it goes first and leaves no I-131 (364 keV) or Zn-65 (1115 keV) to report.
    Before, 4 of these 20 spectra alarmed."""
    preset, cal, n_ch = _setup("clyc")
    threats = []
    for seed in range(20):
        rng = np.random.default_rng(seed)
        lines = norm_background(959.0, 685.0, 474.0, preset.efficiency)
        sp = synthesize(rng, lines, n_channels=n_ch, calibration=cal, resolution=preset.resolution)
        threats += [(seed, n.name) for n in analyze(sp, "clyc").nuclides if not n.is_norm]
    assert not threats, threats


def test_environmental_labels_use_the_nearest_background_line() -> None:
    # 511 keV is the first entry of the JSON table and 803 keV Pb-206(n,n') the tenth: the
    # nearest background line must be found wherever it sits in the table, and the HPGe-only
    # lines (Ge activation at 139.7 keV) must not label a CZT peak (Tc-99m's 140.5 keV).
    preset, cal, n_ch = _setup("czt")
    rng = np.random.default_rng(5)
    lines = [Line(140.5, 20000.0), Line(511.0, 8000.0), Line(803.1, 6000.0)]
    lines += norm_background(300.0, 200.0, 120.0, preset.efficiency)
    sp = synthesize(rng, lines, n_channels=n_ch, calibration=cal, resolution=preset.resolution)
    result = analyze(sp, "czt")
    pairs = zip(result.peaks, result.peak_labels, strict=True)
    by_energy = {round(p.energy_keV): label for p, label in pairs}
    near = {e: next(v for k, v in by_energy.items() if abs(k - e) <= 3) for e in (140, 511, 803)}
    assert near[511] is not None and near[511].startswith("annihilation")
    assert near[803] == "Pb-206(n,n')"
    assert near[140] is None or "HPGe" not in near[140]


def test_equal_explanations_are_reported_as_a_tie_or_a_group() -> None:
    """Tc-99m's 140.5 keV alone is Mo-99's as well (its 739.5 keV too weak to show), and 511 keV
    alone is any positron emitter: the result names the alternatives, not a coin flip."""
    preset, cal, n_ch = _setup("czt")
    for src, seed in (("Tc99m", 3), ("F18", 4)):
        rng = np.random.default_rng(seed)
        lines = nuclide_lines(src, 3000.0, preset.efficiency)
        lines += norm_background(300.0, 200.0, 120.0, preset.efficiency)
        sp = synthesize(rng, lines, n_channels=n_ch, calibration=cal, resolution=preset.resolution)
        first = next(n for n in analyze(sp, "czt").nuclides if not n.is_norm)
        assert src in (first.name, *first.ties), (src, first)
        d = first.to_dict()
        assert d["ties"] == list(first.ties) and "group" in d
    assert first.group == "positron emitter" and {"Ga68", "Cu64"} <= {first.name, *first.ties}
    rng = np.random.default_rng(5)
    lines = nuclide_lines("Na22", 3000.0, preset.efficiency)
    sp = synthesize(rng, lines, n_channels=n_ch, calibration=cal, resolution=preset.resolution)
    na = next(n for n in analyze(sp, "czt").nuclides if not n.is_norm)
    assert (na.name, na.ties, na.group) == ("Na22", (), None)  # 1274.5 keV tells it apart


def test_th228_source_is_found_but_not_on_a_thorium_background() -> None:
    """Th-228 is the Th-232 chain below Ra-228: a source shows Pb-212/Tl-208 without Ac-228's
    911/969 keV, a thorium background shows both (test_background_alone_is_no_threat and the
    scintillator background sweeps check that Th-228 is not reported there)."""
    preset, cal, n_ch = _setup("czt")
    for seed in range(3):
        rng = np.random.default_rng(seed)
        lines = nuclide_lines("Th228", float(rng.uniform(2000, 12000)), preset.efficiency)
        lines += norm_background(300.0, 200.0, 120.0, preset.efficiency)
        sp = synthesize(rng, lines, n_channels=n_ch, calibration=cal, resolution=preset.resolution)
        threats = [n.name for n in analyze(sp, "czt").nuclides if not n.is_norm]
        assert threats[:1] == ["Th228"], (seed, threats)
