"""Strength → activity (MBq) and dose rate at 1 m (µSv/h), from line data and a detector model.

Why from the lines and the detector: the fit's strength S is counts/s at 1 m *for one detector
and one channel*; converting it needs how many photons of each line reach the detector face
per decay, and which fraction of them the channel counts. Assumptions (docs/localization.md):

* a bare point source, isotropic, no self-shielding; S is the unattenuated coefficient of the
  fit (counts/s at 1 m with the air term taken out);
* the detector is a flat face of `face_area_cm2` facing the source, whose per-photon counting
  probability at energy E is `counting_efficiency(E)` (interaction probability for the gross
  channel, times the peak-to-total ratio for a photopeak channel);
* activity A = S / Σ_l I_l · c(E_l) · area / (4π (100 cm)²), the sum over the lines the
  channel counts, I_l photons per decay (as `shared.spectra.library` gives them);
* dose: H*(10) at 1 m = A Σ_l I_l E_l (μ_en/ρ)_air(E_l) h(E_l) / (4π (100 cm)²) — air
  kerma from the photon energy fluence, times ICRP 74's H*(10)/K_air; primary photons only
  (no build-up, no scatter: air scatter adds a few % at 1 m).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

from shared.localization.air import h10_per_kerma_sv_gy, mu_en_rho_cm2_g

MEV_TO_J = 1.602176634e-13
SPHERE_1M_CM2 = 4.0 * math.pi * 100.0**2


def counts_per_decay_at_1m(
    lines: Sequence[tuple[float, float]],
    counting_efficiency: Callable[[float], float],
    face_area_cm2: float = 1.0,
) -> float:
    """Counts/s at 1 m per Bq: Σ I_l c(E_l) area / 4π(1 m)²; `lines`: (keV, photons/decay)."""
    per_photon = sum(frac * counting_efficiency(e) for e, frac in lines)
    return per_photon * face_area_cm2 / SPHERE_1M_CM2


def activity_mbq(
    strength_cps_at_1m: float,
    lines: Sequence[tuple[float, float]],
    counting_efficiency: Callable[[float], float],
    face_area_cm2: float = 1.0,
) -> float:
    """Activity in MBq that gives `strength_cps_at_1m` in this detector's channel."""
    per_bq = counts_per_decay_at_1m(lines, counting_efficiency, face_area_cm2)
    if per_bq <= 0:
        raise ValueError("the channel counts none of the nuclide's lines")
    return strength_cps_at_1m / per_bq / 1e6


def dose_rate_usv_h_per_mbq_at_1m(lines: Sequence[tuple[float, float]]) -> float:
    """H*(10) rate at 1 m from 1 MBq, µSv/h (primary photons; lines in keV, photons per decay)."""
    sv_per_s = 0.0
    for e_kev, frac in lines:
        fluence = 1e6 * frac / SPHERE_1M_CM2  # photons/cm²/s
        kerma_gy_s = fluence * e_kev / 1000.0 * MEV_TO_J * mu_en_rho_cm2_g(e_kev) * 1000.0
        sv_per_s += kerma_gy_s * h10_per_kerma_sv_gy(e_kev)
    return sv_per_s * 3600.0 * 1e6
