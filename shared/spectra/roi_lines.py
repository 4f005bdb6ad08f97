"""Which lines of a nuclide get a photopeak ROI, and the ROI's name. Pure.

Why here: the CZT sensor (which ROIs a drone reports once a nuclide is identified anywhere in
the fleet) and the fast simulator (which photopeak channels it counts) must agree on the lines
and on the names the ground station and the brain look the channels up by.

Main lines: at or above 100 keV (below, the CZT's LLD, X-ray escape and backscatter make a
poor net peak) and at least 10 % of the nuclide's strongest line. Name: the nuclide in lower
case and the energy rounded to a keV, `cs137_662`, `co60_1173`, as the default ROIs are named.
"""

from __future__ import annotations

from shared.spectra.library import load_library

MAIN_LINE_MIN_KEV = 100.0
MAIN_LINE_MIN_RELATIVE = 0.10


def main_lines(nuclide: str) -> list[tuple[float, float]]:
    """The lines a nuclide's photopeak channel counts: (keV, photons per decay).

    Raises KeyError for a name the line library does not have.
    """
    lines = load_library().lines_of(nuclide)
    top = max(i for _, i in lines)
    return [
        (e, i) for e, i in lines if e >= MAIN_LINE_MIN_KEV and i >= MAIN_LINE_MIN_RELATIVE * top
    ]


def roi_name(nuclide: str, energy_keV: float) -> str:
    """`cs137_662`: the ROI name of a nuclide's line."""
    return f"{nuclide.lower()}_{round(energy_keV)}"


def roi_lines(nuclide: str) -> list[tuple[str, float]]:
    """(ROI name, energy keV) of each main line of `nuclide`."""
    return [(roi_name(nuclide, e), e) for e, _ in main_lines(nuclide)]
