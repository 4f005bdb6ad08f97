"""Isotope identification from fitted peaks against the packaged line table.

For every nuclide, lines inside the usable energy range get an expected relative response
r = intensity × efficiency(E) (the detector preset's curve; x-rays × 0.3). A fitted peak within
tolerance of a line (half a FWHM plus the calibration error) is a match. From the matched peaks
a least-squares activity scale a (net counts per unit response) follows; a line that was *not*
seen although a·r exceeds the Currie detection limit at its energy is a *missed* line and costs
the nuclide its share of the response (fully once a·r reaches the limit; x-rays never and lines
below 100 keV little, since encapsulations absorb them), less the share of a·r the net counts in
the line's Currie ROI do show (a peak below the reporting significance is there, weakly), unless
a neighbouring peak big enough to hold it could hide it. The confidence in [0, 1] is

    explained² × evidence × kind factor,

with explained = matched response (full credit when a peak's area is within ×4 of a·r, ×10 for
peaks made only of x-rays) over matched + missed response, evidence = 1 − exp(−S²/36) for the
significance S of the part of the peaks the hypothesis accounts for, and the kind factor
down-weighting nuclides seen only through 511 keV (any β+ emitter, pair production) or x-rays.

The ambient background is explained first and jointly: K-40 and the Ra-226 and Th-232 chains
(those present: accounting for two peaks, through their strong lines, when they should show
several) get their activities from one non-negative least-squares fit over the peaks, so that
at scintillator resolution a peak both chains share (Pb-214 352 / Ac-228 338 keV, Bi-214 609 /
Tl-208 583, Ac-228 911 / Bi-214 934) keeps only what the two together leave. The fit drops
peaks it overpredicts beyond ×2 (a source on another NORM line pulled it up) and peaks holding
more than ×4 its prediction (a source on top), and each chain claims even when its own
confidence stays below the reporting threshold: background is always there, and a line it
explains is no evidence for a threat. Then the rest, ranked by confidence × peaks accounted for
× how closely the centroids sit on the lines. An accepted nuclide claims the area it predicts
from each peak it uses (the whole peak when within ×4), so background alone leaves no area for
a threat nuclide while a real source on top of background still does; a source seen only on
peaks that strong NORM lines explain just as well is halved.
Before that, CdTe (or other crystal) x-ray escape peaks and Compton-edge lobes (a weak "peak"
just below the edge of a strong line, which the second-difference search makes of the edge's
step) are labelled and withheld; sum peaks,
511 keV and environmental lines (Pb x-rays, Ge(n,n') for HPGe) are labelled.
"""

from __future__ import annotations

import dataclasses
import math
import threading
from bisect import bisect_left
from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass
from itertools import pairwise

import numpy as np

from shared.spectra.currie import currie_geometry, currie_net_and_ld
from shared.spectra.fit import _FWHM_PER_SIGMA, FittedPeak
from shared.spectra.fit import cumulative as fit_cumulative
from shared.spectra.library import NORM_CATEGORIES, LineLibrary, load_library
from shared.spectra.model import (
    EnergyCalibration,
    ResolutionModel,
    backscatter_keV,
    compton_edge_keV,
)
from shared.spectra.presets import DetectorPreset

__all__ = ["Identification", "NuclideMatch", "identify"]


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


def _tolerance(
    resolution: ResolutionModel, e: np.ndarray, rel: float, extra: np.ndarray | float = 0.0
) -> np.ndarray:
    """Match window: half a FWHM plus the calibration error, at most 1.5 FWHM."""
    f = resolution.fwhm_keV(e)
    return np.minimum(0.5 * f + rel * e, 1.5 * f) + 2.0 * extra


def _label_peaks(
    e_l: list[float],
    a_l: list[float],
    psig_l: list[float],
    unc_l: list[float],
    resolution: ResolutionModel,
    preset: DetectorPreset,
    table: _LineTable,
    rel: float,
) -> tuple[list[str | None], list[bool]]:
    """Escape, sum and environmental labels; escape peaks are withheld from matching.

    Per peak in plain floats (bisect on the sorted peak energies): a spectrum has a few
    tens of peaks at most, and numpy's per-call cost would dominate. ``e_l`` is ascending.
    """
    n_pk = len(e_l)
    labels: list[str | None] = [None] * n_pk
    avail = [True] * n_pk
    # Escape peaks: a much larger peak one x-ray energy above, by at most the share of
    # x-rays that escape at its energy (``_escape_fraction``).
    a_max = max(a_l)
    escapes = preset.escape_keV
    last = n_pk - 1
    # With escape energies > 0, when even the highest target sits nearer this peak than the
    # next one up (which lies higher), every target's nearest peak is this one: no parent.
    d_top = max(escapes) if escapes and min(escapes) > 0.0 else None
    for i in range(n_pk):
        a_3 = 3.0 * a_l[i]
        if a_max < a_3:
            continue  # no peak is large enough to have this one as its escape peak
        if d_top is not None and i < last and e_l[i + 1] > e_l[i]:
            target = e_l[i] + d_top
            if abs(target - e_l[i]) <= abs(e_l[i + 1] - target):
                continue
        for d in escapes:
            target = e_l[i] + d
            j, dist = _nearest_one(e_l, target)
            if j == i or a_l[i] > _escape_fraction(e_l[j]) * a_l[j]:
                continue
            f = _fwhm(resolution, target)
            if dist <= min(0.5 * f + rel * target, 1.5 * f):
                labels[i] = f"escape ({d:g} keV below {e_l[j]:.1f})"
                avail[i] = False
    # Compton edges: the continuum of a strong line ends in a step at E_c, smeared by the
    # resolution; the search's second difference answers a step with a lobe just below it
    # (≈ 1 FWHM under E_c at scintillator resolution: K-40's 1243 keV edge as a 6–8σ "peak"
    # at 1155–1165 keV in CsI, which then passed for Co-60 1173 or Zn-65 1115). The lobe holds
    # about the continuum per keV at the edge times σ, a few per cent of the parent's area for
    # the Compton-to-peak ratios of real detectors, so only a peak below a quarter of a strong
    # parent's area is taken for its edge; a real line there is at least that strong or shows
    # its other lines.
    strong = [i for i, s in enumerate(psig_l) if s >= _STRONG_SIGMA]
    for j in strong:
        e_c = compton_edge_keV(e_l[j])
        f_c = _fwhm(resolution, e_c)
        lo, hi = e_c - 1.3 * f_c, e_c + 0.25 * f_c
        for i in range(bisect_left(e_l, lo), n_pk):
            if e_l[i] > hi:
                break
            if avail[i] and a_l[i] <= 0.25 * a_l[j]:
                labels[i] = f"Compton edge ({e_c:.0f} keV of {e_l[j]:.1f})?"
                avail[i] = False
    # Backscatter: photons of a strong line scattered back into the crystal by what is behind
    # it (ground, housing, shielding) make a broad bump near E/(1 + 2E/mₑc²), a few to 15 %
    # of the parent's area, which the search finds as a peak (Pb-214 352 keV's at ~148 keV
    # passed for Tc-99m 140 in CsI; the bumps of U-chain 242, 295 and 352 keV pile up at
    # 124–148 keV). Within half a FWHM and 2 % of that energy (a FWHM took Pb-212 239 keV for
    # K-40's backscatter at 217 keV), and only a peak below 0.4 of its parents' area together:
    # a real line there is stronger or shows its other lines.
    e_back: list[float] | None = None  # per peak its backscatter energy, when first needed
    for i in range(n_pk):
        e_i = e_l[i]
        if e_i > _BACKSCATTER_MAX_KEV:
            break  # ascending: no later peak is a backscatter peak either
        if not avail[i]:
            continue
        if e_back is None:
            e_back = [backscatter_keV(e) for e in e_l]
        f_i = _fwhm(resolution, e_i)
        parents = [
            j for j, e_b in enumerate(e_back) if j != i and abs(e_i - e_b) <= 0.5 * f_i + 0.02 * e_b
        ]
        if parents and a_l[i] <= 0.4 * sum(a_l[j] for j in parents):
            top = max(parents, key=a_l.__getitem__)
            labels[i] = f"backscatter ({e_back[top]:.0f} keV of {e_l[top]:.1f})?"
            avail[i] = False
    # Sum peaks of two strong peaks (random or cascade coincidence): labelled only, since a
    # weak real line (e.g. Bi-214 609 keV under Ba-133's 303 + 303) can sit there too.
    e_top = e_l[-1]
    for ka, i_a in enumerate(strong):
        for i_b in strong[ka:]:
            es = e_l[i_a] + e_l[i_b]
            f = _fwhm(resolution, es)
            if es - 1.5 * f > e_top:
                continue  # beyond the reach of the last peak (the nearest one)
            j, dist = _nearest_one(e_l, es)
            if j in (i_a, i_b) or a_l[j] >= 0.05 * min(a_l[i_a], a_l[i_b]) or not avail[j]:
                continue
            if dist <= min(0.5 * f + rel * es, 1.5 * f):
                labels[j] = f"sum ({e_l[i_a]:.1f} + {e_l[i_b]:.1f})?"
    bg, bg_label = table.background_keV, table.background_label
    if bg:
        for i, unc in enumerate(unc_l):
            if labels[i] is not None:
                continue
            j, dist = _nearest_one(bg, e_l[i])
            label = bg_label[j]
            if label is None:
                continue
            e = e_l[i]
            f = _fwhm(resolution, e)
            if dist <= min(0.5 * f + rel * e, 1.5 * f) + 2.0 * unc:
                labels[i] = label
    return labels, avail


