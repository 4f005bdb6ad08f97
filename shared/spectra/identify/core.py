"""``identify``: the steps in order, each in its own module.

1. Label the peaks (``labels``): escape peaks, Compton-edge lobes and backscatter bumps are
   withheld from matching.
2. Match the library's lines (``table``: prepared per detector setup) to the peaks and build
   each nuclide's cells (``scoring.match_lines``).
3. Score every matched nuclide (``scoring``) with its missed lines (``missed``).
4. Fit the NORM chains present jointly and let them claim their area (``norm``).
5. Rank the other hypotheses and let them claim in turn (``claims``).
6. Name what the spectrum cannot tell apart: ties and groups (``ties``).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from shared.spectra.fit import FittedPeak
from shared.spectra.fit import cumulative as fit_cumulative
from shared.spectra.identify.claims import Residual, claim, superset_first
from shared.spectra.identify.labels import label_peaks
from shared.spectra.identify.missed import MissableLines
from shared.spectra.identify.norm import claim_background
from shared.spectra.identify.result import Identification, NuclideMatch
from shared.spectra.identify.rules import (
    CANDIDATE_SHARE,
    CENTROID_UNC_FACTOR,
    HIDE_MIN_SHARE,
    HOLDS_AREA_SIGMA,
    INV_ACCOUNTED_FULL_SIGMA,
    MIN_AREA_UNC,
    RANK_WEIGHT_PER_PEAK,
)
from shared.spectra.identify.scoring import Matches, cell_terms, confidence, match_lines
from shared.spectra.identify.table import LineTable, line_table
from shared.spectra.identify.ties import group_of, ties
from shared.spectra.library import LineLibrary, load_library
from shared.spectra.model import EnergyCalibration, ResolutionModel
from shared.spectra.presets import DetectorPreset

__all__ = ["identify"]


class _Scorer:
    """Rescoring of one nuclide against a residual: its cells, its missed lines, and its
    lines on peaks that the background took.

    A peak the NORM chains claimed no longer counts for or against this one, but the peak
    as fitted still bounds what this nuclide's strong line there can be: where it holds
    less than ``HIDE_MIN_SHARE`` of the a·r the rescoring predicts, the line is missing
    just as an unmatched line without a peak to hide in (its miss weight × r), so the
    background cannot take a nuclide's strong line and leave it standing on its weak ones
    (Np-237's 38.7 % 312 keV line on a 360-count Pb-214 295 keV peak left only its 4.5 %
    340.5 keV line, at twenty times the activity, on a CLYC background). Its weak lines
    there are not: a weak line's share of a blended NORM peak is the least certain part
    of a fit (Eu-154's lines beside Bi-214 and Tl-208 behind steel on CsI). Only the
    background's claims: it is always there, while a peak another source claimed may be
    this nuclide's own (Nb-94 on Eu-154's 873 keV behind steel), and the claim order, not
    this bound, decides between the two.
    """

    def __init__(
        self,
        matches: Matches,
        missed: MissableLines,
        inv_var: list[float],
        fitted: Residual,
        background: Residual,
        table: LineTable,
        strong: list[bool],
    ) -> None:
        """``fitted``: the peaks as fitted (the residual of the first scoring);
        ``background``: the residual after the background's claims; ``strong`` per line
        (``UsableLines.strong``)."""
        self.cells = matches.cells
        self.matched_on = matches.matched_on
        self.missed = missed
        self.inv_var = inv_var
        self.taken = [f and not b for f, b in zip(fitted.good, background.good, strict=True)]
        self.hide_area = [x / HIDE_MIN_SHARE for x in fitted.areas]
        self.response_l = table.response_l
        self.miss_response_l = table.miss_response_l
        self.strong = strong

    def __call__(self, n: int, res: Residual) -> tuple[float, float]:
        """(confidence, activity scale) of nuclide ``n`` at the residual ``res``."""
        cells = self.cells.get(n)
        if cells is None:
            return 0.0, 0.0
        t = cell_terms(cells, res.areas, res.good, res.rw, self.inv_var)
        m_sum = self.missed.sum_for(n, t.activity) + self._claimed_away(n, t.activity, res)
        return confidence(t.credit, t.response, m_sum, t.s2, t.n_gamma, t.n_xray), t.activity

    def _claimed_away(self, n: int, a: float, res: Residual) -> float:
        """Missed response of ``n``'s strong lines on peaks usable as fitted but taken by
        the background, where the fitted peak holds less than ``HIDE_MIN_SHARE`` of a·r
        there."""
        r_p: dict[int, float] = {}
        miss_p: dict[int, float] = {}
        for li, p in self.matched_on[n]:
            if self.taken[p] and self.strong[li]:
                r_p[p] = r_p.get(p, 0.0) + self.response_l[li]
                miss_p[p] = miss_p.get(p, 0.0) + self.miss_response_l[li]
        return sum(miss_p[p] for p, r in r_p.items() if a * r > self.hide_area[p])


def identify(
    peaks: Sequence[FittedPeak],
    counts: np.ndarray,
    calibration: EnergyCalibration,
    resolution: ResolutionModel,
    preset: DetectorPreset,
    *,
    library: LineLibrary | None = None,
    calibration_tolerance: float = 0.0015,
    min_confidence: float = 0.4,
    energy_min_keV: float = 20.0,
    cumulative_counts: np.ndarray | None = None,
) -> Identification:
    """Identify nuclides in fitted ``peaks`` of the spectrum ``counts``.

    ``calibration_tolerance`` is the relative energy error to allow on top of half a FWHM
    (larger when the calibration was estimated). ``cumulative_counts`` is
    ``fit.cumulative(counts)`` when the caller has it already.
    """
    lib = library or load_library()
    rel = calibration_tolerance
    n_pk = len(peaks)
    if n_pk == 0:
        return Identification([], [])
    table = line_table(lib, preset, resolution, calibration, counts.size, rel)
    order = sorted(range(n_pk), key=lambda i: peaks[i].energy_keV)
    by_e = [peaks[i] for i in order]
    e_l = [p.energy_keV for p in by_e]
    a_l = [p.net_area for p in by_e]
    unc_l = [p.energy_unc_keV for p in by_e]
    psig_l = [p.significance for p in by_e]
    labels, avail = label_peaks(
        e_l,
        a_l,
        psig_l,
        unc_l,
        resolution,
        preset.escape_keV,
        table.background_keV,
        table.background_label,
        rel,
    )
    out_labels: list[str | None] = [None] * n_pk
    for k, i in enumerate(order):
        out_labels[i] = labels[k]

    # Lines in the usable range (above the LLD knee, below the last channel).
    usable = table.usable(max(energy_min_keV, table.e_lo_keV))
    matches = match_lines(table, usable, e_l, unc_l, psig_l)
    if matches is None:
        return Identification([], out_labels)
    cells, matched_on = matches.cells, matches.matched_on
    nucs = list(cells)  # ascending: the table's lines are grouped by nuclide, ascending
    cum = fit_cumulative(counts) if cumulative_counts is None else cumulative_counts
    missed = MissableLines(
        table,
        usable.missable,
        nucs,
        matches.matched,
        matches.nearest_peak,
        matches.distance_keV,
        np.array([x / HIDE_MIN_SHARE for x in a_l]),  # a line hides in ≥ half its a·r
        matches.lowest_seen_keV,
        peaks,
        cum,
    )

    # Every matched nuclide scored on the peaks as fitted, then ranked.
    pu_l = [p.net_area_unc if p.net_area_unc > MIN_AREA_UNC else MIN_AREA_UNC for p in by_e]
    inv_var = [1.0 / (u * u) for u in pu_l]
    resid0 = [x if x > 0.0 else 0.0 for x in a_l]
    scored = Residual(resid0, avail, pu_l, inv_var)
    n_nuc = table.n_nuclides
    first = _first_scores(matches, missed, scored, inv_var, pu_l, n_nuc)
    conf_l = first.confidence
    cand = _ranked(nucs, first, min_confidence, n_nuc)

    # The background first: the NORM chains present, fitted jointly (``norm``).
    # How much nearer a NORM line must sit to a centroid to explain its peak better.
    margin_keV = [CENTROID_UNC_FACTOR * u + rel * e for e, u in zip(e_l, unc_l, strict=True)]
    bg = claim_background(
        matches, table, usable, first.weight, conf_l, scored, inv_var, min_confidence, margin_keV
    )
    accepted = list(bg.accepted)
    resid_l = bg.areas
    others = [i for i in cand if i not in bg.chains]

    # Then the other hypotheses, each ahead of those whose peaks (that still hold area after
    # the background's claims) it all accounts for.
    left = [r >= HOLDS_AREA_SIGMA * u for r, u in zip(resid_l, pu_l, strict=True)]
    others = superset_first(
        others,
        {n: {p for p in first.accounted.get(n, ()) if left[p]} for n in others},
        conf_l,
        psig_l,
        min_confidence,
    )
    n_lib = len(lib.names)
    within = [-1] * n_lib if lib.within_ambient is None else lib.within_ambient.tolist()
    accepted += claim(
        others,
        {n: (conf_l[n], first.activity[n]) for n in nucs},
        scored,
        resid_l,
        _Scorer(
            matches,
            missed,
            inv_var,
            scored,
            Residual(resid_l, avail, pu_l, inv_var),
            table,
            usable.strong,
        ),
        matched_on,
        table.response_l,
        table.is_norm,
        bg.norm_line,
        avail,
        pu_l,
        inv_var,
        min_confidence,
        within,
    )
    tie_of = ties([n for n, _, _ in accepted], nucs, first.accounted, conf_l, table.is_norm)
    found = [_match(lib, table, n, c_n, use, e_l, tie_of[n]) for n, c_n, use in accepted]
    # By confidence as reported (two decimals); at equal confidence a source before NORM.
    found.sort(key=lambda m: (-round(m.confidence, 2), m.is_norm))
    return Identification(found, out_labels)


class _FirstScores(NamedTuple):
    """Per nuclide (table index) its confidence, activity scale and ranking weight on the
    peaks as fitted (0 for nuclides without a matched line), and per matched nuclide the
    peaks it accounts for."""

    confidence: list[float]
    activity: list[float]
    weight: list[float]
    accounted: dict[int, list[int]]


def _first_scores(
    matches: Matches,
    missed: MissableLines,
    scored: Residual,
    inv_var: list[float],
    pu_l: list[float],
    n_nuc: int,
) -> _FirstScores:
    """Every matched nuclide at once: the cell terms per nuclide, the missed lines of all
    nuclides in one vectorized pass (the same sums a rescoring takes line by line)."""
    conf_l, act_l, weight_l = [0.0] * n_nuc, [0.0] * n_nuc, [0.0] * n_nuc
    all_good = all(scored.good)
    part_scale = [INV_ACCOUNTED_FULL_SIGMA / u for u in pu_l]
    terms = {
        n: cell_terms(cells, scored.areas, scored.good, scored.rw, inv_var, all_good, part_scale)
        for n, cells in matches.cells.items()
    }
    for n, t in terms.items():
        act_l[n] = t.activity
    m_sums = missed.sums(act_l, n_nuc)
    for n, t in terms.items():
        conf_l[n] = confidence(t.credit, t.response, m_sums[n], t.s2, t.n_gamma, t.n_xray)
        weight_l[n] = t.weight
    return _FirstScores(conf_l, act_l, weight_l, {n: t.accounted for n, t in terms.items()})


def _ranked(nucs: list[int], first: _FirstScores, min_confidence: float, n_nuc: int) -> list[int]:
    """The candidates (at least ``CANDIDATE_SHARE`` of the reporting threshold) by rank =
    confidence × (1 + 0.25 × peaks accounted for), so hypotheses that explain more peaks
    claim first. A stable sort: at equal rank (nuclides seen through the same lines, e.g.
    Mo-99 and Tc-99m on 140 keV alone) the library's order decides, the same on every
    machine."""
    conf_l, weight_l = first.confidence, first.weight
    neg_rank = [-0.0] * n_nuc
    for n in nucs:
        neg_rank[n] = -(conf_l[n] * (1.0 + RANK_WEIGHT_PER_PEAK * weight_l[n]))
    thr = CANDIDATE_SHARE * min_confidence
    cand = [n for n in nucs if conf_l[n] >= thr] if thr > 0.0 else list(range(n_nuc))
    cand.sort(key=neg_rank.__getitem__)
    return cand


def _match(
    lib: LineLibrary,
    table: LineTable,
    n: int,
    conf: float,
    use: list[tuple[int, int]],
    e_l: list[float],
    tied: list[int],
) -> NuclideMatch:
    """The reported nuclide ``n``: its lines used and the peaks they sit on (ascending), the
    nuclides ``tied`` with it and its group."""
    lines = tuple(sorted([table.energy_l[li] for li, _ in use]))
    at = tuple([round(e_l[p], 2) for p in sorted({p for _, p in use})])
    group = group_of(table.is_norm[n], [bool(table.not_annihilation[li]) for li, _ in use])
    return NuclideMatch(
        lib.names[n],
        lib.display[n],
        lib.category[n],
        conf,
        lines,
        at,
        tuple(lib.names[k] for k in tied),
        group,
    )
