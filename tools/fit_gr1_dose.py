"""Fit the GR1's G(E) spectrum-to-dose function on ICRP 74 H*(10) coefficients.

    python tools/fit_gr1_dose.py [--order K]

The detector response is the physical GR1 model (`services.sim.gamma_response.gr1_czt`: a
1 cm² face of 1 cm CZT in a parallel beam) with the default LLD applied; the targets are the
ICRP 74 H*(10)/Φ values from 30 keV to 3 MeV. Prints JSON: the coefficients to paste into
`services/sensor_czt/dose.py` (`G_COEFFICIENTS`) and, per energy, the dose the fitted G gives
relative to the table.
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from services.sensor_czt.dose import (
    FIT_RANGE_KEV,
    G_ORDER,
    ICRP74_H10_PER_FLUENCE,
    fit_g,
    g_function,
)
from services.sim.gamma_response import GammaLine, expected_spectrum, gr1_czt
from shared.devices.gr1.protocol import DEFAULT_LLD_CHANNEL


def responses(energies_keV: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(counts per channel per photon/cm², channel energies) of the GR1 model, LLD applied."""
    detector = gr1_czt()
    rows = np.stack(
        [expected_spectrum(detector, [GammaLine(float(e), 1.0)]).total_cps for e in energies_keV]
    )
    rows[:, :DEFAULT_LLD_CHANNEL] = 0.0
    return rows, detector.energy_keV(np.arange(detector.n_channels))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--order", type=int, default=G_ORDER, help="number of polynomial terms")
    args = parser.parse_args()
    table = np.asarray(ICRP74_H10_PER_FLUENCE)
    lo, hi = FIT_RANGE_KEV
    keep = (table[:, 0] >= lo) & (table[:, 0] <= hi)
    energies, h10 = table[keep, 0], table[keep, 1]
    rows, channel_energies = responses(energies)
    coefficients = fit_g(rows, channel_energies, h10, args.order)
    ratio = rows @ g_function(channel_energies, coefficients) / h10
    print(
        json.dumps(
            {
                "order": args.order,
                "coefficients": [float(c) for c in coefficients],
                "ratio_to_icrp74": {
                    f"{e:g}": round(float(r), 4) for e, r in zip(energies, ratio, strict=True)
                },
                "max_abs_deviation": round(float(np.max(np.abs(ratio - 1.0))), 4),
            },
            indent=1,
        )
    )


if __name__ == "__main__":
    main()
