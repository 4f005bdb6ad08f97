"""Photon interaction data of dry air: attenuation, energy absorption, and dose conversion.

Why one table here: the fast simulator's field, the estimator's channels and the dose rate all
need air at a line's energy; taking them from one place keeps the model that is fitted the
model that is simulated, and the provenance in one docstring.

* μ/ρ and μ_en/ρ of dry air (near sea level), cm²/g: NIST X-ray mass attenuation coefficients
  (Hubbell & Seltzer, NIST Standard Reference Database 126, table 4, "Air, dry").
* Air density 1.205e-3 g/cm³ (20 °C, 101.325 kPa).
* H*(10)/K_air, Sv/Gy: ambient dose equivalent per air kerma for photons, ICRP Publication 74
  (1996), table A.21.

Log-log interpolation between the tabulated energies, as the tables' authors recommend.
"""

from __future__ import annotations

import numpy as np

AIR_DENSITY_G_CM3 = 1.205e-3

_E_MEV = np.array(
    [0.01, 0.015, 0.02, 0.03, 0.04, 0.05, 0.06, 0.08, 0.10, 0.15, 0.20, 0.30, 0.40, 0.50,
     0.60, 0.80, 1.00, 1.25, 1.50, 2.00, 3.00, 4.00, 5.00, 6.00, 8.00, 10.0]
)  # fmt: skip
_MU_RHO = np.array(
    [5.120, 1.614, 0.7779, 0.3538, 0.2485, 0.2080, 0.1875, 0.1662, 0.1541, 0.1356, 0.1233,
     0.1067, 0.09549, 0.08712, 0.08055, 0.07074, 0.06358, 0.05687, 0.05175, 0.04447, 0.03581,
     0.03079, 0.02751, 0.02522, 0.02229, 0.02045]
)  # fmt: skip
_MU_EN_RHO = np.array(
    [4.742, 1.334, 0.5389, 0.1537, 0.06833, 0.04098, 0.03041, 0.02407, 0.02325, 0.02496,
     0.02672, 0.02872, 0.02949, 0.02966, 0.02953, 0.02882, 0.02789, 0.02666, 0.02547, 0.02345,
     0.02057, 0.01870, 0.01740, 0.01647, 0.01525, 0.01450]
)  # fmt: skip
_H10_E_MEV = np.array(
    [0.01, 0.015, 0.02, 0.03, 0.04, 0.05, 0.06, 0.08, 0.10, 0.15, 0.20, 0.30, 0.40, 0.50,
     0.60, 0.80, 1.0, 1.5, 2.0, 3.0, 4.0, 5.0, 6.0, 8.0, 10.0]
)  # fmt: skip
_H10_PER_KERMA = np.array(
    [0.008, 0.26, 0.61, 1.10, 1.47, 1.67, 1.74, 1.72, 1.65, 1.49, 1.40, 1.31, 1.26, 1.23,
     1.21, 1.19, 1.17, 1.15, 1.14, 1.13, 1.12, 1.11, 1.11, 1.11, 1.10]
)  # fmt: skip


def _loglog(energy_keV: float, e_mev: np.ndarray, values: np.ndarray) -> float:
    e = float(energy_keV) / 1000.0
    if not e_mev[0] <= e <= e_mev[-1]:
        raise ValueError(
            f"{energy_keV} keV is outside the air table ({e_mev[0] * 1e3:g}–"
            f"{e_mev[-1] * 1e3:g} keV)"
        )
    return float(np.exp(np.interp(np.log(e), np.log(e_mev), np.log(values))))


def mu_per_m(energy_keV: float) -> float:
    """Linear attenuation coefficient of air (1/m) at a photon energy: 0.0093 at 662 keV."""
    return _loglog(energy_keV, _E_MEV, _MU_RHO) * AIR_DENSITY_G_CM3 * 100.0


def mu_en_rho_cm2_g(energy_keV: float) -> float:
    """Mass energy-absorption coefficient of air, cm²/g."""
    return _loglog(energy_keV, _E_MEV, _MU_EN_RHO)


def h10_per_kerma_sv_gy(energy_keV: float) -> float:
    """Ambient dose equivalent H*(10) per air kerma (Sv/Gy), ICRP 74."""
    return _loglog(energy_keV, _H10_E_MEV, _H10_PER_KERMA)


def mu_per_m_of_lines(lines: list[tuple[float, float]]) -> float:
    """One attenuation for a nuclide: μ at the intensity-weighted mean of its lines' energies.

    Why: a channel holds one exponential; for Co-60 (1173, 1332 keV) the two μ differ by 4 %,
    below what a survey resolves.
    """
    total = sum(i for _, i in lines)
    if total <= 0:
        raise ValueError("a nuclide needs at least one line with positive intensity")
    return mu_per_m(sum(e * i for e, i in lines) / total)
