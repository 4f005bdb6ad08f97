"""Isotope identification from fitted peaks against the packaged line table.

For every nuclide, lines inside the usable energy range get an expected relative response
r = intensity × efficiency(E) (the detector preset's curve). A fitted peak within tolerance of
a line is a match. From the matched peaks a least-squares activity scale a (net counts per
unit response) follows; a line that was *not* seen although a·r exceeds the Currie detection
limit at its energy is a *missed* line and costs the nuclide its share of the response
(fully once a·r reaches the limit; x-rays and lines below 80 keV, which encapsulations
absorb, cost nothing or little). The confidence in [0, 1] is

    explained² × evidence × kind factor,

with explained = matched response (discounted when a peak's area disagrees with a·r by more
than ×4) over matched + missed response, evidence = 1 − exp(−(S/6)²) for the combined
significance S of the matched peaks, and the kind factor down-weighting nuclides seen only
through 511 keV (any β+ emitter or pair production) or only through x-rays.

Peaks are explained greedily: NORM hypotheses (K-40, Ra-226 and Th-232 chains) first, then
the rest by confidence; an accepted nuclide subtracts its expected area a·r from each peak it
uses, so background alone never leaves area for a threat nuclide, while a real source on top
of background still does. Before that, CdTe (or other crystal) x-ray escape peaks, random and
cascade sum peaks are labelled and withheld from matching; 511 keV and environmental lines
(Pb x-rays, Ge(n,n')) are labelled.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from shared.spectra.currie import currie_arrays
from shared.spectra.fit import FittedPeak
from shared.spectra.library import NORM_CATEGORIES, LineLibrary, load_library
from shared.spectra.model import EnergyCalibration, ResolutionModel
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

    @property
    def is_norm(self) -> bool:
        return self.category in NORM_CATEGORIES

    def to_dict(self) -> dict[str, object]:
        return {
            "name": self.name,
            "confidence": round(self.confidence, 3),
            "lines_keV": list(self.lines_keV),
            "category": self.category,
            "norm": self.is_norm,
        }


@dataclass(frozen=True)
class Identification:
    nuclides: list[NuclideMatch]
    peak_labels: list[str | None]  # per input peak: "escape", "sum", "annihilation", ... or None


def _nearest(sorted_e: np.ndarray, e: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Index of the nearest element of ``sorted_e`` to each ``e`` and the distance."""
    if sorted_e.size == 0:
        return np.full(e.shape, -1), np.full(e.shape, np.inf)
    i = np.clip(np.searchsorted(sorted_e, e), 1, max(sorted_e.size - 1, 1))
    if sorted_e.size == 1:
        i = np.zeros(e.shape, dtype=int)
        return i, np.abs(sorted_e[i] - e)
    left, right = sorted_e[i - 1], sorted_e[i]
    pick = np.where(np.abs(e - left) <= np.abs(right - e), i - 1, i)
    return pick, np.abs(sorted_e[pick] - e)


