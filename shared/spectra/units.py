"""Physical constants and conversions the spectrum analysis uses, each defined once.

Plain Python floats (not numpy scalars): they multiply into fitted-peak fields that reach the
wire, where a numpy scalar is refused.
"""

from __future__ import annotations

import math

__all__ = ["ELECTRON_REST_ENERGY_KEV", "FWHM_PER_SIGMA", "sigma_from_fwhm"]

ELECTRON_REST_ENERGY_KEV = 510.999
"""mₑc² (keV), for Compton edges and backscatter energies; 511 keV annihilation lines are
the library's tabulated energy."""

FWHM_PER_SIGMA = 2.0 * math.sqrt(2.0 * math.log(2.0))
"""FWHM of a Gaussian over its σ, 2√(2 ln 2) ≈ 2.3548."""


def sigma_from_fwhm(fwhm: float) -> float:
    """σ of a Gaussian of full width at half maximum ``fwhm`` (same unit)."""
    return fwhm / FWHM_PER_SIGMA
