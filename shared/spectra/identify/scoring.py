"""Matching lines to peaks, and scoring a nuclide hypothesis on the matched peaks.

For a hypothesis, the activity scale a (net counts per unit response) is a weighted least
squares over its available matched peaks; its confidence in [0, 1] is

    explained² × evidence × kind factor,

with explained = matched response (full credit when a peak's area is within
``AREA_AGREEMENT`` of a·r, ``XRAY_AREA_AGREEMENT`` for peaks made only of x-rays) over
matched + missed response (``missed``), evidence = 1 − exp(−S²/36) for the significance S
of the part of the peaks the hypothesis accounts for, and the kind factor down-weighting
nuclides seen only through 511 keV or x-rays.

Only the nuclides with a matched line take part, in plain floats over their few (nuclide,
peak) cells: a nuclide without a matched line scores exactly 0 (no response, so a = 0, no
credit and no missed-line penalty), and numpy's per-call cost on (nuclides × peaks) tables
that are mostly zeros would dominate.
"""

from __future__ import annotations

import math
from itertools import pairwise
from typing import NamedTuple

import numpy as np

from shared.spectra.identify.rules import (
    ANNIHILATION_ONLY_FACTOR,
    ANNIHILATION_SIGMA,
    AREA_AGREEMENT,
    CENTROID_UNC_FACTOR,
    EVIDENCE_SIGMA2,
    MIN_RATIO,
    SHIELD_PROOF_SIGMA,
    SHIELDED_KEV,
    SHIELDED_MISS_WEIGHT,
    TINY,
    XRAY_AREA_AGREEMENT,
    XRAY_ONLY_FACTOR,
)
from shared.spectra.identify.table import LineTable, UsableLines

__all__ = ["CellTerms", "Matches", "cell_terms", "confidence", "match_lines"]

_SHIELDABLE = 6  # index of a cell's "a shield may have taken its lines" flag

ANNIHILATION_KEV = 511.0
"""A peak here is annihilation radiation (β+ emitters, pair production)."""


class Matches(NamedTuple):
    """The lines matched to peaks (peaks in ascending energy).

    ``cells`` per nuclide with a matched line (ascending): per peak it has a matched line
    on, [peak, r, r × closeness, gamma r, gamma lines, x-ray lines, shieldable], summed
    over its lines there in line order, shieldable 1.0 where a shield may have taken the
    lines (see ``SHIELD_PROOF_SIGMA``); ``matched_on`` per such nuclide its (line, peak)
    pairs in line order; ``lowest_seen_keV`` per such nuclide the energy below which a
    shield may have taken its lines. Per line of the table: ``matched``, its
    ``nearest_peak`` and the ``distance_keV`` to it.
    """

    cells: dict[int, list[list[float]]]
    matched_on: dict[int, list[tuple[int, int]]]
    lowest_seen_keV: dict[int, float]
    matched: np.ndarray
    nearest_peak: np.ndarray
    distance_keV: np.ndarray


class CellTerms(NamedTuple):
    """One nuclide's scoring terms over its cells (see ``cell_terms``)."""

    activity: float  # a, least squares over the available peaks
    credit: float  # Σ r × agreement credit
    response: float  # Σ r over the available cells
    s2: float  # evidence: Σ (the part of each peak accounted for / σ)²
    n_gamma: float  # gamma lines on available peaks
    n_xray: float  # x-ray lines on available peaks
    weight: float  # ranking weight (0.0 unless asked for)
    accounted: list[int]  # peaks within the agreement window (empty unless asked for)