def _peak_model_at(peaks: Sequence[FittedPeak], points: np.ndarray) -> np.ndarray | None:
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
    half = [math.ceil(4.0 * p.fwhm_ch) for p in live]
    starts = [round(p.centroid_ch) - w for p, w in zip(live, half, strict=True)]
    lo = min(starts)
    # Per channel of the flat array: its offset in its row, and its peak's offset from the
    # centroid, channels per σ, height and first channel (from ``lo``).
    rows = np.repeat(
        np.array(
            (
                [s - p.centroid_ch for s, p in zip(starts, live, strict=True)],
                [_FWHM_PER_SIGMA / p.fwhm_ch for p in live],
                [p.height for p in live],
                [s - lo for s in starts],
            )
        ),
        [2 * w + 1 for w in half],
        axis=1,
    )
    offsets = np.concatenate([_offsets(2 * w + 1) for w in half])
    d = (offsets + rows[0]) * rows[1]
    d *= d
    d *= -0.5
    g = np.exp(d, out=d)
    g *= rows[2]
    # Channels from ``lo`` on: the model there and its running sum with a leading 0.
    span = max(s + 2 * w + 1 for s, w in zip(starts, half, strict=True)) - lo
    offsets += rows[3]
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
        if len(_OFFSETS) >= 64:
            _OFFSETS.clear()
        got = np.arange(n, dtype=float)
        got.setflags(write=False)
        _OFFSETS[n] = got
    return got


_OFFSETS: dict[int, np.ndarray] = {}


def _superset_first(
    order: list[int],
    peaks_of: dict[int, set[int]],
    conf: list[float],
    significance: list[float],
    min_confidence: float,
) -> list[int]:
    """``order`` with each reportable hypothesis moved ahead of those whose peaks it all
    accounts for, and a strong one more (≥ ``_STRONG_SIGMA``): U-235 (143.8 and 185.7 keV)
    before Tc-99m on the 143.8 keV peak alone, Ba-133 (81, 303, 356 keV) before Xe-133
    (81 keV), Co-58 (811 and 511 keV) before Sr-85 (514 keV). The ranking weighs the peaks
    explained too, but a single line sitting a little closer could still win and then take
    the peak the larger hypothesis needs. A weak extra peak is no such reason (Eu-152 on
    Co-57's 122 keV and a 4σ Pb-214 352 keV peak of a background too weak to be claimed).
    ``peaks_of``: the peaks each hypothesis accounts for that still hold area."""
    out = list(order)
    for n in order:
        if conf[n] < min_confidence or not peaks_of[n]:
            continue
        pos = out.index(n)
        ahead = [
            k
            for k, m in enumerate(out[:pos])
            if peaks_of[m]
            and peaks_of[m] < peaks_of[n]
            and max(significance[i] for i in peaks_of[n] - peaks_of[m]) >= _STRONG_SIGMA
        ]
        if ahead:
            out.insert(ahead[0], out.pop(pos))
    return out


# Below this a missing gamma line costs 0.3 of its share: a few mm of steel or a source's own
# capsule absorb a quarter to most of it (Ba-133 81 keV on a CsI unit's LLD hump, U-235
# 84 keV under the Compton edge of its 185.7 keV line), and the continuum there is the
# least certain (LLD hump, edges of strong lines).
_LOW_GAMMA_KEV = 100.0
_SHIELDED_KEV = 200.0  # below it a missing line may be shielded away, see identify
_STRONG_SIGMA = 10.0  # a peak strong enough to be a parent of labels and to reorder claims


# First-scoring confidence of an ambient chain, relative to a nuclide inside it, at which
# the chain explains that nuclide's peaks: on 120 synthetic backgrounds (CZT, CsI, NaI,
# CLYC) Th-232 scored ≥ 0.69 of Th-228, with a Th-228 source on the GR1 0.51–0.61.
_WITHIN_CHAIN_RATIO = 0.65
_POSITRON_GROUP = "positron emitter"
# Hypotheses on the same peaks whose confidences differ by less than this share of the
# reported one are a tie (a missed line of one of them, Na-22's 1274.5 keV, breaks it).
_TIE_CONFIDENCE = 0.1


