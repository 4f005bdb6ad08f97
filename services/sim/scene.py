"""The gamma lines of a scenario's sources, and what each drone's detectors see of them. Pure.

Why: a scenario may hold sources of several nuclides (`[[field.sources]] nuclide = "Co60"`);
the emulated GR1 and CLYC at a drone must then see the *sum* of the sources' spectra there,
each nuclide's lines in the proportions of its decay, not one Cs-137 line scaled to the gross
rate. What is modelled, per drone position and world tick:

* each source's counted CZT rate r_k there (the field's own law: `strength_cps_at_1m` is the
  CZT gross rate at 1 m, 1/R², air and boxes), summed per nuclide n into R_n;
* R_n / C_n decays' worth of photons reaching the detector, C_n the CZT counts above the LLD
  per unit of incident decay rate (the nuclide's line intensities I_n,i through the CZT
  response model, `gamma_response`): incident rate of line i = Σ_n (R_n / C_n) · I_n,i, so the
  emulated GR1 counts exactly the field's gross rate and every line in its physical share;
* the CLYC gets the same photon mix as line weights (its own photofraction and Compton model
  apply; its efficiency is taken as flat across the lines), 90 % of the line weight, plus the
  ground's K-40 line at 10 % as before.

Not modelled: neutrons from a gamma source's nuclide (none of the line library's nuclides is
a neutron emitter; neutron sources stay the scenario's `[neutron]` section), coincidence
summing, scatter in air beyond the field's attenuation.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from shared.spectra.library import load_library

K40_KEV = 1460.82
K40_CLYC_WEIGHT = 0.1
"""Share of the CLYC's line weight that is the ground's K-40 (the world's scene before)."""


@dataclass(frozen=True)
class SceneLines:
    """The union of the scenario's nuclides' lines: energies and photons per decay."""

    nuclides: tuple[str, ...]
    energies_keV: tuple[float, ...]
    intensity: np.ndarray
    """(n_nuclides, n_lines): photons per decay of nuclide n at line i (0 if not its line)."""

    def incident_per_decay(self, decays_per_s: Sequence[float]) -> np.ndarray:
        """Incident photons/s per line for decay rates (per nuclide, same order)."""
        decays = np.asarray(decays_per_s, dtype=float)
        if decays.shape != (len(self.nuclides),) or np.any(~np.isfinite(decays)):
            raise ValueError(f"need {len(self.nuclides)} finite decay rates, got {decays}")
        return np.maximum(decays, 0.0) @ self.intensity

    def clyc_line_weights(self, decays_per_s: Sequence[float]) -> tuple[float, ...]:
        """Weights of `clyc_lines()`: the photon mix (90 %) and K-40 (10 %)."""
        photons = self.incident_per_decay(decays_per_s)
        total = float(photons.sum())
        if total <= 0.0:
            return (*(0.0 for _ in photons), 1.0)
        mix = photons / total * (1.0 - K40_CLYC_WEIGHT)
        return (*(float(w) for w in mix), K40_CLYC_WEIGHT)

    def clyc_lines(self) -> tuple[tuple[float, float], ...]:
        """The CLYC model's line list (energy, nominal weight): these lines, then K-40."""
        n = len(self.energies_keV)
        return (*((e, 1.0 / max(n, 1)) for e in self.energies_keV), (K40_KEV, K40_CLYC_WEIGHT))


def scene_lines(nuclides: Sequence[str]) -> SceneLines:
    """The lines of `nuclides` (line library keys), merged on equal energies."""
    library = load_library()
    names = tuple(dict.fromkeys(nuclides))
    per = [library.lines_of(name) for name in names]
    energies = sorted({e for lines in per for e, _ in lines})
    index = {e: i for i, e in enumerate(energies)}
    intensity = np.zeros((len(names), len(energies)))
    for n, lines in enumerate(per):
        for e, i in lines:
            intensity[n, index[e]] += i
    return SceneLines(names, tuple(float(e) for e in energies), intensity)


def rates_by_nuclide(
    source_rates_cps: np.ndarray, source_nuclides: Sequence[str], nuclides: Sequence[str]
) -> np.ndarray:
    """Sum each source's counted rate into its nuclide's (order of `nuclides`)."""
    out = np.zeros(len(nuclides))
    where = {name: i for i, name in enumerate(nuclides)}
    for rate, name in zip(np.asarray(source_rates_cps, dtype=float), source_nuclides, strict=True):
        out[where[name]] += rate
    return out
