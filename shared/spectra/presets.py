"""Detector presets: resolution, a relative photopeak-efficiency curve, escape lines.

The numbers are typical values for each class of detector (data sheets and the usual
textbook figures, e.g. Knoll, *Radiation Detection and Measurement*, 4th ed., ch. 10–13);
they are starting points, not a calibration. The efficiency curve only has to rank lines of
one nuclide against each other, so a smooth two-parameter shape is enough:
``eff(E) = (E/E_ref)^-p / (1 + (E_lo/E)^4)`` rises above the entrance-window/LLD knee
``E_lo`` and falls as ``E^-p`` (steeper for small, low-Z crystals like a 1 cm³ CZT).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from shared.spectra.model import ResolutionModel

__all__ = ["PRESETS", "DetectorPreset", "get_preset", "preset_for_kind"]


@dataclass(frozen=True)
class DetectorPreset:
    """What the analysis assumes about a class of detector."""

    name: str
    resolution: ResolutionModel
    eff_power: float
    eff_knee_keV: float
    escape_keV: tuple[float, ...]
    description: str

    def efficiency(self, energy_keV: np.ndarray | float) -> np.ndarray:
        """Relative full-energy-peak efficiency (1 at 100 keV for a knee well below it)."""
        e = np.maximum(np.asarray(energy_keV, dtype=float), 1.0)
        return (e / 100.0) ** (-self.eff_power) / (1.0 + (self.eff_knee_keV / e) ** 4)


def _model_through(e1: float, f1: float, e2: float, f2: float) -> ResolutionModel:
    return ResolutionModel.from_points((e1, e2), (f1, f2))


PRESETS: dict[str, DetectorPreset] = {
    # Kromek GR1: 1 cm³ CZT, < 2.5 % (typ. 1.8–2 %) at 662 keV; ~3 keV at 60 keV.
    "czt": DetectorPreset(
        "czt",
        _model_through(59.5, 3.2, 661.7, 0.019 * 661.7),
        1.6,
        25.0,
        (23.2, 27.5),
        "CZT (GR1-class, 1 cm³), 1.9 % FWHM at 662 keV",
    ),
    # CLYC (Cs2LiYCl6:Ce): 5 % at 662 keV, 3.3 % at 1332 keV (docs/design.md §3).
    "clyc": DetectorPreset(
        "clyc",
        _model_through(661.7, 0.05 * 661.7, 1332.5, 0.033 * 1332.5),
        1.1,
        30.0,
        (30.9, 34.7),
        "CLYC, 5 % at 662 keV, 3.3 % at 1332 keV",
    ),
    "nai": DetectorPreset(
        "nai",
        _model_through(122.1, 0.12 * 122.1, 661.7, 0.07 * 661.7),
        1.0,
        30.0,
        (28.6,),
        "NaI(Tl) 2x2 inch, 7 % at 662 keV",
    ),
    "csi": DetectorPreset(
        "csi",
        _model_through(122.1, 0.13 * 122.1, 661.7, 0.075 * 661.7),
        1.1,
        30.0,
        (28.6, 30.9),
        "CsI(Tl) (e.g. Kromek D3S), 7.5 % at 662 keV",
    ),
    "labr3": DetectorPreset(
        "labr3",
        _model_through(122.1, 0.065 * 122.1, 661.7, 0.028 * 661.7),
        1.0,
        30.0,
        (33.4,),
        "LaBr3(Ce), 2.8 % at 662 keV",
    ),
    "hpge": DetectorPreset(
        "hpge",
        ResolutionModel(0.80, 0.0019, 0.0),
        0.9,
        40.0,
        (9.9,),
        "coaxial HPGe, ~1.0 keV at 122 keV, ~1.8 keV at 1332 keV",
    ),
}

_KIND_HINTS = (
    ("hpge", "hpge"),
    ("germanium", "hpge"),
    ("czt", "czt"),
    ("cdznte", "czt"),
    ("clyc", "clyc"),
    ("labr", "labr3"),
    ("csi", "csi"),
    ("nai", "nai"),
)


def get_preset(name: str) -> DetectorPreset:
    """Preset by name; a clear error listing the valid names otherwise."""
    try:
        return PRESETS[name.lower()]
    except KeyError:
        raise ValueError(f"unknown detector preset {name!r}; known: {sorted(PRESETS)}") from None


def preset_for_kind(kind: str | None) -> DetectorPreset | None:
    """Best preset for a free-text detector kind from a file ("HPGe 50%", "CsI"), if any."""
    if not kind:
        return None
    low = kind.lower()
    for needle, name in _KIND_HINTS:
        if needle in low:
            return PRESETS[name]
    return None