def match_lines(
    table: LineTable,
    usable: UsableLines,
    e_l: list[float],
    unc_l: list[float],
    significance: list[float],
) -> Matches | None:
    """Each line of the table against its nearest peak (energies ``e_l`` ascending,
    centroid uncertainties ``unc_l``, ``significance``); None when no line matches."""
    # The nearest peak to each line: one search among the midpoints between neighbouring
    # peaks (at a tie the lower one), not a comparison of both neighbours per line.
    two_unc_l = [CENTROID_UNC_FACTOR * u for u in unc_l]
    pe, two_unc = np.array((e_l, two_unc_l))
    mids = np.array([0.5 * (b + a) for a, b in pairwise(e_l)])
    nearest = mids.searchsorted(table.energy)
    dist = np.abs(pe[nearest] - table.energy)
    matched = dist <= usable.window_keV + two_unc[nearest]  # -inf out of range
    # A peak at 511 keV is annihilation radiation: a gamma line may use it only when the
    # centroid sits closer to that line than to 511 (Sr-85's 514 keV at CZT resolution).
    w_511 = table.window_511_keV
    if any(
        abs(e - ANNIHILATION_KEV) <= w_511 + CENTROID_UNC_FACTOR * u
        for e, u in zip(e_l, unc_l, strict=True)
    ):
        off_511 = np.abs(pe - ANNIHILATION_KEV)
        ann_peak = off_511 <= w_511 + two_unc
        closer = dist < off_511[nearest]
        matched &= ~(ann_peak[nearest] & table.not_annihilation & ~closer)
    hit = matched.nonzero()[0]
    if not hit.size:
        return None
    info = table.info
    cells: dict[int, list[list[float]]] = {}
    matched_on: dict[int, list[tuple[int, int]]] = {}
    n_at = -1  # the nuclide of the lines at hand (the matched lines come by nuclide)
    for li, p, d in zip(hit.tolist(), nearest[hit].tolist(), dist[hit].tolist(), strict=True):
        n, r, window, is_x, is_g = info[li]
        # How well the centroid sits on the line: a Gaussian factor with the match window
        # as 1σ, so of two candidate lines the nearer one earns more credit. Not for x-ray
        # groups: their tabulated energy is a mean over an unresolved Kα1/Kα2 pair.
        if is_x:
            close = 1.0
        else:
            q = d / (window + two_unc_l[p])
            close = math.exp(-0.5 * (q * q))
        if n != n_at:
            n_at, cell_at = n, {}
            cells_n = cells[n] = []
            lines_n = matched_on[n] = []
        lines_n.append((li, p))
        cell = cell_at.get(p)
        if cell is None:
            cell = cell_at[p] = [p, r, r * close, 0.0 if is_x else r, float(is_g), float(is_x), 0.0]
            cells_n.append(cell)
        else:
            cell[1] += r
            cell[2] += r * close
            if not is_x:
                cell[3] += r
            cell[4] += is_g
            cell[5] += is_x
    lowest = _mark_shieldable(cells, matched_on, table.energy_l, e_l, significance)
    return Matches(cells, matched_on, lowest, matched, nearest, dist)


def _mark_shieldable(
    cells: dict[int, list[list[float]]],
    matched_on: dict[int, list[tuple[int, int]]],
    energy_l: list[float],
    e_l: list[float],
    significance: list[float],
) -> dict[int, float]:
    """Per nuclide the energy below which a shield may have taken its lines: its lowest
    line on a peak of at least ``SHIELD_PROOF_SIGMA``, else its lowest matched line. Its
    cells on weaker peaks below that energy and ``SHIELDED_KEV`` are flagged shieldable."""
    lowest = {n: min([energy_l[li] for li, _ in pairs]) for n, pairs in matched_on.items()}
    # A nuclide without a matched weak peak below ``SHIELDED_KEV`` has nothing shieldable,
    # and its lowest matched line decides the same as its lowest sure one for the lines
    # below ``SHIELDED_KEV`` (both are above it or the same line).
    weak_low = {
        p
        for p, (e, sig) in enumerate(zip(e_l, significance, strict=True))
        if e < SHIELDED_KEV and sig < SHIELD_PROOF_SIGMA
    }
    if not weak_low:
        return lowest
    for n, pairs in matched_on.items():
        if not weak_low.intersection([p for _, p in pairs]):
            continue
        sure = [energy_l[li] for li, p in pairs if significance[p] >= SHIELD_PROOF_SIGMA]
        if sure:
            lowest[n] = min(sure)
        below = min(lowest[n], SHIELDED_KEV)
        for cell in cells[n]:
            if cell[0] in weak_low and e_l[cell[0]] < below:
                cell[_SHIELDABLE] = 1.0
    return lowest


