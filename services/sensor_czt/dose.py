"""Ambient dose equivalent rate H*(10) from a GR1 spectrum: the G(E) spectrum-to-dose method. Pure.

A count rate is not a dose rate: a 60 keV photon makes a count in a 1 cm³ CZT far more often
than a 1.3 MeV one, yet delivers a tenth of the dose. The standard conversion (Moriuchi's
G(E) function, used by every spectrometric dose-rate meter) weighs each count by a function of
its deposited energy,

    H*(10) rate = Σ_i n_i · G(E_i) / t_live,

with G fitted once so that the detector's response to monoenergetic photons reproduces the
fluence-to-H*(10) conversion coefficients: for every energy E_j of the table,
Σ_ch R_j(ch) · G(E_ch) = h*(10)(E_j), where R_j is the expected counts per channel per unit
fluence (photons/cm²) at E_j. G here is Σ_k a_k x^k with x = log10(E / 300 keV) (centred on
the fitted range, so the fit is well conditioned), in pSv per count.

The coefficients below come from `tools/fit_gr1_dose.py` (re-run it and paste its output when
the detector's response model changes): the response is the GR1 model of the emulator (1 cm²
face, 1 cm CZT, peak-to-total, Compton continuum, tail, escape and backscatter terms), with the
default LLD (channel 32, 24 keV) applied, fitted on the ICRP 74 / ICRU 57 photon coefficients
from 30 keV to 3 MeV. Method, limits and uncertainty: docs/dose.md.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

ICRP74_H10_PER_FLUENCE: tuple[tuple[float, float], ...] = (
    (10.0, 0.061),
    (15.0, 0.83),
    (20.0, 1.05),
    (30.0, 0.81),
    (40.0, 0.64),
    (50.0, 0.55),
    (60.0, 0.51),
    (80.0, 0.53),
    (100.0, 0.61),
    (150.0, 0.89),
    (200.0, 1.20),
    (300.0, 1.80),
    (400.0, 2.38),
    (500.0, 2.93),
    (600.0, 3.44),
    (800.0, 4.38),
    (1000.0, 5.20),
    (1500.0, 6.90),
    (2000.0, 8.60),
    (3000.0, 11.1),
    (4000.0, 13.4),
    (5000.0, 15.5),
    (6000.0, 17.6),
    (8000.0, 21.6),
    (10000.0, 25.6),
)
"""(photon energy keV, H*(10)/Φ in pSv·cm²): ICRP Publication 74 (1996), Annex A, the same
values as ICRU Report 57 (1998), for photons in a broad parallel beam on the ICRU sphere."""

FIT_RANGE_KEV = (30.0, 3000.0)
"""The table energies the G function is fitted on: above the LLD, within the GR1's 3 MeV."""

G_COEFFICIENTS: tuple[float, ...] = (
    5.969382614947003,
    32.96750102997948,
    68.61563472451105,
    27.200002419769472,
    -79.2559548202505,
    -59.012795361557295,
    51.58554532046648,
    44.91944031975547,
)
"""a_k of G(E) = Σ a_k x^k, x = log10(E / 300 keV), pSv per count (`tools/fit_gr1_dose.py`)."""
G_ORDER = 8
"""Number of terms: the fewest with which G reproduces every table energy within 5 %."""
G_REF_KEV = 300.0

PSV_PER_S_TO_USV_PER_H = 3600.0 * 1e-6


def icrp74_h10(energy_keV: float | np.ndarray) -> np.ndarray:
    """H*(10)/Φ (pSv·cm²) at `energy_keV`, log-log interpolated in the ICRP 74 table."""
    table = np.asarray(ICRP74_H10_PER_FLUENCE)
    e = np.clip(np.asarray(energy_keV, dtype=float), table[0, 0], table[-1, 0])
    return np.exp(np.interp(np.log(e), np.log(table[:, 0]), np.log(table[:, 1])))


def g_function(
    energy_keV: np.ndarray, coefficients: Sequence[float] = G_COEFFICIENTS
) -> np.ndarray:
    """G(E) in pSv per count, clipped at 0 (the polynomial is only fitted over FIT_RANGE_KEV;
    outside it G is held at its value at the nearest end, not extrapolated)."""
    e = np.clip(np.asarray(energy_keV, dtype=float), *FIT_RANGE_KEV)
    x = np.log10(e / G_REF_KEV)
    return np.maximum(np.polynomial.polynomial.polyval(x, list(coefficients)), 0.0)


def fit_g(
    responses: np.ndarray,
    channel_energies_keV: np.ndarray,
    h10_psv_cm2: np.ndarray,
    order: int,
) -> np.ndarray:
    """Least-squares a_k so that Σ_ch R_j(ch) G(E_ch) = h_j, each row relative to h_j.

    `responses` is (n_energies, n_channels): counts per channel per unit fluence (cm²), the
    LLD already applied. Relative rows: the table spans three decades and every energy should
    count as much as any other."""
    x = np.log10(np.clip(channel_energies_keV, *FIT_RANGE_KEV) / G_REF_KEV)
    basis = np.stack([x**k for k in range(order)], axis=1)  # (n_channels, order)
    design = (responses @ basis) / h10_psv_cm2[:, None]
    coefficients, *_ = np.linalg.lstsq(design, np.ones(len(h10_psv_cm2)), rcond=None)
    return coefficients


class DoseFunction:
    """G(E) over the channels of one calibration: counts per channel → H*(10) rate."""

    def __init__(
        self, energy_cal_keV: Sequence[float], n_channels: int = 4096, *, coefficients=None
    ) -> None:
        self.coefficients = tuple(G_COEFFICIENTS if coefficients is None else coefficients)
        if not self.coefficients:
            raise ValueError("no G(E) coefficients: run tools/fit_gr1_dose.py")
        energies = np.polynomial.polynomial.polyval(np.arange(n_channels), list(energy_cal_keV))
        self.g_per_channel_psv = g_function(energies, self.coefficients)
        self._g2 = self.g_per_channel_psv**2

    def rate_usv_h(self, counts: np.ndarray, live_time_s: float) -> tuple[float, float]:
        """(H*(10) rate, its 1σ counting uncertainty) in µSv/h; (0, 0) without live time.

        The uncertainty is Poisson only: √(Σ n_i G_i²) / t_live. The method's own uncertainty
        (the fit, the response model, the angle of incidence) is in docs/dose.md."""
        if live_time_s <= 0.0:
            return 0.0, 0.0
        scale = PSV_PER_S_TO_USV_PER_H / live_time_s
        dose = float(counts @ self.g_per_channel_psv) * scale
        unc = float(np.sqrt(counts @ self._g2)) * scale
        return dose, unc
