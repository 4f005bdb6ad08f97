"""Counting channels of the fast simulator: gross CZT counts and per-nuclide photopeak counts.

Why per nuclide: with two nuclides in the field the gross counts cannot say which source is
which; the photopeak counts of each nuclide's main lines can. What is modelled, per source k of
nuclide c and per step, from the emulators' CZT response (`gamma_response.gr1_czt`):

* gross counts: the field's rate (unchanged: `strength_cps_at_1m` is the gross rate at 1 m);
* channel c: the net full-energy-peak counts of c's main lines (≥ 100 keV and ≥ 10 % of its
  strongest line) — Poisson with mean f_c · λ_k dt from c's sources only, f_c the ratio of
  the photopeak counts of those lines to all counts of all c's lines in the CZT spectrum
  model (interaction probability × peak-to-total, as the emulators draw them), plus a small net
  background (5 % of the gross background). The continuum under each peak, including other
  nuclides' Compton continua, is taken as removed by side-window subtraction; the extra
  variance that subtraction adds is NOT modelled (the channel is Poisson).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from services.sim.gamma_response import GammaLine, expected_spectrum, gr1_czt
from shared.radiation_field import Field
from shared.spectra.library import load_library
from shared.spectra.roi_lines import main_lines

GROSS = "gross"
NET_BACKGROUND_FRACTION = 0.05


@dataclass(frozen=True)
class SimChannel:
    """A channel: its name, nuclide (None for gross), per-source weight and background."""

    name: str
    nuclide: str | None
    weights: np.ndarray  # (n_sources,): fraction of each source's gross rate it counts
    background_cps: float


@lru_cache(maxsize=64)
def counts_per_photon(energy_keV: float, photopeak: bool) -> float:
    """Counts per incident photon in the emulators' CZT spectrum model: all counts in its
    channels (gross) or the full-energy-peak component (photopeak)."""
    spectrum = expected_spectrum(gr1_czt(), [GammaLine(energy_keV, 1.0)])
    if photopeak:
        return float(spectrum.components["photopeak"].sum())
    return spectrum.total_rate_cps


def photopeak_fraction(nuclide: str) -> float:
    """Photopeak counts of the main lines per gross count of the nuclide in the CZT."""
    gross = sum(i * counts_per_photon(e, False) for e, i in load_library().lines_of(nuclide))
    peak = sum(i * counts_per_photon(e, True) for e, i in main_lines(nuclide))
    return peak / gross


def sim_channels(field: Field) -> list[SimChannel]:
    """Gross always; one photopeak channel per nuclide when the sources have several."""
    n = len(field.sources)
    out = [SimChannel(GROSS, None, np.ones(n), field.background_cps)]
    nuclides = sorted({s.nuclide for s in field.sources})
    if len(nuclides) < 2:
        return out
    for nuc in nuclides:
        f = photopeak_fraction(nuc)
        w = np.array([f if s.nuclide == nuc else 0.0 for s in field.sources])
        out.append(SimChannel(nuc, nuc, w, NET_BACKGROUND_FRACTION * field.background_cps))
    return out
