"""The nuclide line table shipped with the package (``data/lines.json``), as arrays.

See ``data/README.md`` for provenance. Loading validates the table so a bad edit fails at
import of the table, not in the middle of an identification.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from functools import lru_cache
from importlib import resources

import numpy as np

__all__ = ["NORM_CATEGORIES", "LineLibrary", "load_library"]

NORM_CATEGORIES = frozenset({"NORM"})
_KINDS = {"g", "x", "a"}


@dataclass(frozen=True)
class LineLibrary:
    """All lines of all nuclides as parallel arrays, plus per-nuclide metadata."""

    names: tuple[str, ...]
    display: tuple[str, ...]
    category: tuple[str, ...]
    source: tuple[str, ...]
    line_nuclide: np.ndarray  # index into names
    line_energy_keV: np.ndarray
    line_intensity: np.ndarray  # per decay (fraction, not percent)
    line_kind: np.ndarray  # "g", "x" or "a"
    line_emitter: tuple[str, ...]
    background_keV: np.ndarray
    background_label: tuple[str, ...]
    is_norm: np.ndarray  # per nuclide
    # Per nuclide: NORM that is part of every environment's background (K-40, the U and Th
    # chains, cosmogenic Be-7), which identification fits jointly and lets explain peaks first.
    # Not Lu-176: intrinsic to Lu-based crystals (LYSO, LSO), absent from the others' spectra
    # (JSON "ambient": false).
    is_ambient: np.ndarray

    def index(self, name: str) -> int:
        try:
            return self.names.index(name)
        except ValueError:
            raise KeyError(f"nuclide {name!r} not in the line library") from None

    def lines_of(self, name: str) -> list[tuple[float, float]]:
        """(energy_keV, intensity per decay) of one nuclide, strongest first."""
        sel = self.line_nuclide == self.index(name)
        order = np.argsort(-self.line_intensity[sel])
        return [
            (float(e), float(i))
            for e, i in zip(
                self.line_energy_keV[sel][order], self.line_intensity[sel][order], strict=True
            )
        ]


def parse_library(doc: dict) -> LineLibrary:
    """Build a LineLibrary from the JSON document, validating every entry."""
    nuclides = doc.get("nuclides")
    if not isinstance(nuclides, dict) or not nuclides:
        raise ValueError("line library: 'nuclides' must be a non-empty object")
    names, display, category, source, ambient = [], [], [], [], []
    nuc, energy, inten, kind, emitter = [], [], [], [], []
    for idx, (name, entry) in enumerate(nuclides.items()):
        where = f"line library: nuclide {name!r}"
        lines = entry.get("lines")
        if not isinstance(lines, list) or not lines:
            raise ValueError(f"{where}: needs a non-empty 'lines' list")
        for missing in ("display", "category", "source"):
            if not isinstance(entry.get(missing), str):
                raise ValueError(f"{where}: needs a string {missing!r}")
        amb = entry.get("ambient", True)
        if not isinstance(amb, bool):
            raise ValueError(f"{where}: 'ambient' must be true or false, got {amb!r}")
        ambient.append(amb)
        names.append(name)
        display.append(entry["display"])
        category.append(entry["category"])
        source.append(entry["source"])
        for ln in lines:
            ok = isinstance(ln, list) and len(ln) == 4 and ln[3] in _KINDS
            ok = ok and all(isinstance(v, int | float) for v in ln[:2]) and 0 < ln[0] < 20000
            if not ok or not 0 < ln[1] <= 400:
                raise ValueError(f"{where}: bad line {ln!r} (want [keV, %, emitter, g|x|a])")
            nuc.append(idx)
            energy.append(float(ln[0]))
            inten.append(float(ln[1]) / 100.0)
            emitter.append(str(ln[2]))
            kind.append(ln[3])
    # Sorted by energy: identification finds the nearest one by bisection.
    bg = sorted(doc.get("background_lines", {}).get("lines", []), key=lambda b: float(b[0]))
    return LineLibrary(
        names=tuple(names),
        display=tuple(display),
        category=tuple(category),
        source=tuple(source),
        line_nuclide=np.array(nuc, dtype=int),
        line_energy_keV=np.array(energy),
        line_intensity=np.array(inten),
        line_kind=np.array(kind),
        line_emitter=tuple(emitter),
        background_keV=np.array([float(b[0]) for b in bg]),
        background_label=tuple(str(b[1]) for b in bg),
        is_norm=np.array([c in NORM_CATEGORIES for c in category]),
        is_ambient=np.array(
            [c in NORM_CATEGORIES and a for c, a in zip(category, ambient, strict=True)]
        ),
    )


@lru_cache(maxsize=1)
def load_library() -> LineLibrary:
    """The packaged table (cached: it is immutable)."""
    text = resources.files("shared.spectra").joinpath("data/lines.json").read_text("utf-8")
    return parse_library(json.loads(text))