def cell_terms(
    cells: list[list[float]],
    resid: list[float],
    good: list[bool],
    rw: list[float],
    inv_var: list[float],
    all_good: bool = False,
    part_scale: list[float] | None = None,
) -> CellTerms:
    """One nuclide against the residual peak areas ``resid`` over its ``cells`` (see
    ``Matches``). ``good``: the peaks still available (``all_good`` when all are), ``rw``:
    resid / σ², ``inv_var``: 1 / σ². With ``part_scale`` (per peak 1 / (5σ)) also the
    ranking weight and the peaks the hypothesis accounts for."""
    den = num = den_all = num_all = r_sum = n_g = n_x = 0.0
    live = cells if all_good else [c for c in cells if good[c[0]]]
    # The activity scale from the lines a shield let through (all lines when none is).
    through = False
    for p, r, _, _, _, _, shieldable in live:
        d_p, n_p = r * r * inv_var[p], r * rw[p]
        den_all += d_p
        num_all += n_p
        if not shieldable:
            through = True
            den += d_p
            num += n_p
    if not through:
        den, num = den_all, num_all
    a = num / (den if den > TINY else TINY)
    credit = s2 = near_credit = n_full = 0.0
    accounted: list[int] = []
    for p, r, r_close, r_gamma, g, x, shieldable in live:
        n_g += g
        n_x += x
        pred = a * r
        res_p = resid[p]
        if pred > 0.0:
            ratio = res_p / pred
            agree = min(ratio, 1.0 / max(ratio, MIN_RATIO))
        else:
            agree = 0.0
        wa = (AREA_AGREEMENT if r_gamma else XRAY_AREA_AGREEMENT) * agree
        full = wa if wa < 1.0 else 1.0
        credit += r * full
        # What a shieldable line's peak does not show costs as a shielded missing line.
        r_sum += r * (full + SHIELDED_MISS_WEIGHT * (1.0 - full)) if shieldable else r
        # Evidence counts only the part of each peak the hypothesis accounts for.
        shown = pred if pred < res_p else res_p
        s2 += shown * shown * inv_var[p]
        if part_scale is not None:
            near_credit += r_close * full
            if wa >= 1.0:
                # Accounted for (area within the window of a·r), as far as the share of
                # the peak is significant (5σ counts fully).
                part = shown * part_scale[p]
                n_full += part if part < 1.0 else 1.0
                accounted.append(p)
    if part_scale is None:
        return CellTerms(a, credit, r_sum, s2, n_g, n_x, 0.0, accounted)
    # Peaks the hypothesis really accounts for, each as far as its share is significant
    # (Mo-99's 1.2 % 366 keV line "accounting" for a Pb-214 352 keV peak with 44 of its 169
    # counts ranked Mo-99 above the Tc-99m the spectrum shows), times the share of the
    # credit kept when centroid offsets count: ranks rivals only.
    weight = n_full * (near_credit / max(credit, TINY))
    return CellTerms(a, credit, r_sum, s2, n_g, n_x, weight, accounted)


def confidence(
    credit: float, r_sum: float, m_sum: float, s2: float, n_g: float, n_x: float
) -> float:
    """explained² × evidence × kind factor from ``cell_terms`` and the missed response."""
    explained = credit / max(r_sum + m_sum, TINY)
    conf = explained * explained * (1.0 - math.exp(-s2 / EVIDENCE_SIGMA2))
    if n_g == 0.0 and credit > 0.0:
        if n_x > 0.0:
            return conf * XRAY_ONLY_FACTOR
        lo, hi = ANNIHILATION_ONLY_FACTOR
        s_lo, s_hi = ANNIHILATION_SIGMA
        rise = min(max((math.sqrt(s2) - s_lo) / (s_hi - s_lo), 0.0), 1.0)
        return conf * (lo + (hi - lo) * rise)
    return conf