def _ties(
    accepted: list[int],
    nucs: list[int],
    accounted: dict[int, list[int]],
    conf: list[float],
    is_norm: list[bool],
) -> dict[int, list[int]]:
    """Per reported non-NORM nuclide, the unreported non-NORM ones that account for exactly
    the same peaks with a confidence within ``_TIE_CONFIDENCE`` of it (first scoring): the
    ranking among those is the library's order, not evidence."""
    out: dict[int, list[int]] = {}
    taken = set(accepted)
    for n in accepted:
        peaks = set(accounted.get(n, ()))
        out[n] = [
            m
            for m in nucs
            if m not in taken
            and not is_norm[m]
            and not is_norm[n]
            and peaks
            and set(accounted.get(m, ())) == peaks
            and abs(conf[m] - conf[n]) <= _TIE_CONFIDENCE * conf[n]
        ]
    return out


def _escape_fraction(e: float) -> float:
    """Largest escape-peak area, relative to its parent, that a line at ``e`` keV makes.

    The K x-ray escapes only from photoabsorptions near the surface, so the share falls
    steeply with energy: ~15–20 % at 60 keV, a few per cent at 120 keV and ~1 % at 200 keV in
    CdTe, CsI and NaI; this bound is about twice that, at most a third. A flat third took
    U-235's 143.8 keV line (a quarter of 185.7 keV) for the Cs escape peak of 185.7 keV.
    """
    return min(1.0 / 3.0, 0.33 * (60.0 / e) ** 2)


# No backscatter peak lies above mₑc²/2 (the limit of E/(1 + 2E/mₑc²)) plus a FWHM.
_BACKSCATTER_MAX_KEV = 320.0


def _norm_claims(
    r: list[list[float]], obs: list[float], inv_var: list[float], need: list[float]
) -> list[float]:
    """Area the NORM chains together predict on each peak, their activities fitted jointly.

    ``r`` is (chains, peaks): each chain's response on each peak through its matched lines;
    ``need`` per chain the peaks it must account for.
    Non-negative weighted least squares of the observed areas on all chains at once
    (a handful of unknowns), made robust to sources on NORM lines: nothing takes area away
    from a peak, so a fit that predicts over twice what a peak holds (and 3σ more) was
    pulled up by a source on another peak (within ×2 is the blending of close lines, e.g.
    Pb-214 295/352 keV split unevenly at CsI resolution, and the generic efficiency); the
    peak with the largest excess over the prediction leaves the fit and it is repeated
    (I-131's 364 keV on Pb-214 352 must not make a U chain that claims I-131's 284/637 keV
    as Pb-214 295 / Bi-214 609). Peaks holding more than ×4 what the chains predict carry a
    source as well and leave the fit too. A chain that then accounts for fewer peaks (within
    ×4) than it needs (two for one with several strong lines) is dropped, as in the
    individual test that admitted it. In plain floats over the peaks the chains touch: a
    few chains and peaks, where numpy's per-call cost would dominate.
    """
    k_n = len(r)
    n_obs = len(obs)
    cols = [i for i, col in enumerate(zip(*r, strict=True)) if any(col)]
    if not cols:
        return [0.0] * n_obs
    rows = [[row[i] for i in cols] for row in r]
    o = [obs[i] for i in cols]
    iv = [inv_var[i] for i in cols]
    sig = [1.0 / math.sqrt(v) for v in iv]
    m = len(o)
    chains = range(k_n)
    # The normal equations over the peaks in use, summed peak by peak; a zero term (a chain
    # without response on a peak) adds exactly 0 and is left out. Plain loops: a few chains
    # and peaks, where comprehension frames would dominate.
    support: list[list[tuple[int, float]]] = []
    for row in rows:
        support.append([(j, v) for j, v in enumerate(row) if v])
    use, keep = [True] * m, [True] * k_n
    total = [0.0] * m
    for _ in range(m + k_n + 1):
        live = [k for k in chains if keep[k]]
        ata, atb = [], []
        for ka in live:
            w_a = [(j, v * iv[j]) for j, v in support[ka] if use[j]]
            ata_row = []
            for kb in live:
                row_b = rows[kb]
                s = 0
                for j, x in w_a:
                    v = row_b[j]
                    if v:
                        s += x * v
                ata_row.append(s)
            ata.append(ata_row)
            s = 0
            for j, x in w_a:
                s += x * o[j]
            atb.append(s)
        # Predictions of the live chains (a dropped one predicts exactly 0 everywhere).
        total = [0.0] * m
        pred: dict[int, list[tuple[int, float]]] = {}
        for k, a_k in zip(live, _nnls_small(ata, atb), strict=True):
            pred_k = pred[k] = []
            for j, v in support[k]:
                p = a_k * v
                pred_k.append((j, p))
                total[j] += p
        fitted = [i for i in range(m) if use[i] and total[i] > 0]
        if any(total[i] > 2.0 * o[i] + 3.0 * sig[i] for i in fitted):
            use[max(fitted, key=lambda i: (o[i] - total[i]) / sig[i])] = False
            continue
        hot = [i for i in fitted if o[i] > 4.0 * total[i]]
        ok = [t > 0 and oi <= 4.0 * t and t <= 4.0 * oi for oi, t in zip(o, total, strict=True)]
        short = []
        for k in live:
            n_ok = 0
            for j, p in pred[k]:
                if ok[j] and p > 0:
                    n_ok += 1
            if n_ok < need[k]:
                short.append(k)
        if not hot and not short:
            break
        for i in hot:
            use[i] = False
        for k in short:
            keep[k] = False
    out = [0.0] * n_obs
    for j, c in enumerate(cols):
        out[c] = total[j]
    return out


def _nnls_small(ata: list[list[float]], atb: list[float]) -> list[float]:
    """min ‖A·x − b‖² subject to x ≥ 0 from the normal equations, for a few unknowns.

    The optimum is the unconstrained optimum on some support with all coefficients
    positive, and there the objective is −b·x: the full support when its solution is
    positive, else every smaller support (2^k − 2 for k unknowns, k ≤ 4 or so here),
    keeping the feasible one with the largest b·x.
    """
    k = len(atb)
    x_all = _solve_small(ata, atb) if k else []
    if x_all is not None and (not x_all or min(x_all) > 0.0):
        return x_all  # the usual case: every chain fitted with a positive activity
    best, best_x = 0.0, [0.0] * k
    for mask in range(1, (1 << k) - 1):
        idx = [i for i in range(k) if mask >> i & 1]
        x = _solve_small([[ata[i][j] for j in idx] for i in idx], [atb[i] for i in idx])
        if x is None or min(x) <= 0.0:
            continue
        gain = sum(atb[i] * xi for i, xi in zip(idx, x, strict=True))
        if gain > best:
            best, best_x = gain, [0.0] * k
            for i, xi in zip(idx, x, strict=True):
                best_x[i] = xi
    return best_x


