"""What identification returns: the nuclides found and a label per peak."""

from __future__ import annotations

from dataclasses import dataclass

from shared.spectra.library import NORM_CATEGORIES

__all__ = ["Identification", "NuclideMatch"]


@dataclass(frozen=True)
class NuclideMatch:
    """One identified nuclide."""

    name: str
    display: str
    category: str
    confidence: float
    lines_keV: tuple[float, ...]
    peaks_keV: tuple[float, ...]
    # Other nuclides that account for exactly the same peaks about as well (Mo-99 beside
    # Tc-99m on 140.5 keV alone): the spectrum cannot tell them apart, so the answer is the
    # set, not this name alone.
    ties: tuple[str, ...] = ()
    # A class the evidence points to rather than a nuclide: "positron emitter" when only
    # 511 keV annihilation radiation was seen (F-18, Ga-68, Cu-64, ... look the same).
    group: str | None = None

    @property
    def is_norm(self) -> bool:
        return self.category in NORM_CATEGORIES

    def to_dict(self) -> dict[str, object]:
        return {
            "name": self.name,
            "confidence": round(self.confidence, 2),
            "lines_keV": list(self.lines_keV),
            "category": self.category,
            "norm": self.is_norm,
            "ties": list(self.ties),
            "group": self.group,
        }


@dataclass(frozen=True)
class Identification:
    nuclides: list[NuclideMatch]
    peak_labels: list[str | None]  # per input peak: "escape", "sum", "annihilation", ... or None