def identify(
    peaks: Sequence[FittedPeak],
    counts: np.ndarray,
    calibration: EnergyCalibration,
    resolution: ResolutionModel,
    preset: DetectorPreset,
    *,
    library: LineLibrary | None = None,
    calibration_tolerance: float = 0.0015,
    min_confidence: float = 0.25,
    energy_min_keV: float = 20.0,
) -> Identification:
    """Identify nuclides in fitted ``peaks`` of the spectrum ``counts``.

    ``calibration_tolerance`` is the relative energy error to allow on top of half a FWHM
    (larger when the calibration was estimated).
    """
    lib = library or load_library()
    n_ch = counts.size
    order = np.argsort([p.energy_keV for p in peaks])
    peaks = [peaks[i] for i in order]
    n_pk = len(peaks)
    pe = np.array([p.energy_keV for p in peaks])
    pa = np.array([p.net_area for p in peaks])
    pu = np.array([max(p.net_area_unc, 1e-9) for p in peaks])
    pe_unc = np.array([p.energy_unc_keV for p in peaks])
    labels: list[str | None] = [None] * n_pk
    avail = np.ones(n_pk, dtype=bool)

    def tol(e: np.ndarray, extra: np.ndarray | float = 0.0) -> np.ndarray:
        f = resolution.fwhm_keV(e)
        return np.minimum(0.5 * f + calibration_tolerance * e, 1.5 * f) + 2.0 * extra

    if n_pk:
        # Escape peaks: a much larger peak one x-ray energy above.
        for d in preset.escape_keV:
            j, dist = _nearest(pe, pe + d)
            hit = (dist <= tol(pe + d, pe_unc)) & (pa[j] >= 3.0 * pa) & (j != np.arange(n_pk))
            for i in np.flatnonzero(hit & avail):
                labels[i] = f"escape ({d:g} keV below {pe[j[i]]:.1f})"
                avail[i] = False
        # Sum peaks of two strong peaks (random or cascade coincidence): labelled only, since
        # a weak real line (e.g. Bi-214 609 keV under Ba-133's 303 + 303) can sit there too.
        strong = np.flatnonzero(np.array([p.significance for p in peaks]) >= 10.0)
        for a_i in strong:
            for b_i in strong[strong >= a_i]:
                es = pe[a_i] + pe[b_i]
                j, dist = _nearest(pe, np.array([es]))
                if j[0] >= 0 and dist[0] <= tol(np.array([es]))[0]:
                    k = int(j[0])
                    if k not in (a_i, b_i) and pa[k] < 0.05 * min(pa[a_i], pa[b_i]) and avail[k]:
                        labels[k] = f"sum ({pe[a_i]:.1f} + {pe[b_i]:.1f})?"
        j, dist = _nearest(lib.background_keV, pe)
        for i in np.flatnonzero(dist <= tol(pe, pe_unc)):
            hpge_only = "(HPGe)" in lib.background_label[j[i]]
            if labels[i] is None and (preset.name == "hpge" or not hpge_only):
                labels[i] = lib.background_label[j[i]]

    # Usable energy range: above the LLD knee, below the last channel.
    e_lo = max(
        energy_min_keV, float(calibration.energy(0.0)) + 2.0 * float(resolution.fwhm_keV(50))
    )
    e_hi = float(calibration.energy(float(n_ch))) - float(resolution.fwhm_keV(3000.0))
    sel = (lib.line_energy_keV >= e_lo) & (lib.line_energy_keV <= e_hi)
    ln_e = lib.line_energy_keV[sel]
    ln_nuc = lib.line_nuclide[sel]
    ln_kind = lib.line_kind[sel]
    # X-rays are weighted down: housings and shields absorb them, so their yield is unreliable.
    ln_r = lib.line_intensity[sel] * preset.efficiency(ln_e) * np.where(ln_kind == "x", 0.3, 1.0)
    ln_f = resolution.fwhm_keV(ln_e)
    n_nuc = len(lib.names)
    if ln_e.size == 0 or n_pk == 0:
        return Identification([], labels)
    ld = currie_arrays(counts, calibration, ln_e, ln_f)["L_D_area"]
    # Missing x-rays prove nothing (encapsulation, housings and the LLD eat them), and
    # missing low-energy gammas little: they are evidence when seen, penalties only weakly.
    miss_weight = np.where(ln_kind == "x", 0.0, np.where(ln_e < 80.0, 0.3, 1.0))
    mp, dist = _nearest(pe, ln_e)
    matched = dist <= tol(ln_e, pe_unc[mp])
    near = dist <= 1.5 * ln_f
    mp_safe = np.where(matched, mp, 0)
    # The 511 keV peak is annihilation radiation: only annihilation "lines" may use it.
    ann_peak = np.abs(pe - 511.0) <= tol(np.full(n_pk, 511.0), pe_unc)
    matched &= ~(ann_peak[mp_safe] & (ln_kind != "a"))

    def score(resid: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        good_pk = avail & (resid >= 2.0 * pu)
        usable = matched & good_pk[mp_safe]
        neutral = matched & ~usable
        flat = ln_nuc[usable] * n_pk + mp_safe[usable]
        r_np = np.bincount(flat, ln_r[usable], n_nuc * n_pk).reshape(n_nuc, n_pk)
        w = resid / pu**2
        den = (r_np**2 / pu**2).sum(axis=1)
        a = np.where(den > 0, (r_np * w).sum(axis=1) / np.where(den > 0, den, 1.0), 0.0)
        pred = a[:, None] * r_np
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = np.where(pred > 0, resid / pred, 0.0)
            agree = np.where(ratio > 0, np.minimum(ratio, 1.0 / np.maximum(ratio, 1e-12)), 0.0)
        credit = (r_np * np.clip(4.0 * agree, 0.0, 1.0)).sum(axis=1)
        missing = ~matched & ~near & ~neutral
        expected = a[ln_nuc] * ln_r
        # Full penalty once the expected area reaches the detection limit, none below half.
        ramp = np.clip(2.0 * expected / np.maximum(ld, 1.0) - 1.0, 0.0, 1.0)
        m = np.where(missing, ln_r * miss_weight * ramp, 0.0)
        m_sum = np.bincount(ln_nuc, m, n_nuc)
        total = r_np.sum(axis=1) + m_sum
        explained = np.where(total > 0, credit / np.where(total > 0, total, 1.0), 0.0)
        s2 = ((r_np > 0) * (resid**2 / pu**2)).sum(axis=1)
        evidence = 1.0 - np.exp(-s2 / 36.0)
        n_g = np.bincount(ln_nuc[usable & (ln_kind == "g")], minlength=n_nuc)
        n_x = np.bincount(ln_nuc[usable & (ln_kind == "x")], minlength=n_nuc)
        # 511 keV alone is also pair production and cosmic background: only a very strong one
        # lends weight to a beta+ emitter.
        f_ann = 0.2 + 0.3 * np.clip((np.sqrt(s2) - 20.0) / 40.0, 0.0, 1.0)
        factor = np.where(n_g > 0, 1.0, np.where(n_x > 0, 0.5, f_ann))
        return explained**2 * evidence * factor, a, usable

    resid = np.maximum(pa.copy(), 0.0)
    conf0, _, usable0 = score(resid)
    is_norm = np.array([c in NORM_CATEGORIES for c in lib.category])
    # Order: hypotheses that explain more peaks first, so Ba-133 (eight peaks) claims the
    # 81 keV peak before Xe-133 (that peak alone) can.
    pairs = np.unique(ln_nuc[usable0] * n_pk + mp_safe[usable0])
    n_peaks = np.bincount(pairs // n_pk, minlength=n_nuc)
    rank = conf0 * (1.0 + 0.25 * n_peaks)
    cand = [i for i in np.argsort(-rank) if conf0[i] >= 0.5 * min_confidence]
    cand = [i for i in cand if is_norm[i]] + [i for i in cand if not is_norm[i]]
    accepted: list[NuclideMatch] = []
    for n in cand:
        conf, a, usable = score(resid)
        if conf[n] < min_confidence:
            continue
        use = usable & (ln_nuc == n)
        pk_idx = np.unique(mp_safe[use])
        # Claim the peaks: a peak whose area agrees with a·r (within the ×4 the crude
        # efficiency allows) is fully explained; a larger one keeps the excess.
        r_p = np.bincount(mp_safe[use], ln_r[use], n_pk)
        pred = a[n] * r_p
        claimed = (r_p > 0) & (resid <= 4.0 * pred)
        resid = np.where(claimed, 0.0, np.maximum(resid - pred, 0.0))
        accepted.append(
            NuclideMatch(
                name=lib.names[n],
                display=lib.display[n],
                category=lib.category[n],
                confidence=float(conf[n]),
                lines_keV=tuple(float(e) for e in np.sort(ln_e[use])),
                peaks_keV=tuple(round(float(pe[i]), 2) for i in pk_idx),
            )
        )
    # By confidence; at equal (rounded) confidence a source before the NORM background.
    accepted.sort(key=lambda m: (-round(m.confidence, 3), m.is_norm))
    out_labels: list[str | None] = [None] * n_pk
    for k, i in enumerate(order):
        out_labels[i] = labels[k]
    return Identification(accepted, out_labels)
