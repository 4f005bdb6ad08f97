"""Missed lines: what a hypothesis predicts where the spectrum shows no fitted peak.

A line without a fitted peak is missed only as far as the counts at it fall short of what
the hypothesis predicts (the Currie net ROI counts as a full-peak area): a peak below the
reporting significance there (Ba-133 303 keV beside 356 in a CsI multiplet) is weak
evidence, not evidence against; counts from another line's tail cover little of a strong
expected line. The net counts are taken with the fitted peaks removed: 356 keV in a side
window of Ba-133's 303 keV made that line's net negative on a CsI spectrum where it is
plainly there. The penalty ramps from none where a·r is half the Currie detection limit
L_D to full at L_D, and a line a near peak could hold is not missed.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from shared.spectra.currie import currie_net_and_ld
from shared.spectra.fit import FittedPeak
from shared.spectra.identify.rules import SHIELDED_KEV, SHIELDED_MISS_WEIGHT, TINY
from shared.spectra.identify.table import LineRows, LineTable
from shared.spectra.units import FWHM_PER_SIGMA

__all__ = ["MissableLines", "missed_sum", "missed_sums", "peak_model_at"]

PEAK_MODEL_HALF_WIDTH_FWHM = 4.0
"""Each fitted peak is modelled on ±4 FWHM (±9.4σ) of its centroid: all its area."""
MAX_OFFSET_ROWS = 64  # cached offset rows (the same few peak widths recur)


class MissableLines:
    """The lines of the matched nuclides that can be missed, with everything their penalty
    needs except the activity scale: per line the ramp slope per unit activity scale (2r /
    L_D), r, twice the area of the peak it could hide in (-inf when none is near: never
    hides), the net counts at it and its miss weight × r.

    Only lines that can be missed count (``UsableLines.missable``), not matched, of a
    nuclide with a matched line.
    """

    def __init__(
        self,
        table: LineTable,
        missable: list[np.ndarray],
        nuclides: list[int],
        matched: np.ndarray,
        nearest_peak: np.ndarray,
        distance_keV: np.ndarray,
        twice_area: np.ndarray,
        lowest_seen_keV: dict[int, float],
        peaks: Sequence[FittedPeak],
        cum: np.ndarray,
    ) -> None:
        """``matched``, ``nearest_peak`` and ``distance_keV`` per line of ``table``;
        ``twice_area`` per peak its area / ``HIDE_MIN_SHARE``; ``lowest_seen_keV`` per
        nuclide the energy below which a shield may have taken its lines
        (``Matches.lowest_seen_keV``); ``cum`` the cumulative counts
        (``fit.cumulative``)."""
        cand_lines = np.concatenate([missable[n] for n in nuclides])
        sel = cand_lines[~matched[cand_lines]]
        rows = LineRows(*table.rows[:, sel])  # a copy: ``miss_response`` is changed below
        roi_sel = table.roi[:, sel]
        net_area, ld = currie_net_and_ld(
            cum,
            roi_sel,
            rows.n_roi,
            rows.n_sides,
            rows.one_plus,
            model_at=peak_model_at(peaks, roi_sel),
        )
        self._table = table
        self.lines = sel
        self.slope = rows.twice_response / np.maximum(ld, 1.0)
        # Twice that area: ``hide2 >= a·r`` is ``area >= HIDE_MIN_SHARE·a·r`` exactly.
        self.hide2 = np.where(
            distance_keV[sel] <= rows.hide_window_keV, twice_area[nearest_peak[sel]], -math.inf
        )
        self.net = np.maximum(net_area, 0.0)
        self.response = rows.response
        self.miss_response = rows.miss_response
        self._shield(lowest_seen_keV)
        self.nuclide = table.nuclide[sel]
        self._of: dict[int, list[list[float]]] = {}

    def _shield(self, lowest_seen_keV: dict[int, float]) -> None:
        """A shield absorbs low energies first: a missing line below ``SHIELDED_KEV`` and
        below every line of its nuclide that is seen (on a peak of ``SHIELD_PROOF_SIGMA``
        where there is one) may have been shielded away, so it
        costs only ``SHIELDED_MISS_WEIGHT`` of its share. In floats over the few such
        lines."""
        low_k = (self._table.energy[self.lines] < SHIELDED_KEV).nonzero()[0].tolist()
        if not low_k:
            return
        sel_l = self.lines.tolist()
        info, energy_l = self._table.info, self._table.energy_l
        for k in low_k:
            li = sel_l[k]
            n, r = info[li].nuclide, info[li].response
            if energy_l[li] < lowest_seen_keV[n]:
                self.miss_response[k] = min(float(self.miss_response[k]), SHIELDED_MISS_WEIGHT * r)

    def sums(self, activity: list[float], n_nuclides: int) -> list[float]:
        """The missed response of every nuclide at once, at its activity scale."""
        return missed_sums(
            np.array(activity)[self.nuclide],
            self.slope,
            self.response,
            self.hide2,
            self.net,
            self.miss_response,
            self.nuclide,
            n_nuclides,
        )

    def sum_for(self, n: int, a: float) -> float:
        """The missed response of nuclide ``n`` at activity scale ``a`` (a rescoring), in
        floats over its lines: the same value ``sums`` gives."""
        lines = self._of.get(n)
        if lines is None:
            runs = self._table.runs
            lo, hi = self.lines.searchsorted((runs[n], runs[n + 1])).tolist()
            cols = np.array((self.slope, self.response, self.hide2, self.net, self.miss_response))
            lines = self._of[n] = cols[:, lo:hi].T.tolist()
        return missed_sum(lines, a)


def missed_sum(lines: list[list[float]], a: float) -> float:
    """Missed response of one nuclide at activity scale ``a`` over its missable ``lines``
    ([ramp slope, r, twice the area of the peak it could hide in, net counts, miss
    weight × r]), in floats and in line order: the same sum ``missed_sums`` gives."""
    m_sum = 0.0
    for slope, r, hide2, net, miss_r in lines:
        # Full penalty once the expected area reaches the detection limit, none below
        # half, less the share of the expected area the counts at the line do show; none
        # when a near peak could hold that area.
        t = a * slope - 1.0
        if t <= 0.0:
            continue
        ar = a * r
        if hide2 >= ar:
            continue
        m_sum += miss_r * ((t if t < 1.0 else 1.0) * max(1.0 - net / max(ar, TINY), 0.0))
    return m_sum


def missed_sums(
    a_line: np.ndarray,
    slope: np.ndarray,
    ln_r: np.ndarray,
    hide2: np.ndarray,
    net: np.ndarray,
    miss_r: np.ndarray,
    nuclide: np.ndarray,
    n_nuclides: int,
) -> list[float]:
    """``missed_sum`` of every nuclide at once, per line its nuclide's activity scale
    ``a_line``: the same operations, summed in line order by ``bincount``."""
    ar = a_line * ln_r
    ramp = a_line * slope
    ramp -= 1.0
    np.minimum(np.maximum(ramp, 0.0, out=ramp), 1.0, out=ramp)
    share = net / np.maximum(ar, TINY)
    np.subtract(1.0, share, out=share)
    ramp *= np.maximum(share, 0.0, out=share)
    ramp *= miss_r
    return np.bincount(nuclide, np.where(hide2 >= ar, 0.0, ramp), n_nuclides).tolist()


def peak_model_at(peaks: Sequence[FittedPeak], points: np.ndarray) -> np.ndarray | None:
    """The fitted Gaussians (without their backgrounds) summed over the channels below each
    of ``points`` (indices into ``fit.cumulative``), or None without a peak of positive
    height: what the counts less the fitted peaks lack at those boundaries.

    Each peak on the channels within ±4 of its FWHM (rounded out) around its centroid
    channel, all peaks in one flat array, added up and cumulated only over the channels the
    peaks cover (not over the whole spectrum, nor the counts less the model). Channels below
    0 add the same to every point (only differences are used).
    """
    live = [p for p in peaks if p.height > 0.0]
    if not live:
        return None
    # Per peak its half-width and first channel (``round``: to even at .5, as ``np.rint``).
    half = [math.ceil(PEAK_MODEL_HALF_WIDTH_FWHM * p.fwhm_ch) for p in live]
    starts = [round(p.centroid_ch) - w for p, w in zip(live, half, strict=True)]
    lo = min(starts)
    widths = [2 * w + 1 for w in half]
    # Per channel of the flat array, its peak's: offset of the first channel from the
    # centroid, σ⁻¹ (per channel), height, and first channel counted from ``lo``.
    first_off, inv_sigma, height, first = np.repeat(
        np.array(
            (
                [s - p.centroid_ch for s, p in zip(starts, live, strict=True)],
                [FWHM_PER_SIGMA / p.fwhm_ch for p in live],
                [p.height for p in live],
                [s - lo for s in starts],
            )
        ),
        widths,
        axis=1,
    )
    offsets = np.concatenate([_offsets(n) for n in widths])  # channel within its peak's run
    d = (offsets + first_off) * inv_sigma
    d *= d
    d *= -0.5
    g = np.exp(d, out=d)
    g *= height
    # Channels from ``lo`` on: the model there and its running sum with a leading 0.
    span = max(s + n for s, n in zip(starts, widths, strict=True)) - lo
    offsets += first
    cum = np.zeros(span + 1)
    np.cumsum(np.bincount(offsets.astype(np.intp), g, span), out=cum[1:])
    k = points - lo
    np.maximum(k, 0, out=k)
    np.minimum(k, span, out=k)
    return cum.take(k)


def _offsets(n: int) -> np.ndarray:
    """0, 1, …, n − 1 as floats, cached: the same few widths recur."""
    got = _OFFSETS.get(n)
    if got is None:
        if len(_OFFSETS) >= MAX_OFFSET_ROWS:
            _OFFSETS.clear()
        got = np.arange(n, dtype=float)
        got.setflags(write=False)
        _OFFSETS[n] = got
    return got


_OFFSETS: dict[int, np.ndarray] = {}
