"""Synthetic gamma spectra with known truth, for tests and benchmarks.

A pure helper (the caller passes the random generator): photopeaks with the detector
resolution, each with a Compton continuum ending in a resolution-smeared edge and a broad
backscatter bump, an exponential background, an LLD cut-off and Poisson noise. It is the
shape a peak search must cope with, not a transport simulation.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from shared.spectra.model import (
    EnergyCalibration,
    ResolutionModel,
    Spectrum,
    backscatter_keV,
    compton_edge_keV,
)
from shared.spectra.presets import DetectorPreset, get_preset
from shared.spectra.special import erf, erfc
from shared.spectra.units import sigma_from_fwhm

__all__ = [
    "Line",
    "backscatter_keV",
    "compton_edge_keV",
    "norm_background",
    "nuclide_lines",
    "synthesize",
]


@dataclass(frozen=True)
class Line:
    """A photopeak: energy and expected net area (counts)."""

    energy_keV: float
    area: float


SOURCE_NUCLIDES: tuple[str, ...] = (
    "Am241",
    "Ba133",
    "Co57",
    "Co60",
    "Cs137",
    "Cs134",
    "Eu152",
    "Eu154",
    "Ir192",
    "Na22",
    "Mn54",
    "Y88",
    "Se75",
    "I131",
    "I123",
    "Tc99m",
    "Ga67",
    "In111",
    "Lu177",
    "Ho166m",
    "Sr85",
    "Zn65",
    "Ag110m",
    "Sb125",
    "Mo99",
    "Na24",
    "Hg203",
    "Cr51",
    "Co58",
    "U235",
    "Np237",
)
"""Field, medical, industrial and special nuclides the identification sweeps use as sources
(the test of identification quality and `bench/spectra.py --id-sweep` draw from one list)."""


def nuclide_lines(
    name: str, area: float, efficiency, min_intensity: float = 0.005, *, gammas_only: bool = True
) -> list[Line]:
    """Photopeaks of one nuclide from the packaged line table, scaled so its strongest
    (intensity × ``efficiency(E)``) line has net area ``area``; x-rays left out by default.
    """
    from shared.spectra.library import load_library

    lib = load_library()
    n = lib.index(name)
    sel = (lib.line_nuclide == n) & (lib.line_intensity >= min_intensity)
    if gammas_only:
        sel &= lib.line_kind != "x"
    e = lib.line_energy_keV[sel]
    r = lib.line_intensity[sel] * np.asarray(efficiency(e), dtype=float)
    return [Line(float(ei), float(area * ri / r.max())) for ei, ri in zip(e, r, strict=True)]


def norm_background(
    k40_area: float, ra226_area: float, th232_area: float, efficiency, min_intensity: float = 0.01
) -> list[Line]:
    """Lines of K-40 and the Ra-226 and Th-232 chains; the strongest line of each by
    intensity × ``efficiency(E)`` gets the given area, the others follow.
    """
    out: list[Line] = []
    for name, area in (("K40", k40_area), ("Ra226", ra226_area), ("Th232", th232_area)):
        out += nuclide_lines(name, area, efficiency, min_intensity)
    return out


def expected_counts(
    n_channels: int,
    calibration: EnergyCalibration,
    resolution: ResolutionModel,
    lines: Sequence[Line],
    *,
    compton_to_peak: float = 3.0,
    backscatter_fraction: float = 0.15,
    background_per_keV: float = 50.0,
    background_scale_keV: float = 300.0,
    lld_keV: float = 25.0,
) -> np.ndarray:
    """Expected counts per channel (no noise)."""
    edges = calibration.edges_keV(n_channels)
    centers = 0.5 * (edges[:-1] + edges[1:])
    width = np.diff(edges)
    mu = background_per_keV * np.exp(-centers / background_scale_keV) * width
    for line in lines:
        sigma = sigma_from_fwhm(float(resolution.fwhm_keV(line.energy_keV)))
        cdf = 0.5 * (1.0 + erf((edges - line.energy_keV) / (np.sqrt(2.0) * sigma)))
        mu += line.area * np.diff(cdf)
        ec = compton_edge_keV(line.energy_keV)
        sc = sigma_from_fwhm(float(resolution.fwhm_keV(ec)))
        level = compton_to_peak * line.area / ec  # counts per keV on the continuum
        mu += level * 0.5 * erfc((centers - ec) / (np.sqrt(2.0) * sc)) * width
        eb = backscatter_keV(line.energy_keV)
        sb = 3.0 * sigma_from_fwhm(float(resolution.fwhm_keV(eb))) + 8.0
        mu += (
            backscatter_fraction
            * line.area
            * np.exp(-0.5 * ((centers - eb) / sb) ** 2)
            / (np.sqrt(2.0 * np.pi) * sb)
            * width
        )
    lld = 0.5 * (1.0 + erf((centers - lld_keV) / 2.0))
    return mu * lld


def synthesize(
    rng: np.random.Generator,
    lines: Sequence[Line],
    *,
    n_channels: int = 4096,
    calibration: EnergyCalibration | None = None,
    resolution: ResolutionModel | None = None,
    live_time_s: float = 300.0,
    **shape: float,
) -> Spectrum:
    """A Poisson-noisy spectrum of ``lines`` (defaults: 4096 ch, 0.75 keV/ch, CZT 1.9 %)."""
    cal = calibration or EnergyCalibration.linear(0.75)
    res = resolution or ResolutionModel.from_points((59.5, 661.7), (3.2, 12.57))
    mu = expected_counts(n_channels, cal, res, lines, **shape)
    counts = rng.poisson(mu).astype(float)
    return Spectrum(counts, live_time_s, live_time_s * 1.01, 0, cal, res, "CZT", "synthetic")


def reference_czt_spectrum(seed: int = 42) -> tuple[Spectrum, DetectorPreset]:
    """The benchmark spectrum (`bench/spectra.py`), also for tests that want a realistic one:
    Cs-137 and Co-60 on K-40/U/Th background at GR1 resolution, 0.75 keV per channel."""
    preset = get_preset("czt")
    lines = norm_background(400.0, 250.0, 150.0, preset.efficiency)
    lines += [Line(661.7, 5000.0), Line(1173.2, 1500.0), Line(1332.5, 1400.0)]
    spectrum = synthesize(
        np.random.default_rng(seed),
        lines,
        calibration=EnergyCalibration.linear(0.75),
        resolution=preset.resolution,
    )
    return spectrum, preset
