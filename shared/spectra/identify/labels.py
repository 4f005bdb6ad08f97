"""Peak labels: escape, Compton-edge, backscatter, sum and environmental peaks.

Escape peaks, Compton-edge lobes and backscatter bumps are artefacts of a strong line, not
lines of their own, so they are labelled and withheld from matching; sum peaks and
environmental lines are only labelled (a weak real line can sit there too).

Per peak in plain floats (bisect on the sorted peak energies): a spectrum has a few tens of
peaks at most, and numpy's per-call cost would dominate.
"""

from __future__ import annotations

from bisect import bisect_left
from collections.abc import Callable
from typing import NamedTuple

from shared.spectra.identify.rules import (
    CENTROID_UNC_FACTOR,
    MATCH_HALF_FWHM,
    MATCH_MAX_FWHM,
    STRONG_SIGMA,
)
from shared.spectra.model import ResolutionModel, backscatter_keV, compton_edge_keV

ESCAPE_PARENT_RATIO = 3.0
"""An escape peak's parent is at least three times its area."""
ESCAPE_MAX_SHARE = 1.0 / 3.0
"""At most a third of a line escapes, whatever its energy (see ``escape_fraction``)."""
ESCAPE_SHARE_AT_60_KEV = 0.33
"""The bound on the escape share at 60 keV, falling as (60 keV / E)² above."""
ESCAPE_REFERENCE_KEV = 60.0

COMPTON_LOBE_BELOW_FWHM = 1.3
"""The search answers the resolution-smeared step at a Compton edge E_c with a lobe 1–1.3
FWHM below it; a peak in [E_c − 1.3 FWHM, E_c + 0.25 FWHM] can be that lobe."""
COMPTON_LOBE_ABOVE_FWHM = 0.25
COMPTON_LOBE_MAX_SHARE = 0.25
"""The lobe holds about the continuum per keV at the edge times σ, a few per cent of the
parent's area: only a peak below a quarter of a strong parent's area is taken for it."""

BACKSCATTER_HALF_FWHM = 0.5
"""A backscatter bump lies within half a FWHM and 2 % of E/(1 + 2E/mₑc²) (a FWHM took
Pb-212 239 keV for K-40's backscatter at 217 keV)."""
BACKSCATTER_REL = 0.02
BACKSCATTER_MAX_SHARE = 0.4
"""Backscatter bumps hold a few to 15 % of the parent's area: only a peak below 0.4 of its
parents' area together is taken for one."""
BACKSCATTER_MAX_KEV = 320.0
"""No backscatter peak lies above mₑc²/2 (the limit of E/(1 + 2E/mₑc²)) plus a FWHM."""

SUM_MAX_SHARE = 0.05
"""A sum peak of two strong peaks holds under 5 % of the weaker one."""

Fwhm = Callable[[float], float]  # FWHM (keV) at one energy (keV)


class PeakLabels(NamedTuple):
    """Per peak (in ascending energy) its label or None, and whether it may be matched."""

    labels: list[str | None]
    available: list[bool]


def escape_fraction(e: float) -> float:
    """Largest escape-peak area, relative to its parent, that a line at ``e`` keV makes.

    The K x-ray escapes only from photoabsorptions near the surface, so the share falls
    steeply with energy: ~15–20 % at 60 keV, a few per cent at 120 keV and ~1 % at 200 keV in
    CdTe, CsI and NaI; this bound is about twice that, at most a third. A flat third took
    U-235's 143.8 keV line (a quarter of 185.7 keV) for the Cs escape peak of 185.7 keV.
    """
    return min(ESCAPE_MAX_SHARE, ESCAPE_SHARE_AT_60_KEV * (ESCAPE_REFERENCE_KEV / e) ** 2)


def match_window_keV(fwhm: float, e: float, rel: float) -> float:
    """Half a FWHM plus the calibration error ``rel`` × ``e``, at most 1.5 FWHM (keV)."""
    return min(MATCH_HALF_FWHM * fwhm + rel * e, MATCH_MAX_FWHM * fwhm)