def _solve_small(a: list[list[float]], b: list[float]) -> list[float] | None:
    """Solve a·x = b for a few unknowns (Cramer's rule up to 3, else Gaussian elimination
    with partial pivoting); None when (nearly) singular."""
    n = len(b)
    if n <= 3:
        if n == 1:
            return None if abs(a[0][0]) <= 1e-12 * abs(a[0][0]) else [b[0] / a[0][0]]
        if n == 2:
            (p, q), (r, t) = a
            scale = max(abs(p), abs(q), abs(r), abs(t))
            det = p * t - q * r
            if abs(det) <= 1e-12 * scale * scale:
                return None
            return [(b[0] * t - q * b[1]) / det, (p * b[1] - r * b[0]) / det]
        (a0, a1, a2), (b0, b1, b2), (c0, c1, c2) = a
        scale = max(abs(a0), abs(a1), abs(a2), abs(b0), abs(b1), abs(b2), abs(c0), abs(c1), abs(c2))
        m0, m1, m2 = b1 * c2 - b2 * c1, b0 * c2 - b2 * c0, b0 * c1 - b1 * c0
        det = a0 * m0 - a1 * m1 + a2 * m2
        if abs(det) <= 1e-12 * scale**3:
            return None
        y0, y1, y2 = b
        x0 = (y0 * m0 - a1 * (y1 * c2 - b2 * y2) + a2 * (y1 * c1 - b1 * y2)) / det
        x1 = (a0 * (y1 * c2 - b2 * y2) - y0 * m1 + a2 * (b0 * y2 - y1 * c0)) / det
        x2 = (a0 * (b1 * y2 - y1 * c1) - a1 * (b0 * y2 - y1 * c0) + y0 * m2) / det
        return [x0, x1, x2]
    m = [[*row, bi] for row, bi in zip(a, b, strict=True)]
    scale = max((abs(v) for row in a for v in row), default=0.0)
    for c in range(n):
        p = max(range(c, n), key=lambda i: abs(m[i][c]))
        if abs(m[p][c]) <= 1e-12 * scale:
            return None
        m[c], m[p] = m[p], m[c]
        for i in range(c + 1, n):
            f = m[i][c] / m[c][c]
            for j in range(c, n + 1):
                m[i][j] -= f * m[c][j]
    x = [0.0] * n
    for i in range(n - 1, -1, -1):
        x[i] = (m[i][n] - sum(m[i][j] * x[j] for j in range(i + 1, n))) / m[i][i]
    return x


def _cell_terms(
    cells: list[list[float]],
    resid: list[float],
    good: list[bool],
    rw: list[float],
    inv_var: list[float],
    all_good: bool = False,
    part_scale: list[float] | None = None,
) -> tuple[float, float, float, float, float, float, float, list[int]]:
    """One nuclide against the residual peak areas ``resid`` over its ``cells`` (per peak
    it has a matched line on: [peak, r, r × closeness, gamma r, gamma lines, x-ray lines]),
    in floats: a nuclide has a few cells, where numpy's per-call cost over (nuclides ×
    peaks) tables dominated. ``good``: the peaks still available (``all_good`` when all
    are), ``rw``: resid / σ², ``inv_var``: 1 / σ². Returns the activity scale a (least
    squares over the available peaks), the credit, the response, the evidence sum S², the
    gamma and x-ray line counts, and for the ranking (``part_scale`` given: 0.2 / σ per
    peak) its weight and the peaks the hypothesis accounts for (else 0.0 and [])."""
    den = num = r_sum = n_g = n_x = 0.0
    live = cells if all_good else [c for c in cells if good[c[0]]]
    for p, r, _, _, g, x in live:
        den += r * r * inv_var[p]
        num += r * rw[p]
        r_sum += r
        n_g += g
        n_x += x
    a = num / (den if den > 1e-300 else 1e-300)
    credit = s2 = near_credit = n_full = 0.0
    accounted: list[int] = []
    for p, r, r_close, r_gamma, _, _ in live:
        pred = a * r
        res_p = resid[p]
        if pred > 0.0:
            ratio = res_p / pred
            agree = min(ratio, 1.0 / max(ratio, 1e-12))
        else:
            agree = 0.0
        # Peaks made only of x-rays agree within ×10, not ×4: tabulated yields and a
        # generic low-energy efficiency (housings, encapsulation) are too rough for more.
        wa = (4.0 if r_gamma else 10.0) * agree
        full = wa if wa < 1.0 else 1.0
        credit += r * full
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
        return a, credit, r_sum, s2, n_g, n_x, 0.0, accounted
    # Peaks the hypothesis really accounts for, each as far as its share is significant
    # (Mo-99's 1.2 % 366 keV line "accounting" for a Pb-214 352 keV peak with 44 of its 169
    # counts ranked Mo-99 above the Tc-99m the spectrum shows), times the share of the
    # credit kept when centroid offsets count: ranks rivals only.
    weight = n_full * (near_credit / max(credit, 1e-300))
    return a, credit, r_sum, s2, n_g, n_x, weight, accounted


def _confidence(
    credit: float, r_sum: float, m_sum: float, s2: float, n_g: float, n_x: float
) -> float:
    """explained² × evidence × kind factor from ``_cell_terms`` and the missed response."""
    explained = credit / max(r_sum + m_sum, 1e-300)
    conf = explained * explained * (1.0 - math.exp(-s2 / 36.0))
    # Seen through x-rays only: × 0.5. 511 keV alone is also pair production and cosmic
    # background: only a very strong one lends weight to a beta+ emitter (× 0.2–0.5).
    if n_g == 0.0 and credit > 0.0:
        if n_x > 0.0:
            return conf * 0.5
        return conf * (0.2 + 0.3 * min(max((math.sqrt(s2) - 20.0) / 40.0, 0.0), 1.0))
    return conf


def _missed_sum(lines: list[list[float]], a: float) -> float:
    """Missed response of one nuclide at activity scale ``a`` over its missable ``lines``
    ([ramp slope, r, twice the area of the peak it could hide in, net counts, miss
    weight]), in floats and in line order: the same sum ``_missed_sums`` gives."""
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
        m_sum += miss_r * ((t if t < 1.0 else 1.0) * max(1.0 - net / max(ar, 1e-300), 0.0))
    return m_sum


def _missed_sums(
    a_line: np.ndarray,
    slope: np.ndarray,
    ln_r: np.ndarray,
    hide2: np.ndarray,
    net: np.ndarray,
    miss_r: np.ndarray,
    consts: np.ndarray,
    nuclide: np.ndarray,
    n_nuclides: int,
) -> list[float]:
    """``_missed_sum`` of every nuclide at once, per line its nuclide's activity scale
    ``a_line``; ``consts`` holds rows of 1, 0 and 1e-300 as long as the lines (numpy
    converts a Python scalar operand on every call). Same operations, summed in line
    order by ``bincount``."""
    ones, zeros, tiny = consts
    ar = a_line * ln_r
    ramp = a_line * slope
    ramp -= ones
    np.minimum(np.maximum(ramp, zeros, out=ramp), ones, out=ramp)
    share = net / np.maximum(ar, tiny)
    np.subtract(ones, share, out=share)
    ramp *= np.maximum(share, zeros, out=share)
    ramp *= miss_r
    return np.bincount(nuclide, np.where(hide2 >= ar, zeros, ramp), n_nuclides).tolist()


