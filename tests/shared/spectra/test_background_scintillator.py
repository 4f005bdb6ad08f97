"""Background on scintillators (CsI, NaI): no threat from NORM alone, sources still found.

Synthetic spectra from the line table on K/U/Th background (seeded). The cases are the ones
the CsI identification sweep (`bench/spectra.py --id-sweep csi`) showed as false threats:
the K-40 Compton edge taken for Co-60/Zn-65, U/Th chain lines taken for I-131, Zn-65,
Ag-110m and Y-88 when the chains explained their peaks one at a time.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from shared.spectra import EnergyCalibration, analyze
from shared.spectra.analysis import band_plan_for
from shared.spectra.identify.norm import nnls_small, solve_small
from shared.spectra.library import parse_library
from shared.spectra.presets import get_preset
from shared.spectra.search import search_channels, search_floor
from shared.spectra.synthetic import norm_background, nuclide_lines, synthesize

_CAL = EnergyCalibration.linear(0.75)


def _background(detector: str, rng: np.random.Generator, k40: float, u: float, th: float):
    preset = get_preset(detector)
    lines = norm_background(k40, u, th, preset.efficiency)
    return analyze(synthesize(rng, lines, calibration=_CAL, resolution=preset.resolution), detector)


@pytest.mark.parametrize("detector", ["csi", "nai", "clyc"])
def test_background_sweep_spectra_give_no_threat(detector: str) -> None:
    """The 30 background spectra of `bench/spectra.py --id-sweep` (seed 11; K/U/Th areas
    drawn in 100–3000/80–2000/50–1500). Before the joint NORM fit and the Compton-edge
    label: 6 (CsI) and 4 (NaI) of them reported a threat; then still one CsI (Tc-99m on the
    backscatter bump of Pb-214 352 keV at ~148 keV), two NaI (Y-88 on Ac-228 911 keV, Na-24
    on a Tl-208 2614 keV peak fitted 90 keV high in a region chained from K-40 1461 keV) and
    three CLYC ones."""
    rng = np.random.default_rng(11)
    alarms = []
    for k in range(30):
        areas = rng.uniform(100, 3000), rng.uniform(80, 2000), rng.uniform(50, 1500)
        threats = [n.name for n in _background(detector, rng, *map(float, areas)).nuclides]
        threats = [t for t in threats if t not in ("K40", "Ra226", "Th232", "Be7", "Lu176")]
        if threats:
            alarms.append((k, threats))
    assert not alarms


def test_backscatter_bump_is_labelled_and_a_source_there_is_not() -> None:
    """CsI background 23 of a seed-16 background sweep (areas drawn as in the seed-11 one,
    where the table's own lines made it background 24): the U-chain lines' backscatter piles
    up near 142 keV into a peak, which passed for Tc-99m (140 keV). It is labelled now; a
    real Tc-99m source on the same background is still the first threat."""
    preset = get_preset("csi")
    rng = np.random.default_rng(16)
    for _ in range(24):
        areas = rng.uniform(100, 3000), rng.uniform(80, 2000), rng.uniform(50, 1500)
        lines = norm_background(*map(float, areas), preset.efficiency)
        spectrum = synthesize(rng, lines, calibration=_CAL, resolution=preset.resolution)
    result = analyze(spectrum, "csi")
    labels = [
        label
        for p, label in zip(result.peaks, result.peak_labels, strict=True)
        if 130.0 < p.energy_keV < 160.0
    ]
    assert labels and all((label or "").startswith("backscatter") for label in labels)
    assert not [n.name for n in result.nuclides if not n.is_norm]
    for seed in range(4):
        rng = np.random.default_rng(400 + seed)
        lines = nuclide_lines("Tc99m", float(rng.uniform(1500, 6000)), preset.efficiency)
        lines += norm_background(*map(float, areas), preset.efficiency)
        spectrum = synthesize(rng, lines, calibration=_CAL, resolution=preset.resolution)
        threats = [n.name for n in analyze(spectrum, "csi").nuclides if not n.is_norm]
        assert threats[:1] == ["Tc99m"], (seed, threats)


def test_k40_compton_edge_is_not_co60() -> None:
    """Strong K-40 with little U: its 1243 keV Compton edge makes a 6–8σ lobe near 1160 keV
    at CsI resolution (7.5 %), which was reported as Co-60 (1173 keV, its 1332 keV "hidden"
    1.5 FWHM below K-40's 1461) or Zn-65 (1115 keV): 4 of these 12 spectra before. The search
    does find the lobe; the fit's edge test drops it (in its own region, not chained to K-40
    1461 keV), or the identification labels it: never an unlabelled peak there."""
    preset = get_preset("csi")
    found, threats, unlabelled = 0, [], []
    for seed in range(12):
        rng = np.random.default_rng(seed)
        lines = norm_background(2600.0, 120.0, 600.0, preset.efficiency)
        spectrum = synthesize(rng, lines, calibration=_CAL, resolution=preset.resolution)
        plan = band_plan_for(spectrum.counts.size, _CAL, preset.resolution)
        floor = search_floor(spectrum.counts, plan.fwhm_ch)
        cand = search_channels(spectrum.counts, plan.fwhm_ch, threshold=3.0, floor=floor, plan=plan)
        e_cand = _CAL.energy(cand.centroid_ch + 0.5)
        found += bool(((e_cand > 1100.0) & (e_cand < 1260.0)).any())
        result = analyze(spectrum, "csi")
        threats += [n.name for n in result.nuclides if not n.is_norm]
        unlabelled += [
            (seed, round(p.energy_keV, 1))
            for p, label in zip(result.peaks, result.peak_labels, strict=True)
            if 1100.0 < p.energy_keV < 1260.0 and not (label or "").startswith("Compton edge")
        ]
    assert not threats
    assert found >= 4  # the scenario makes lobes: the checks above are not vacuous
    assert not unlabelled


def test_co60_source_is_not_labelled_a_compton_edge() -> None:
    """The edge label must not take a real Co-60 1173 keV peak (1332 keV's edge is at
    1118 keV): as strong as the 1332 keV peak, it is above a quarter of its parent."""
    preset = get_preset("csi")
    for seed in range(6):
        rng = np.random.default_rng(100 + seed)
        lines = nuclide_lines("Co60", float(rng.uniform(800, 20000)), preset.efficiency)
        lines += norm_background(300.0, 200.0, 120.0, preset.efficiency)
        sp = synthesize(rng, lines, calibration=_CAL, resolution=preset.resolution)
        result = analyze(sp, "csi")
        threats = [n.name for n in result.nuclides if not n.is_norm]
        assert threats[:1] == ["Co60"], (seed, threats)
        labels = dict(
            zip((round(p.energy_keV) for p in result.peaks), result.peak_labels, strict=True)
        )
        assert all(not (lab or "").startswith("Compton") for e, lab in labels.items() if e > 1100)


def test_u_and_th_chains_explain_their_shared_peaks_jointly() -> None:
    """Strong U and Th chains: Pb-214 352 / Ac-228 338, Bi-214 609 / Tl-208 583 and
    Ac-228 911 / Bi-214 934 keV share peaks at CsI resolution. Claimed one chain at a time,
    the second chain lost its lines: both were reported in none of these 10 spectra, and
    I-131 (on Pb-214 352) appeared. What is left here is Zn-65 where the K-40 Compton-edge
    lobe merges with Bi-214 1120 keV, Na-24 on a displaced Tl-208 2614 keV peak, one Co-60
    and one Ag-110m (see docs/spectra.md)."""
    threats, both = [], 0
    for seed in range(10):
        result = _background("csi", np.random.default_rng(seed), 2760.0, 1750.0, 1130.0)
        names = {n.name for n in result.nuclides}
        threats += [n.name for n in result.nuclides if not n.is_norm]
        both += {"Ra226", "Th232"} <= names
    assert both >= 8
    assert not {"I131", "Y88"} & set(threats), threats


@pytest.mark.parametrize("detector", ["csi", "nai"])
def test_source_on_norm_lines_is_not_absorbed_by_the_background_fit(detector: str) -> None:
    """I-131's 364/284/637 keV sit on Pb-214 352/295 and Bi-214 609 keV: the joint chain
    fit must leave a strong I-131 to I-131 (peaks it would overpredict leave the fit)."""
    preset = get_preset(detector)
    for seed in range(6):
        rng = np.random.default_rng(300 + seed)
        lines = nuclide_lines("I131", float(rng.uniform(2000, 8000)), preset.efficiency)
        lines += norm_background(300.0, 200.0, 120.0, preset.efficiency)
        sp = synthesize(rng, lines, calibration=_CAL, resolution=preset.resolution)
        threats = [n.name for n in analyze(sp, detector).nuclides if not n.is_norm]
        assert threats[:1] == ["I131"], (seed, threats)


def test_np237_is_not_taken_for_lu176_background() -> None:
    """Np-237's 86/312 keV peaks match Lu-176's 88/307 keV; Lu-176 is intrinsic to LYSO and
    not ambient background, so it must not claim them before Np-237 is scored."""
    preset = get_preset("csi")
    rng = np.random.default_rng(12)
    lines = nuclide_lines("Np237", 4000.0, preset.efficiency)
    lines += norm_background(300.0, 200.0, 120.0, preset.efficiency)
    sp = synthesize(rng, lines, calibration=_CAL, resolution=preset.resolution)
    threats = [n.name for n in analyze(sp, "csi").nuclides if not n.is_norm]
    assert threats[:1] == ["Np237"]


def _sweep_background(detector: str, seed: int, index: int):
    """Background ``index`` of the `bench/spectra.py --id-sweep` background sweep at
    ``seed``: its K/U/Th areas and its spectrum."""
    preset = get_preset(detector)
    rng = np.random.default_rng(seed)
    for _ in range(index + 1):
        drawn = rng.uniform(100, 3000), rng.uniform(80, 2000), rng.uniform(50, 1500)
        areas = tuple(float(a) for a in drawn)
        lines = norm_background(*areas, preset.efficiency)
        spectrum = synthesize(rng, lines, calibration=_CAL, resolution=preset.resolution)
    return areas, spectrum


@pytest.mark.parametrize(
    ("detector", "index", "source", "need"),
    [
        # Np-237 on its 4.5 % 340.5 keV line once the U/Th chains had claimed the 298 keV
        # peak that held a tenth of what its 38.7 % 312 keV line then predicted. As a
        # source at CLYC resolution Ba-133 (81/302/356 keV) takes Np-237's 86/312 keV
        # peaks and Pb-214's 352 keV in 2 of the 6.
        ("clyc", 17, "Np237", 4),
        # Cr-51 on a 333.9 ± 2.2 keV peak 13.8 keV above its line, 4.5 keV below Ac-228's.
        ("nai", 28, "Cr51", 6),
    ],
)
def test_seed5_backgrounds_give_no_threat_and_the_source_still_shows(
    detector: str, index: int, source: str, need: int
) -> None:
    """The two backgrounds of the seed-5 sweep that reported a threat with the evaluated
    line library; the nuclide they reported, on top of the same background (its strongest
    line at 3000–8000 counts, 6 spectra), is still the first threat in ``need`` of them."""
    areas, spectrum = _sweep_background(detector, 5, index)
    result = analyze(spectrum, detector)
    assert not [n.name for n in result.nuclides if not n.is_norm]
    preset = get_preset(detector)
    firsts = []
    for seed in range(6):
        rng = np.random.default_rng(500 + seed)
        lines = nuclide_lines(source, 1.0, preset.efficiency)
        scale = float(rng.uniform(3000, 8000)) / max(x.area for x in lines)
        lines = [type(x)(x.energy_keV, x.area * scale) for x in lines]
        lines += norm_background(*areas, preset.efficiency)
        spectrum = synthesize(rng, lines, calibration=_CAL, resolution=preset.resolution)
        threats = [n.name for n in analyze(spectrum, detector).nuclides if not n.is_norm]
        firsts.append(threats[:1])
    assert firsts.count([source]) >= need, firsts


def test_library_ambient_flag() -> None:
    from shared.spectra.library import load_library

    lib = load_library()
    ambient = {n for n, a in zip(lib.names, lib.is_ambient.tolist(), strict=True) if a}
    assert {"K40", "Ra226", "Th232"} <= ambient
    assert "Lu176" not in ambient and lib.is_norm[lib.index("Lu176")]
    doc = {
        "nuclides": {
            "X1": {
                "display": "X",
                "category": "NORM",
                "source": "t",
                "ambient": "yes",
                "lines": [[100.0, 10.0, "X1", "g"]],
            }
        }
    }
    with pytest.raises(ValueError, match="ambient"):
        parse_library(json.loads(json.dumps(doc)))


def test_small_nnls_matches_brute_force() -> None:
    rng = np.random.default_rng(3)
    for k in (1, 2, 3, 4):
        for _ in range(50):
            a = rng.normal(size=(6, k))
            b = rng.normal(size=6)
            x = np.array(nnls_small((a.T @ a).tolist(), (a.T @ b).tolist()))
            assert (x >= 0).all()
            # Optimal: no feasible coordinate step lowers the residual (KKT conditions).
            grad = a.T @ (a @ x - b)
            assert np.all(grad[x > 0] == pytest.approx(0.0, abs=1e-9))
            assert np.all(grad[x == 0] >= -1e-9)


def test_small_solve_matches_numpy() -> None:
    rng = np.random.default_rng(4)
    for n in (1, 2, 3, 4, 5):
        for _ in range(30):
            a, b = rng.normal(size=(n, n)), rng.normal(size=n)
            assert solve_small(a.tolist(), b.tolist()) == pytest.approx(
                np.linalg.solve(a, b).tolist(), rel=1e-9, abs=1e-9
            )
    assert solve_small([[1.0, 2.0], [2.0, 4.0]], [1.0, 2.0]) is None