def nearest_one(sorted_e: list[float], e: float) -> tuple[int, float]:
    """The nearest element of a sorted (non-empty) list to one energy: index and distance."""
    if len(sorted_e) == 1:
        return 0, abs(sorted_e[0] - e)
    i = min(max(bisect_left(sorted_e, e), 1), len(sorted_e) - 1)
    d_left, d_right = abs(e - sorted_e[i - 1]), abs(sorted_e[i] - e)
    return (i - 1, d_left) if d_left <= d_right else (i, d_right)


def label_peaks(
    e_l: list[float],
    a_l: list[float],
    psig_l: list[float],
    unc_l: list[float],
    resolution: ResolutionModel,
    escape_keV: tuple[float, ...],
    background_keV: list[float],
    background_label: tuple[str | None, ...],
    rel: float,
) -> PeakLabels:
    """Labels of the peaks (energies ``e_l`` ascending, areas ``a_l``, significances
    ``psig_l``, centroid uncertainties ``unc_l``): escape peaks of the crystal's x-ray
    energies ``escape_keV``, Compton-edge lobes and backscatter bumps (withheld), sum peaks
    and the environmental lines ``background_keV`` (ascending; label None: not for this
    detector). ``rel`` is the calibration's relative energy error."""
    n_pk = len(e_l)
    labels: list[str | None] = [None] * n_pk
    avail = [True] * n_pk
    fwhm = resolution.fwhm_at_keV
    _label_escapes(e_l, a_l, fwhm, escape_keV, rel, labels, avail)
    strong = [i for i, s in enumerate(psig_l) if s >= STRONG_SIGMA]
    _label_compton_edges(e_l, a_l, fwhm, strong, labels, avail)
    _label_backscatter(e_l, a_l, fwhm, labels, avail)
    _label_sums(e_l, a_l, fwhm, strong, rel, labels, avail)
    if background_keV:
        for i, unc in enumerate(unc_l):
            if labels[i] is not None:
                continue
            j, dist = nearest_one(background_keV, e_l[i])
            label = background_label[j]
            if label is None:
                continue
            e = e_l[i]
            if dist <= match_window_keV(fwhm(e), e, rel) + CENTROID_UNC_FACTOR * unc:
                labels[i] = label
    return PeakLabels(labels, avail)


def _label_escapes(
    e_l: list[float],
    a_l: list[float],
    fwhm: Fwhm,
    escapes: tuple[float, ...],
    rel: float,
    labels: list[str | None],
    avail: list[bool],
) -> None:
    """Escape peaks: a much larger peak one x-ray energy above, by at most the share of
    x-rays that escape at its energy (``escape_fraction``)."""
    n_pk = len(e_l)
    a_max = max(a_l)
    last = n_pk - 1
    # With escape energies > 0, when even the highest target sits nearer this peak than the
    # next one up (which lies higher), every target's nearest peak is this one: no parent.
    d_top = max(escapes) if escapes and min(escapes) > 0.0 else None
    for i in range(n_pk):
        if a_max < ESCAPE_PARENT_RATIO * a_l[i]:
            continue  # no peak is large enough to have this one as its escape peak
        if d_top is not None and i < last and e_l[i + 1] > e_l[i]:
            target = e_l[i] + d_top
            if abs(target - e_l[i]) <= abs(e_l[i + 1] - target):
                continue
        for d in escapes:
            target = e_l[i] + d
            j, dist = nearest_one(e_l, target)
            if j == i or a_l[i] > escape_fraction(e_l[j]) * a_l[j]:
                continue
            if dist <= match_window_keV(fwhm(target), target, rel):
                labels[i] = f"escape ({d:g} keV below {e_l[j]:.1f})"
                avail[i] = False


