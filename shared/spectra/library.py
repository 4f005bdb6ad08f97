"""The nuclide line table shipped with the package (``data/lines.json``), as arrays.

See ``data/README.md`` for provenance. Loading validates the table so a bad edit fails at
import of the table, not in the middle of an identification.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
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
    # Nuclides without usable photons (pure beta emitters): name -> why no spectrometer
    # names them, so a caller can say so instead of staying silent.
    not_identifiable: dict[str, str] = field(default_factory=dict)
    # Per nuclide: the ambient NORM nuclide whose decay chain holds it and its own chain
    # (Th-228 and its progeny are the Th-232 chain below Ra-228), else -1. Such a nuclide
    # explains a background's peaks with the chain's own lines.
    within_ambient: np.ndarray | None = None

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
    members: list[frozenset[str]] = []  # per nuclide: itself and its chain members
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
        chain = entry.get("chain", [])
        if not isinstance(chain, list) or not all(
            isinstance(c, dict) and isinstance(c.get("nuclide"), str) for c in chain
        ):
            raise ValueError(f"{where}: 'chain' must be a list of {{'nuclide': name, ...}}")
        members.append(frozenset([entry["display"], *(c["nuclide"] for c in chain)]))
        names.append(name)
        display.append(entry["display"])
        category.append(entry["category"])
        source.append(entry["source"])
        for ln in lines:
            # [keV, %, emitter, kind] and, in generated tables, the value's source key
            ok = isinstance(ln, list) and len(ln) in (4, 5) and ln[3] in _KINDS
            ok = ok and all(isinstance(v, int | float) for v in ln[:2]) and 0 < ln[0] < 20000
            ok = ok and all(isinstance(v, str) for v in ln[4:])
            if not ok or not 0 < ln[1] <= 400:
                raise ValueError(
                    f"{where}: bad line {ln!r} (want [keV, %, emitter, g|x|a, source?])"
                )
            nuc.append(idx)
            energy.append(float(ln[0]))
            inten.append(float(ln[1]) / 100.0)
            emitter.append(str(ln[2]))
            kind.append(ln[3])
    not_id = doc.get("not_identifiable", {})
    if not isinstance(not_id, dict) or not all(
        isinstance(v, dict) and isinstance(v.get("reason"), str) for v in not_id.values()
    ):
        raise ValueError("line library: 'not_identifiable' entries need a string 'reason'")
    is_norm = np.array([c in NORM_CATEGORIES for c in category])
    is_ambient = np.array(
        [c in NORM_CATEGORIES and a for c, a in zip(category, ambient, strict=True)]
    )
    within = _within_ambient(members, is_norm, is_ambient)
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
        is_norm=is_norm,
        is_ambient=is_ambient,
        not_identifiable={k: v["reason"] for k, v in not_id.items()},
        within_ambient=within,
    )


def _within_ambient(
    members: list[frozenset[str]], is_norm: np.ndarray, is_ambient: np.ndarray
) -> np.ndarray:
    """Per nuclide the ambient NORM nuclide whose decay chain holds its own (see
    LineLibrary), from the chain members the table lists."""
    out = np.full(len(members), -1, dtype=int)
    ambient = np.flatnonzero(is_ambient).tolist()
    for n, own in enumerate(members):
        if not is_norm[n]:
            out[n] = next((m for m in ambient if own <= members[m]), -1)
    return out


@lru_cache(maxsize=1)
def load_library() -> LineLibrary:
    """The packaged table (cached: it is immutable)."""
    text = resources.files("shared.spectra").joinpath("data/lines.json").read_text("utf-8")
    return parse_library(json.loads(text))