def _nearest_one(sorted_e: list[float], e: float) -> tuple[int, float]:
    """The nearest element of a sorted (non-empty) list to one energy: index and distance."""
    if len(sorted_e) == 1:
        return 0, abs(sorted_e[0] - e)
    i = min(max(bisect_left(sorted_e, e), 1), len(sorted_e) - 1)
    d_left, d_right = abs(e - sorted_e[i - 1]), abs(sorted_e[i] - e)
    return (i - 1, d_left) if d_left <= d_right else (i, d_right)


def _fwhm(resolution: ResolutionModel, e: float) -> float:
    """``resolution.fwhm_keV`` for one energy, in floats."""
    var = resolution.a_keV2 + resolution.b_keV * e + resolution.c * e * e
    return math.sqrt(max(var, 1e-6))


@dataclass(frozen=True)
class _LineTable:
    """Everything about the library's lines that depends only on the detector, calibration
    and channel count, not on the spectrum: built once per setup (onboard it never changes).

    ``rows`` stacks the per-line floats so that selecting lines is one indexing operation.
    """

    energy: np.ndarray  # all lines (keV)
    nuclide: np.ndarray  # index into lib.names, ascending (each nuclide's lines contiguous)
    n_nuclides: int
    not_annihilation: np.ndarray  # kind != "a"
    tol0: np.ndarray  # match window without the centroid-uncertainty term
    match_info: list[tuple[int, float, float, bool, bool]]  # per line: nuclide, r, tol0, x, g
    below_top: np.ndarray  # E ≤ the last usable energy
    fwhm: np.ndarray  # per line (keV)
    rows: np.ndarray  # (_R_*, n_lines) floats, see the _R_ indices
    roi: np.ndarray  # (4, n_lines) ints: Currie ROI lo, side-window lo, ROI hi, side-window hi
    e_lo_keV: float  # lowest usable energy before the search floor is applied
    tol_511: float  # match window at 511 keV without the uncertainty term
    background_keV: list[float]  # the library's environmental lines, ascending
    background_label: tuple[str | None, ...]  # their labels, None where not for this detector
    line_norm: np.ndarray  # per line: of a NORM nuclide
    line_ambient: np.ndarray  # per line: of an ambient nuclide
    is_norm: list[bool]  # per nuclide
    runs: list[int]  # per nuclide and one more: where each nuclide's run of lines begins
    energy_l: list[float]  # ``energy`` and the response row as lists, for the claims
    response_l: list[float]
    ranges: dict[float, _Range]  # by lowest usable energy (the search floor rarely changes)

    def usable(self, e_lo_keV: float) -> _Range:
        """The lines in the usable range from ``e_lo_keV`` up, and their strong lines."""
        got = self.ranges.get(e_lo_keV)
        if got is None:
            if len(self.ranges) >= 8:
                self.ranges.clear()
            got = self.ranges[e_lo_keV] = _usable_range(self, e_lo_keV)
        return got


@dataclass(frozen=True)
class _Range:
    """What the identification needs of the lines in the usable range (from a lowest
    usable energy up); "strong": ≥ 0.3 of its nuclide's strongest response in range."""

    tol0: np.ndarray  # per line its match window without the uncertainty term, -inf out of range
    need: list[float]  # per nuclide: peaks a NORM hypothesis must account for to go first
    strong_norm: list[bool]  # per line: strong, of a NORM nuclide
    strong_ambient: list[bool]  # per line: strong, of an ambient (NORM chain) nuclide
    missable: list[np.ndarray]  # per nuclide: its lines that can be missed (see below)


def _usable_range(table: _LineTable, e_lo_keV: float) -> _Range:
    in_range = (table.energy >= e_lo_keV) & table.below_top
    nuc = table.nuclide
    r = np.where(in_range, table.rows[_R_R], 0.0)  # responses are > 0: 0 never is the max
    r_max = np.zeros(table.n_nuclides)
    np.maximum.at(r_max, nuc, r)
    strong = in_range & (r >= 0.3 * r_max[nuc])
    n_strong = np.bincount(nuc[strong], minlength=table.n_nuclides)
    # A chain that should show several strong lines must account for at least two peaks.
    need = (np.minimum(n_strong, 2) - 0.5).tolist()
    # A line is missed only where a peak could have been found: a FWHM above the search
    # floor, which sits on the LLD hump (Ba-133 81 keV at the top of a CsI unit's hump,
    # counted as a strong missing line, left its 356 keV peak to I-131); and never an x-ray
    # (miss weight 0).
    can_miss = (
        in_range & (table.energy >= e_lo_keV + table.fwhm) & (table.rows[_R_MISS_R] > 0)
    ).nonzero()[0]
    bounds = nuc[can_miss].searchsorted(np.arange(table.n_nuclides + 1))
    return _Range(
        np.where(in_range, table.tol0, -np.inf),
        need,
        (strong & table.line_norm).tolist(),
        (strong & table.line_ambient).tolist(),
        [can_miss[s:e] for s, e in pairwise(bounds.tolist())],
    )


# Rows of _LineTable.rows: 1.5 FWHM (how near a peak must be to hide a line), response r,
# r × miss weight, Currie ROI / side-window channel counts and variance factor, 2r, and the
# constants 1, 0 and 1e-300.
_R_F15, _R_R, _R_MISS_R, _R_ROI, _R_SIDES, _R_ONE_PLUS, _R_2R, _R_ONE, _R_ZERO, _R_TINY = range(10)
_TABLES: OrderedDict[tuple, tuple[LineLibrary, _LineTable]] = OrderedDict()
_TABLES_LOCK = threading.Lock()
# The last table returned, with the objects it was built for (a tuple swapped in one store,
# so threads see either the old or the new one whole): no key hashing on a repeat call.
_LAST_TABLE: list[tuple | None] = [None]


def _line_table(
    lib: LineLibrary,
    preset: DetectorPreset,
    resolution: ResolutionModel,
    calibration: EnergyCalibration,
    n_ch: int,
    rel: float,
) -> _LineTable:
    """The cached ``_LineTable`` (a library is keyed by identity and kept alive with it)."""
    last = _LAST_TABLE[0]  # one setup onboard: the same objects call after call
    if (
        last is not None
        and last[0] is lib
        and last[1] is preset
        and last[2] is resolution
        and last[3] is calibration
        and last[4] == n_ch
        and last[5] == rel
    ):
        return last[6]
    key = (id(lib), preset, resolution, calibration, n_ch, rel)
    with _TABLES_LOCK:  # services may analyse from more than one thread
        hit = _TABLES.get(key)
        if hit is not None and hit[0] is lib:
            _TABLES.move_to_end(key)
            _LAST_TABLE[0] = (lib, preset, resolution, calibration, n_ch, rel, hit[1])
            return hit[1]
    table = _build_line_table(lib, preset, resolution, calibration, n_ch, rel)
    with _TABLES_LOCK:
        _TABLES[key] = (lib, table)
        while len(_TABLES) > 16:
            _TABLES.popitem(last=False)
    _LAST_TABLE[0] = (lib, preset, resolution, calibration, n_ch, rel, table)
    return table