def _label_compton_edges(
    e_l: list[float],
    a_l: list[float],
    fwhm: Fwhm,
    strong: list[int],
    labels: list[str | None],
    avail: list[bool],
) -> None:
    """Compton edges: the continuum of a strong line ends in a step at E_c, smeared by the
    resolution; the search's second difference answers a step with a lobe just below it
    (≈ 1 FWHM under E_c at scintillator resolution: K-40's 1243 keV edge as a 6–8σ "peak"
    at 1155–1165 keV in CsI, which then passed for Co-60 1173 or Zn-65 1115). A real line
    there is stronger than ``COMPTON_LOBE_MAX_SHARE`` of the parent or shows its other
    lines."""
    n_pk = len(e_l)
    for j in strong:
        e_c = compton_edge_keV(e_l[j])
        f_c = fwhm(e_c)
        lo, hi = e_c - COMPTON_LOBE_BELOW_FWHM * f_c, e_c + COMPTON_LOBE_ABOVE_FWHM * f_c
        for i in range(bisect_left(e_l, lo), n_pk):
            if e_l[i] > hi:
                break
            if avail[i] and a_l[i] <= COMPTON_LOBE_MAX_SHARE * a_l[j]:
                labels[i] = f"Compton edge ({e_c:.0f} keV of {e_l[j]:.1f})?"
                avail[i] = False


def _label_backscatter(
    e_l: list[float], a_l: list[float], fwhm: Fwhm, labels: list[str | None], avail: list[bool]
) -> None:
    """Backscatter: photons of a strong line scattered back into the crystal by what is
    behind it (ground, housing, shielding) make a broad bump near E/(1 + 2E/mₑc²), which
    the search finds as a peak (Pb-214 352 keV's at ~148 keV passed for Tc-99m 140 in CsI;
    the bumps of U-chain 242, 295 and 352 keV pile up at 124–148 keV)."""
    e_back: list[float] | None = None  # per peak its backscatter energy, when first needed
    for i, e_i in enumerate(e_l):
        if e_i > BACKSCATTER_MAX_KEV:
            break  # ascending: no later peak is a backscatter peak either
        if not avail[i]:
            continue
        if e_back is None:
            e_back = [backscatter_keV(e) for e in e_l]
        f_i = fwhm(e_i)
        parents = [
            j
            for j, e_b in enumerate(e_back)
            if j != i and abs(e_i - e_b) <= BACKSCATTER_HALF_FWHM * f_i + BACKSCATTER_REL * e_b
        ]
        if parents and a_l[i] <= BACKSCATTER_MAX_SHARE * sum(a_l[j] for j in parents):
            top = max(parents, key=a_l.__getitem__)
            labels[i] = f"backscatter ({e_back[top]:.0f} keV of {e_l[top]:.1f})?"
            avail[i] = False


def _label_sums(
    e_l: list[float],
    a_l: list[float],
    fwhm: Fwhm,
    strong: list[int],
    rel: float,
    labels: list[str | None],
    avail: list[bool],
) -> None:
    """Sum peaks of two strong peaks (random or cascade coincidence): labelled only, since
    a weak real line (e.g. Bi-214 609 keV under Ba-133's 303 + 303) can sit there too."""
    e_top = e_l[-1]
    for ka, i_a in enumerate(strong):
        for i_b in strong[ka:]:
            es = e_l[i_a] + e_l[i_b]
            f = fwhm(es)
            if es - MATCH_MAX_FWHM * f > e_top:
                continue  # beyond the reach of the last peak (the nearest one)
            j, dist = nearest_one(e_l, es)
            if j in (i_a, i_b) or a_l[j] >= SUM_MAX_SHARE * min(a_l[i_a], a_l[i_b]) or not avail[j]:
                continue
            if dist <= match_window_keV(f, es, rel):
                labels[j] = f"sum ({e_l[i_a]:.1f} + {e_l[i_b]:.1f})?"
