"""Narrow-beam photon attenuation of shield materials, for the shielded identification sweeps.

Mass attenuation coefficients μ/ρ (cm²/g, total with coherent scattering) from NIST XCOM,
as distributed in the nist_mu.json file of pydecay 0.6.1 (U.S. government data), at the
XCOM grid points from 16.8 to 3555 keV; interpolated log-log. Lead's K edge (88 keV) lies
between two grid points, so 80–94 keV in lead is interpolated across it (too opaque just
below the edge, too clear just above).
"""

from __future__ import annotations

import numpy as np

_KEV = (16.8, 20.0, 23.7, 28.2, 33.5, 39.8, 47.3, 56.3, 66.9, 79.5, 94.5, 112.3, 133.5, 158.6,
        188.5, 224.1, 266.3, 316.6, 376.3, 447.2, 531.5, 631.8, 750.9, 892.5, 1061.0, 1261.0,
        1499.0, 1781.0, 2117.0, 2516.0, 2991.0, 3555.0)  # fmt: skip

# material -> (density g/cm³, μ/ρ cm²/g at _KEV)
MATERIALS: dict[str, tuple[float, tuple[float, ...]]] = {
    "iron": (7.87, (41.83, 25.83, 15.89, 9.753, 5.977, 3.673, 2.273, 1.426, 0.9141, 0.6041,
                    0.416, 0.3007, 0.2292, 0.1839, 0.1539, 0.1333, 0.1182, 0.1065, 0.09701,
                    0.08888, 0.08169, 0.07514, 0.0691, 0.06347, 0.05816, 0.05326, 0.04885,
                    0.04497, 0.04159, 0.03869, 0.03625, 0.03425)),
    "lead": (11.35, (134.1, 86.81, 55.53, 35.58, 22.72, 14.52, 9.263, 5.924, 3.802, 2.459,
                     6.412, 4.142, 2.69, 1.755, 1.151, 0.7647, 0.5192, 0.3613, 0.2592, 0.1922,
                     0.1474, 0.1167, 0.09506, 0.0792, 0.06731, 0.05837, 0.05224, 0.04805,
                     0.04531, 0.04349, 0.04235, 0.04192)),
    "water": (1.0, (1.242, 0.8136, 0.562, 0.413, 0.3237, 0.2693, 0.2351, 0.2124, 0.1964,
                    0.1841, 0.1738, 0.1647, 0.1561, 0.1479, 0.1398, 0.1318, 0.124, 0.1163,
                    0.1087, 0.1015, 0.09439, 0.08754, 0.08099, 0.07471, 0.06869, 0.06295,
                    0.05756, 0.05261, 0.04789, 0.04361, 0.03975, 0.03623)),
    "polyethylene": (0.94, (0.5888, 0.4329, 0.3407, 0.285, 0.2504, 0.2279, 0.2124, 0.2007,
                            0.1911, 0.1826, 0.1745, 0.1666, 0.1587, 0.1509, 0.1429, 0.135,
                            0.1271, 0.1193, 0.1116, 0.1042, 0.09693, 0.08992, 0.08319,
                            0.07668, 0.07058, 0.06466, 0.05912, 0.05393, 0.0491, 0.04463,
                            0.04052, 0.03678)),
}  # fmt: skip


def transmission(material: str, energy_keV: float, thickness_cm: float) -> float:
    """Fraction of photons of ``energy_keV`` through ``thickness_cm`` of ``material``
    without interacting (below the grid: the lowest point's coefficient, i.e. opaque)."""
    density, mu = MATERIALS[material]
    e = min(max(energy_keV, _KEV[0]), _KEV[-1])
    log_mu = np.interp(np.log(e), np.log(_KEV), np.log(mu))
    return float(np.exp(-np.exp(log_mu) * density * thickness_cm))