def _build_line_table(
    lib: LineLibrary,
    preset: DetectorPreset,
    resolution: ResolutionModel,
    calibration: EnergyCalibration,
    n_ch: int,
    rel: float,
) -> _LineTable:
    # Lines grouped by nuclide (parse_library makes them so; a hand-built library may not):
    # identification takes each nuclide's lines as one contiguous run.
    order = np.argsort(lib.line_nuclide, kind="stable")
    e = lib.line_energy_keV[order]
    kind = lib.line_kind[order]
    f = resolution.fwhm_keV(e)
    is_x = kind == "x"
    # X-rays are weighted down: housings and shields absorb them, so their yield is unreliable.
    r = lib.line_intensity[order] * preset.efficiency(e) * np.where(is_x, 0.3, 1.0)
    # Missing x-rays prove nothing (encapsulation, housings and the LLD eat them), and
    # missing low-energy gammas little: they are evidence when seen, penalties only weakly.
    miss = np.where(is_x, 0.0, np.where(e < _LOW_GAMMA_KEV, 0.3, 1.0))
    roi, n_roi, n_sides, one_plus = currie_geometry(calibration, n_ch, e, f)
    tol0 = _tolerance(resolution, e, rel)
    tol0.setflags(write=False)
    nuclide = lib.line_nuclide[order]
    rows = np.stack((1.5 * f, r, r * miss, n_roi, n_sides, one_plus, 2.0 * r))
    rows = np.concatenate((rows, np.array([[1.0], [0.0], [1e-300]]).repeat(len(e), axis=1)))
    rows.setflags(write=False)
    e_lo = float(calibration.energy(0.0)) + 2.0 * float(resolution.fwhm_keV(50))
    e_hi = float(calibration.energy(float(n_ch))) - float(resolution.fwhm_keV(3000.0))
    return _LineTable(
        energy=e,
        nuclide=nuclide,
        n_nuclides=len(lib.names),
        not_annihilation=kind != "a",
        tol0=tol0,
        match_info=list(
            zip(
                nuclide.tolist(),
                r.tolist(),
                tol0.tolist(),
                is_x.tolist(),
                (kind == "g").tolist(),
                strict=True,
            )
        ),
        below_top=e <= e_hi,
        fwhm=f,
        rows=rows,
        roi=roi,
        e_lo_keV=e_lo,
        tol_511=float(_tolerance(resolution, np.array([511.0]), rel)[0]),
        background_keV=lib.background_keV.tolist(),
        # Ge(n,n') and Ge activation lines are HPGe-only.
        background_label=tuple(
            None if "HPGe" in label and preset.name != "hpge" else label
            for label in lib.background_label
        ),
        line_norm=lib.is_norm[lib.line_nuclide[order]],
        line_ambient=lib.is_ambient[lib.line_nuclide[order]],
        is_norm=lib.is_norm.tolist(),
        runs=lib.line_nuclide[order].searchsorted(np.arange(len(lib.names) + 1)).tolist(),
        energy_l=e.tolist(),
        response_l=r.tolist(),
        ranges={},
    )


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
    n_ch = counts.size
    n_pk = len(peaks)
    if n_pk == 0:
        return Identification([], [])
    table = _line_table(lib, preset, resolution, calibration, n_ch, rel)
    order = sorted(range(n_pk), key=lambda i: peaks[i].energy_keV)
    pk_l = [
        (p.energy_keV, p.net_area, p.net_area_unc, p.energy_unc_keV, p.significance)
        for p in (peaks[i] for i in order)
    ]
    e_l, a_l, u_l, unc_l, psig_l = (list(c) for c in zip(*pk_l, strict=True))
    labels, avail_l = _label_peaks(e_l, a_l, psig_l, unc_l, resolution, preset, table, rel)
    out_labels: list[str | None] = [None] * n_pk
    for k, i in enumerate(order):
        out_labels[i] = labels[k]

    # Lines in the usable range (above the LLD knee, below the last channel).
    usable_range = table.usable(max(energy_min_keV, table.e_lo_keV))
    # The nearest peak to each line: one search among the midpoints between neighbouring
    # peaks (at a tie the lower one), not a comparison of both neighbours per line.
    two_unc_l = [2.0 * u for u in unc_l]
    # Per peak its energy, twice its centroid uncertainty and twice its area, in one array.
    pe, two_unc, pa2 = np.array((e_l, two_unc_l, [2.0 * x for x in a_l]))
    mids = np.array([0.5 * (b + a) for a, b in pairwise(e_l)])
    mp_all = mids.searchsorted(table.energy)
    dist_all = np.abs(pe[mp_all] - table.energy)
    matched_all = dist_all <= usable_range.tol0 + two_unc[mp_all]  # -inf out of range
    # A peak at 511 keV is annihilation radiation: a gamma line may use it only when the
    # centroid sits closer to that line than to 511 (Sr-85's 514 keV at CZT resolution).
    tol_511 = table.tol_511
    if any(abs(e - 511.0) <= tol_511 + 2.0 * u for e, u in zip(e_l, unc_l, strict=True)):
        off_511 = np.abs(pe - 511.0)
        ann_peak = off_511 <= tol_511 + two_unc
        closer = dist_all < off_511[mp_all]
        matched_all &= ~(ann_peak[mp_all] & table.not_annihilation & ~closer)
    hit = matched_all.nonzero()[0]
    if not hit.size:
        return Identification([], out_labels)

    # From here on only the nuclides with a matched line take part, in plain floats over
    # their few (nuclide, peak) cells: a nuclide without a matched line scores exactly 0
    # (no response, so a = 0, no credit and no missed-line penalty), and numpy's per-call
    # cost on (nuclides × peaks) tables that are mostly zeros dominated the scoring.
    # Response of each nuclide on each peak through its matched lines, independent of what
    # has been claimed (scoring masks the peaks still available), summed in line order:
    # response, response × closeness, gamma response, gamma and x-ray line counts.
    match_info = table.match_info
    # Per nuclide its cells [peak, r, r × closeness, gamma r, gamma lines, x-ray lines].
    cells: dict[int, list[list[float]]] = {}
    matched_on: dict[int, list[tuple[int, int]]] = {}  # per nuclide: (line, peak), line order
    n_at = -1  # the nuclide of the lines at hand (the matched lines come by nuclide)
    for li, p, d in zip(hit.tolist(), mp_all[hit].tolist(), dist_all[hit].tolist(), strict=True):
        n, r, tol0, is_x, is_g = match_info[li]
        # How well the centroid sits on the line: a Gaussian factor with the match window
        # as 1σ, so of two candidate lines the nearer one earns more credit. Not for x-ray
        # groups: their tabulated energy is a mean over an unresolved Kα1/Kα2 pair.
        if is_x:
            close = 1.0
        else:
            q = d / (tol0 + two_unc_l[p])
            close = math.exp(-0.5 * (q * q))
        if n != n_at:
            n_at, cell_at = n, {}
            cells_n = cells[n] = []
            lines_n = matched_on[n] = []
        lines_n.append((li, p))
        cell = cell_at.get(p)
        if cell is None:
            cell = cell_at[p] = [p, r, r * close, 0.0 if is_x else r, float(is_g), float(is_x)]
            cells_n.append(cell)
        else:
            cell[1] += r
            cell[2] += r * close
            if not is_x:
                cell[3] += r
            cell[4] += is_g
            cell[5] += is_x
    ln_e_l = table.energy_l
    nucs = list(cells)  # ascending: the table's lines are grouped by nuclide, ascending

    # A line without a fitted peak is missed only as far as the counts at it fall short of
    # what the hypothesis predicts (Currie net ROI counts, as a full-peak area): a peak
    # below the reporting significance there (Ba-133 303 keV beside 356 in a CsI multiplet)
    # is weak evidence, not evidence against; counts from another line's tail cover little
    # of a strong expected line. The net counts are taken with the fitted peaks removed:
    # 356 keV in a side window of Ba-133's 303 keV made that line's net negative on a CsI
    # spectrum where it is plainly there. Only lines that can be missed count (see
    # ``_usable_range``), not matched, of a nuclide with a matched line.
    cand_lines = np.concatenate([usable_range.missable[n] for n in nucs])
    sel = cand_lines[~matched_all[cand_lines]]
    cum = fit_cumulative(counts) if cumulative_counts is None else cumulative_counts
    rows = table.rows[:, sel]
    roi_sel = table.roi[:, sel]
    net_area, ld = currie_net_and_ld(
        cum,
        roi_sel,
        rows[_R_ROI],
        rows[_R_SIDES],
        rows[_R_ONE_PLUS],
        model_at=_peak_model_at(peaks, roi_sel),
    )
    # Per missable line: the ramp slope per unit activity scale, r, the area of the peak it
    # could hide in (a near peak that could hold the area the hypothesis predicts for it;
    # -inf when none is near: never hides), the net counts at it and its miss weight.
    # (Array operands of 0 and 1 rows: numpy converts a Python scalar operand on each call.)
    ones, zeros = rows[_R_ONE], rows[_R_ZERO]
    slope = rows[_R_2R] / np.maximum(ld, ones)
    # Twice that area: ``hide2 >= a·r`` is ``hide >= 0.5·a·r`` exactly.
    hide2 = np.where(dist_all[sel] <= rows[_R_F15], pa2[mp_all[sel]], -math.inf)
    net = np.maximum(net_area, zeros)
    ln_r, miss_r = rows[_R_R], rows[_R_MISS_R]  # (``rows`` is this call's copy)
    # A shield absorbs low energies first: a missing line below 200 keV and below every
    # line of its nuclide that is seen may have been shielded away, so it costs only
    # 0.1 of its share (Ba-133 behind 2 cm of steel keeps 356 keV and loses 81 keV). In
    # floats over the few such lines.
    low_k = (table.energy[sel] < _SHIELDED_KEV).nonzero()[0].tolist()
    if low_k:
        sel_l = sel.tolist()
        low_seen: dict[int, float] = {}
        for k in low_k:
            li = sel_l[k]
            n, r = match_info[li][:2]
            e_seen = low_seen.get(n)
            if e_seen is None:
                e_seen = low_seen[n] = min([ln_e_l[lj] for lj, _ in matched_on[n]])
            if ln_e_l[li] < e_seen:
                miss_r[k] = min(float(miss_r[k]), 0.1 * r)
    missed_of: dict[int, list[list[float]]] = {}

    def missed_sum(n: int, a: float) -> float:
        """The response nuclide ``n`` misses at activity scale ``a``, in floats over its
        lines (a rescoring of one nuclide; the first scoring takes all lines at once)."""
        lines = missed_of.get(n)
        if lines is None:
            lo, hi = sel.searchsorted((table.runs[n], table.runs[n + 1])).tolist()
            lines = missed_of[n] = np.array((slope, ln_r, hide2, net, miss_r))[:, lo:hi].T.tolist()
        return _missed_sum(lines, a)

    pu_l = [u if u > 1e-9 else 1e-9 for u in u_l]
    inv_pu2 = [1.0 / (u * u) for u in pu_l]
    two_pu = [2.0 * u for u in pu_l]

    def score_one(
        n: int, resid: list[float], good: list[bool], rw: list[float]
    ) -> tuple[float, float]:
        """Confidence and activity scale of one nuclide (a rescoring)."""
        a, credit, r_sum, s2, n_g, n_x, _, _ = _cell_terms(cells[n], resid, good, rw, inv_pu2)
        return _confidence(credit, r_sum, missed_sum(n, a), s2, n_g, n_x), a

    resid_l = [x if x > 0.0 else 0.0 for x in a_l]
    good0 = [av and x >= t for av, x, t in zip(avail_l, resid_l, two_pu, strict=True)]
    rw0 = [x * w for x, w in zip(resid_l, inv_pu2, strict=True)]
    n_nuc = table.n_nuclides
    conf_l, act_l, weight_l = [0.0] * n_nuc, [0.0] * n_nuc, [0.0] * n_nuc
    all_good = all(good0)
    part_scale = [0.2 / u for u in pu_l]
    terms = [
        _cell_terms(cells[n], resid_l, good0, rw0, inv_pu2, all_good, part_scale) for n in nucs
    ]
    for n, t in zip(nucs, terms, strict=True):
        act_l[n] = t[0]
    # The missed lines of every nuclide at once (as a rescoring would, line by line).
    nuc_sel = table.nuclide[sel]
    m_sums = _missed_sums(
        np.array(act_l)[nuc_sel], slope, ln_r, hide2, net, miss_r, rows[_R_ONE:], nuc_sel, n_nuc
    )
    accounted: dict[int, list[int]] = {}  # per nuclide the peaks it accounts for
    for n, (_, credit, r_sum, s2, n_g, n_x, weight, acc) in zip(nucs, terms, strict=True):
        conf_l[n] = _confidence(credit, r_sum, m_sums[n], s2, n_g, n_x)
        weight_l[n] = weight
        accounted[n] = acc
    # Order: hypotheses that explain more peaks first, so Ba-133 (eight peaks) claims the
    # 81 keV peak before Xe-133 (that peak alone) can.
    # weight = peaks accounted for (as far as significant) × how closely their centroids
    # sit on the lines.
    neg_rank = [-0.0] * n_nuc
    for n in nucs:
        neg_rank[n] = -(conf_l[n] * (1.0 + 0.25 * weight_l[n]))
    thr = 0.5 * min_confidence
    cand = [n for n in nucs if conf_l[n] >= thr] if thr > 0.0 else list(range(n_nuc))
    # A stable sort: at equal rank (nuclides seen through the same lines, e.g. Mo-99 and
    # Tc-99m on 140 keV alone) the library's order decides, the same on every machine
    # (numpy's argsort, used before, orders ties differently on AVX-512, AVX2 and ARM).
    cand.sort(key=neg_rank.__getitem__)
    # Background first, and jointly: the NORM chains present (K-40, the Ra-226 and Th-232
    # chains, ...) share peaks at scintillator resolution (Pb-214 352 / Ac-228 338, Bi-214
    # 609 / Tl-208 583, Ac-228 911 / Bi-214 934), so their activities are fitted together and
    # each peak keeps only what the chains together leave (see ``_norm_claims``). A chain
    # takes part only when it accounts for two peaks if it should show several strong lines,
    # or one line of it could take a source's peak; it claims even when its own confidence
    # is below the reporting threshold (it is not reported then): background is always there,
    # so a line it explains is no evidence for a threat alone. Claimed one chain at a time
    # (before), Th-232 took 351/605 keV and left Bi-214 1120 keV to Zn-65, and a U chain at
    # 0.37 (295 keV lost beside 352) left Pb-214 352 keV to I-131.
    norm_peak = [False] * n_pk
    strong_norm, strong_ambient = usable_range.strong_norm, usable_range.strong_ambient
    # Present: accounts for enough peaks, and enough of them through the chain's strong lines
    # (one weak Ac-228 line on a Mn-54 peak is no Th-232 chain).
    strong_peaks: dict[int, set[int]] = {}
    for n in nucs:
        for li, p in matched_on[n]:
            if strong_norm[li]:
                norm_peak[p] = True
            if strong_ambient[li]:
                strong_peaks.setdefault(n, set()).add(p)
    need = usable_range.need
    chains = [
        n for n, got in strong_peaks.items() if weight_l[n] >= need[n] and len(got) >= need[n]
    ]
    # A chain below half the reporting threshold that shares no peak with another chain
    # cannot gain from the joint fit (its peaks stay as they are): out before fitting.
    if len(chains) > 1:
        on = [{c[0] for c in cells[n] if c[1] > 0} for n in chains]
        shared = {p for k, on_k in enumerate(on) for p in on_k if any(p in o for o in on[k + 1 :])}
        chains = [
            n
            for n, on_n in zip(chains, on, strict=True)
            if conf_l[n] >= 0.5 * min_confidence or not shared.isdisjoint(on_n)
        ]
    else:
        chains = [n for n in chains if conf_l[n] >= 0.5 * min_confidence]
    others = [i for i in cand if i not in chains]
    accepted: list[NuclideMatch] = []

    accepted_n: list[int] = []

    def report(n: int, c_n: float, use: list[tuple[int, int]]) -> None:
        lines = tuple(sorted([ln_e_l[li] for li, _ in use]))
        at = tuple([round(e_l[p], 2) for p in sorted({p for _, p in use})])
        only_511 = not any(table.not_annihilation[li] for li, _ in use)
        group = _POSITRON_GROUP if only_511 and not table.is_norm[n] else None
        accepted_n.append(n)
        accepted.append(
            NuclideMatch(lib.names[n], lib.display[n], lib.category[n], c_n, lines, at, (), group)
        )

    scored_l, good_s, rw_s = resid_l, good0, rw0  # the residual areas last scored
    if chains:
        rows_r = []
        for n in chains:
            row = [0.0] * n_pk
            for c in cells[n]:
                row[c[0]] = c[1] * good0[c[0]]
            rows_r.append(row)
        total = _norm_claims(rows_r, resid_l, inv_pu2, [need[n] for n in chains])
        resid_l = [
            (0.0 if o <= 4.0 * t else o - t) if t > 0 else o
            for o, t in zip(resid_l, total, strict=True)
        ]
        for n in chains:
            use = [m for m in matched_on[n] if good0[m[1]]]
            if conf_l[n] >= min_confidence and use:
                report(n, conf_l[n], use)
    # Peaks each candidate accounts for (within its ×4 window) that still hold area after
    # the background chains' claims.
    left = [r >= t for r, t in zip(resid_l, two_pu, strict=True)]
    others = _superset_first(
        others,
        {n: {p for p in accounted.get(n, ()) if left[p]} for n in others},
        conf_l,
        psig_l,
        min_confidence,
    )
    # Claims only take area away. Each nuclide's (confidence, a) is taken at the residual
    # areas last scored; a rescoring (when a peak a nuclide uses lost area since) scores the
    # nuclides still to come only when they are reached: each score depends on its own
    # nuclide and the residual areas alone.
    at_scored = {n: (conf_l[n], act_l[n]) for n in nucs}
    norm_l, ln_r_l = table.is_norm, table.response_l
    within = [-1] * n_nuc if lib.within_ambient is None else lib.within_ambient.tolist()

    def rescored(n: int) -> tuple[float, float]:
        got = at_scored.get(n)
        if got is None:
            got = at_scored[n] = score_one(n, scored_l, good_s, rw_s) if n in cells else (0.0, 0.0)
        return got

    for n in others:
        c_n, a_n = rescored(n)
        # Claims only take area away, so a hypothesis already below the threshold stays there.
        if c_n < min_confidence:
            continue
        use = [m for m in matched_on.get(n, ()) if good_s[m[1]]]
        # Rescore only when a peak this nuclide uses lost area since the last scoring, and
        # more than a tenth of its uncertainty (the background chains predict a few counts
        # on many peaks, e.g. Bi-214 665 keV under Cs-137: that changes no score).
        if resid_l is not scored_l and any(
            scored_l[p] - resid_l[p] > 0.1 * pu_l[p] for _, p in use
        ):
            scored_l = resid_l
            good_s = [av and x >= t for av, x, t in zip(avail_l, scored_l, two_pu, strict=True)]
            rw_s = [x * w for x, w in zip(scored_l, inv_pu2, strict=True)]
            at_scored = {}
            c_n, a_n = rescored(n)
            use = [m for m in matched_on.get(n, ()) if good_s[m[1]]]
        # A source seen only on peaks that strong NORM lines explain just as well is half
        # as credible: background alone must not make a threat.
        if not norm_l[n] and use and all(norm_peak[p] for _, p in use):
            c_n *= 0.5
        if c_n < min_confidence:
            continue
        # A nuclide inside an ambient chain (Th-228 in Th-232) is that chain's lines alone:
        # only a chain clearly contradicted (its other lines missing where it predicts them)
        # leaves it as the answer, not a background whose chain merely scores a bit lower.
        m = within[n]
        if m >= 0 and conf_l[m] >= _WITHIN_CHAIN_RATIO * conf_l[n]:
            continue
        # Claim the peaks: a peak whose area agrees with a·r (within the ×4 the crude
        # efficiency allows) is fully explained; a larger one keeps the excess.
        r_p: dict[int, float] = {}
        for li, p in use:
            r_p[p] = r_p.get(p, 0.0) + ln_r_l[li]
        resid_l = list(resid_l)
        for i, r_i in r_p.items():
            pred = a_n * r_i
            claimed = r_i > 0 and resid_l[i] <= 4.0 * pred
            resid_l[i] = 0.0 if claimed else max(resid_l[i] - pred, 0.0)
        report(n, c_n, use)
    tie_of = _ties(accepted_n, nucs, accounted, conf_l, table.is_norm)
    accepted = [
        dataclasses.replace(m, ties=tuple(lib.names[k] for k in tie_of[n])) if tie_of[n] else m
        for m, n in zip(accepted, accepted_n, strict=True)
    ]
    # By confidence as reported (two decimals); at equal confidence a source before NORM.
    accepted.sort(key=lambda m: (-round(m.confidence, 2), m.is_norm))
    return Identification(accepted, out_labels)
