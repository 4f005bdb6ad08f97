"""Currie decision threshold and detection limit (L. A. Currie, Anal. Chem. 40 (1968) 586).

For a region of interest (ROI) around an energy with no fitted peak, the background under it
is estimated from two flanking windows. With B the estimated background counts in the ROI
and n_roi/n_side the channel ratio, the standard deviation of the net counts when there is no
peak is σ0 = √(B·(1 + n_roi/n_side)); the decision threshold is L_C = k_α·σ0 and the
detection limit L_D = k_β² + 2·L_C (for k_α = k_β, the usual 1.645 at 5 %/5 %). Everything is
vectorized over energies with cumulative sums, so asking for the limit at every library line
costs a few array operations.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from statistics import NormalDist

import numpy as np

from shared.spectra.model import EnergyCalibration

__all__ = [
    "CurrieResult",
    "currie_arrays",
    "currie_geometry",
    "currie_limits",
    "currie_net_and_ld",
]


@dataclass(frozen=True)
class CurrieResult:
    """The answer to "is there a peak at E here, and if not, how big could it be?"."""

    energy_keV: float
    roi_keV: tuple[float, float]
    gross_counts: float
    background_counts: float
    net_counts: float
    net_counts_unc: float
    critical_level: float  # L_C, net counts in the ROI
    detection_limit: float  # L_D, net counts in the ROI
    detection_limit_area: float  # L_D as a full-peak net area (ROI holds part of a Gaussian)
    detection_limit_cps: float  # detection_limit_area per second of live time (nan if none)
    detected: bool  # net > L_C

    def to_dict(self) -> dict[str, float | bool | list[float]]:
        return {
            "energy_keV": self.energy_keV,
            "roi_keV": list(self.roi_keV),
            "gross_counts": self.gross_counts,
            "background_counts": round(self.background_counts, 2),
            "net_counts": round(self.net_counts, 2),
            "net_counts_unc": round(self.net_counts_unc, 2),
            "L_C": round(self.critical_level, 2),
            "L_D": round(self.detection_limit, 2),
            "L_D_area": round(self.detection_limit_area, 2),
            "L_D_cps": self.detection_limit_cps,
            "detected": self.detected,
        }


@lru_cache(maxsize=16)
def _k(p: float) -> float:
    """One-sided standard-normal quantile k_p (1.645 for p = 0.05)."""
    return NormalDist().inv_cdf(1.0 - p)


def currie_geometry(
    calibration: EnergyCalibration,
    n_channels: int,
    energy_keV: np.ndarray,
    fwhm_keV: np.ndarray,
    *,
    roi_fwhm: float = 1.2,
    side_fwhm: float = 1.5,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The channel windows of the Currie limits at many energies, without the counts.

    Returns ``roi`` (4, m) ints — ROI lo, left side-window lo, ROI hi (exclusive), right
    side-window hi — and per energy the ROI width ``n_roi``, the side windows' total width
    ``n_sides`` and 1 + n_roi/n_sides, as floats. They depend on the calibration and the
    resolution only, so identification computes them once per detector setup.
    """
    n = n_channels
    e = np.atleast_1d(np.asarray(energy_keV, dtype=float))
    f = np.broadcast_to(np.asarray(fwhm_keV, dtype=float), e.shape)
    half = 0.5 * roi_fwhm * f
    x_lo = calibration.channel(e - half, n)
    x_hi = calibration.channel(e + half, n)
    lo = np.minimum(np.maximum(np.rint(x_lo), 0), n - 1).astype(int)
    hi = np.minimum(np.maximum(np.rint(x_hi), lo + 1), n).astype(int)
    per_keV = (x_hi - x_lo) / np.maximum(2.0 * half, 1e-12)  # channels per keV there
    n_side = np.maximum(np.rint(side_fwhm * f * per_keV), 1).astype(int)
    l_lo = np.maximum(lo - n_side, 0)
    r_hi = np.minimum(hi + n_side, n)
    n_sides = np.maximum((lo - l_lo) + (r_hi - hi), 1).astype(float)
    n_roi = (hi - lo).astype(float)
    return np.stack((lo, l_lo, hi, r_hi)), n_roi, n_sides, 1.0 + n_roi / n_sides


