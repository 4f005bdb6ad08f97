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
        }


@dataclass(frozen=True)
class Identification:
    nuclides: list[NuclideMatch]
    peak_labels: list[str | None]  # per input peak: "escape", "sum", "annihilation", ... or None
