"""What the spectrum cannot tell apart: ties between nuclides and group results.

Two nuclides seen through exactly the same peaks about equally well (Tc-99m and Mo-99 on
140.5 keV alone) are a tie: which one the claims reported is the library's order, not
evidence, so the report names the others beside it. A nuclide seen only through 511 keV
annihilation radiation is any positron emitter (F-18, Ga-68, Cu-64, ...): the report says
so as a group.
"""

from __future__ import annotations

from shared.spectra.identify.rules import TIE_CONFIDENCE

__all__ = ["POSITRON_GROUP", "group_of", "ties"]

POSITRON_GROUP = "positron emitter"


def group_of(is_norm: bool, not_annihilation: list[bool]) -> str | None:
    """The group a reported nuclide stands for: ``POSITRON_GROUP`` when every line it uses
    is annihilation radiation (``not_annihilation`` per line used), else None."""
    if is_norm or any(not_annihilation):
        return None
    return POSITRON_GROUP


def ties(
    accepted: list[int],
    nucs: list[int],
    accounted: dict[int, list[int]],
    conf: list[float],
    is_norm: list[bool],
) -> dict[int, list[int]]:
    """Per reported non-NORM nuclide of ``accepted``, the unreported non-NORM ones of
    ``nucs`` that account for exactly the same peaks (``accounted``) with a first-scoring
    confidence (``conf``) within ``TIE_CONFIDENCE`` of it, in the library's order."""
    out: dict[int, list[int]] = {}
    taken = set(accepted)
    for n in accepted:
        peaks = set(accounted.get(n, ()))
        out[n] = (
            []
            if is_norm[n] or not peaks
            else [
                m
                for m in nucs
                if m not in taken
                and not is_norm[m]
                and set(accounted.get(m, ())) == peaks
                and abs(conf[m] - conf[n]) <= TIE_CONFIDENCE * conf[n]
            ]
        )
    return out