def currie_net_and_ld(
    cum: np.ndarray,
    roi: np.ndarray,
    n_roi: np.ndarray,
    n_sides: np.ndarray,
    one_plus: np.ndarray,
    *,
    roi_fwhm: float = 1.2,
    alpha: float = 0.05,
    beta: float = 0.05,
    model_at: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Per window from ``currie_geometry``: the net ROI counts (gross less the side-window
    background) and L_D, both as full-peak areas (÷ the ROI's share of a Gaussian), from
    one read of ``cum``. ``model_at``, when given, is what to take from ``cum[roi]`` for
    the net counts (e.g. the fitted peaks' cumulative counts there, so that a neighbour's
    peak in a side window does not pass for background); L_D always comes from ``cum``."""
    at = cum[roi]
    sides = (at[0] - at[1]) + (at[3] - at[2])
    bkg = sides * n_roi / n_sides
    k_a, k_b = _k(alpha), _k(beta)
    sigma0 = np.sqrt(np.maximum(bkg, 0.0) * one_plus)
    f = _roi_fraction(roi_fwhm)
    ld = (k_b**2 + (k_a + k_b) * sigma0) / f
    if model_at is not None:
        at = at - model_at
        bkg = ((at[0] - at[1]) + (at[3] - at[2])) * n_roi / n_sides
    return ((at[2] - at[0]) - bkg) / f, ld


@lru_cache(maxsize=16)
def _roi_fraction(roi_fwhm: float) -> float:
    """Fraction of a Gaussian's area within ±roi_fwhm/2 FWHM of its centre."""
    return math.erf(0.5 * roi_fwhm * math.sqrt(math.log(2.0)))


def currie_arrays(
    counts: np.ndarray,
    calibration: EnergyCalibration,
    energy_keV: np.ndarray,
    fwhm_keV: np.ndarray,
    *,
    roi_fwhm: float = 1.2,
    side_fwhm: float = 1.5,
    alpha: float = 0.05,
    beta: float = 0.05,
) -> dict[str, np.ndarray]:
    """Vectorized Currie limits at many energies (ROI width ``roi_fwhm``·FWHM, centred)."""
    counts = np.asarray(counts, dtype=float)
    roi, n_roi, n_sides, one_plus = currie_geometry(
        calibration, counts.size, energy_keV, fwhm_keV, roi_fwhm=roi_fwhm, side_fwhm=side_fwhm
    )
    lo, l_lo, hi, r_hi = roi
    cum = np.concatenate(([0.0], np.cumsum(counts)))
    sides = (cum[lo] - cum[l_lo]) + (cum[r_hi] - cum[hi])
    gross = cum[hi] - cum[lo]
    bkg = sides * n_roi / n_sides
    k_a, k_b = _k(alpha), _k(beta)
    sigma0 = np.sqrt(np.maximum(bkg, 0.0) * one_plus)
    l_c = k_a * sigma0
    l_d = k_b**2 + (k_a + k_b) * sigma0  # = k² + 2·L_C when k_α = k_β
    net = gross - bkg
    return {
        "lo": lo,
        "hi": hi,
        "gross": gross,
        "background": bkg,
        "net": net,
        "net_unc": np.sqrt(np.maximum(gross, 0.0) + bkg * n_roi / n_sides),
        "L_C": l_c,
        "L_D": l_d,
        "L_D_area": l_d / _roi_fraction(roi_fwhm),
    }


def currie_limits(
    counts: np.ndarray,
    calibration: EnergyCalibration,
    energy_keV: float,
    fwhm_keV: float,
    *,
    live_time_s: float | None = None,
    roi_fwhm: float = 1.2,
    roi_keV: tuple[float, float] | None = None,
    alpha: float = 0.05,
    beta: float = 0.05,
) -> CurrieResult:
    """Decision threshold and detection limit for a peak at ``energy_keV``.

    The ROI is ``roi_fwhm``·FWHM wide and centred on the energy, or exactly ``roi_keV``
    (lo, hi) when given (then ``energy_keV`` only labels the result). Usage for "is there
    Cs-137 here, else what is L_D": ``currie_limits(sp.counts, analysis.calibration, 661.7,
    float(analysis.resolution.fwhm_keV(661.7)), live_time_s=sp.live_time_s)``.
    """
    if not (np.isfinite(energy_keV) and np.isfinite(fwhm_keV) and fwhm_keV > 0):
        raise ValueError(f"need a finite energy and positive FWHM, got {energy_keV}, {fwhm_keV}")
    label_keV = energy_keV
    if roi_keV is not None:
        lo_keV, hi_keV = (float(v) for v in roi_keV)
        if not (np.isfinite(lo_keV) and np.isfinite(hi_keV) and hi_keV > lo_keV):
            raise ValueError(f"ROI must be finite with hi > lo, got {roi_keV}")
        energy_keV = 0.5 * (lo_keV + hi_keV)
        roi_fwhm = (hi_keV - lo_keV) / fwhm_keV
    r = currie_arrays(
        counts,
        calibration,
        np.array([energy_keV]),
        np.array([fwhm_keV]),
        roi_fwhm=roi_fwhm,
        alpha=alpha,
        beta=beta,
    )
    edges = calibration.energy(np.array([r["lo"][0], r["hi"][0]], dtype=float))
    ld_area = float(r["L_D_area"][0])
    cps = ld_area / live_time_s if live_time_s else float("nan")
    return CurrieResult(
        energy_keV=float(label_keV),
        roi_keV=(round(float(edges[0]), 3), round(float(edges[1]), 3)),
        gross_counts=float(r["gross"][0]),
        background_counts=float(r["background"][0]),
        net_counts=float(r["net"][0]),
        net_counts_unc=float(r["net_unc"][0]),
        critical_level=float(r["L_C"][0]),
        detection_limit=float(r["L_D"][0]),
        detection_limit_area=ld_area,
        detection_limit_cps=cps,
        detected=bool(r["net"][0] > r["L_C"][0]),
    )
