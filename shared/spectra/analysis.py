"""One call from counts to peaks and nuclides: resolution, search, fit, identification.

Resolution, in order of precedence: an explicit FWHM at 662 keV (scales the preset's shape),
an explicit detector preset, the spectrum's own model (file or device), and otherwise an
estimate from the spectrum's clear peaks (see ``estimate_resolution``).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from shared.spectra.autocal import auto_calibrate
from shared.spectra.fit import FittedPeak, cumulative, fit_peaks, fit_peaks_cum
from shared.spectra.identify import Identification, NuclideMatch, identify
from shared.spectra.library import LineLibrary
from shared.spectra.model import EnergyCalibration, ResolutionModel, Spectrum
from shared.spectra.presets import DetectorPreset, get_preset, preset_for_kind
from shared.spectra.search import BandPlan, Candidates, band_plan, search_channels, search_floor
from shared.spectra.units import sigma_from_fwhm

__all__ = [
    "Analysis",
    "analyze",
    "band_plan_for",
    "estimate_resolution",
    "fwhm_channels",
    "search_peaks",
]

_TRIAL_REL_662 = (0.0015, 0.003, 0.006, 0.012, 0.02, 0.035, 0.06, 0.09)
_TRIAL_SCALES = (0.5, 0.63, 0.8, 1.0, 1.26, 1.6, 2.0)  # × a known kind's FWHM


@dataclass(frozen=True)
class Analysis:
    """Result of ``analyze``; ``to_dict`` is the CLI's JSON line without the path."""

    live_time_s: float
    peaks: list[FittedPeak]
    nuclides: list[NuclideMatch]
    peak_labels: list[str | None]
    calibration: EnergyCalibration
    calibration_source: str
    resolution: ResolutionModel
    resolution_source: str
    detector: str

    def to_dict(self) -> dict[str, object]:
        peaks = []
        for p, label in zip(self.peaks, self.peak_labels, strict=True):
            d = p.to_dict()
            if label:
                d["label"] = label
            peaks.append(d)
        return {
            "live_time_s": self.live_time_s,
            "peaks": peaks,
            "nuclides": [n.to_dict() for n in self.nuclides],
            "detector": self.detector,
            "fwhm_662_keV": round(float(self.resolution.fwhm_keV(661.7)), 3),
            "resolution_source": self.resolution_source,
            "calibration_keV": [float(c) for c in self.calibration.coeffs],
            "calibration_source": self.calibration_source,
        }


def fwhm_channels(
    n_channels: int, calibration: EnergyCalibration, resolution: ResolutionModel
) -> np.ndarray:
    """Expected FWHM in channels at every channel."""
    x = np.arange(n_channels) + 0.5
    slope = np.maximum(calibration.slope(x), 1e-9)
    return resolution.fwhm_keV(calibration.energy(x)) / slope


@lru_cache(maxsize=16)
def band_plan_for(
    n_channels: int, calibration: EnergyCalibration, resolution: ResolutionModel
) -> BandPlan:
    """The search's bands and kernels for one calibration and resolution, built once: onboard
    they stay the same from one spectrum to the next (≈ 0.13 MB each)."""
    return band_plan(fwhm_channels(n_channels, calibration, resolution))


def search_peaks(
    spectrum: Spectrum,
    resolution: ResolutionModel | None = None,
    *,
    threshold: float = 3.0,
) -> Candidates:
    """Mariscotti search with the box width following FWHM(E)."""
    cal = spectrum.calibration
    res = resolution or spectrum.resolution
    if cal is None or res is None:
        raise ValueError("search_peaks needs a calibrated spectrum and a resolution model")
    plan = band_plan_for(spectrum.n_channels, cal, res)
    return search_channels(spectrum.counts, plan.fwhm_ch, threshold=threshold, plan=plan)


def _trial_model(rel_662: float) -> ResolutionModel:
    f = rel_662 * 661.7
    a = (0.35 * f) ** 2
    return ResolutionModel(a, (f * f - a) / 661.7)


def fit_resolution(peaks: list[FittedPeak], fallback: ResolutionModel) -> ResolutionModel:
    """FWHM² = a + b·E through clean peaks (weighted by significance), else a rescale."""
    clean = [p for p in peaks if p.significance >= 8.0 and p.multiplet == 1 and p.chi2_per_dof < 4]
    if not clean:
        return fallback
    e = np.array([p.energy_keV for p in clean])
    f2 = np.array([p.fwhm_keV for p in clean]) ** 2
    w = np.array([min(p.significance, 100.0) for p in clean])
    if len(clean) >= 3 and np.ptp(e) > 0.3 * e.max():
        a_mat = np.stack([np.ones_like(e), e], axis=1) * w[:, None]
        (a, b), *_ = np.linalg.lstsq(a_mat, f2 * w, rcond=None)
        if a >= 0 and b > 0:
            return ResolutionModel(float(a), float(b))
    ratio = float(np.median(np.sqrt(f2) / fallback.fwhm_keV(e)))
    return fallback.scaled_to(float(fallback.fwhm_keV(661.7)) * ratio)


def estimate_resolution(
    counts: np.ndarray, calibration: EnergyCalibration, shape: ResolutionModel | None = None
) -> ResolutionModel | None:
    """Resolution from the spectrum itself, or None when it has no clear peak.

    Search and fit (widths free within 0.5–2×) with a ladder of trial resolutions: the
    detector kind's ``shape`` scaled 0.5–2× when the file names the kind, else a generic
    ladder of 0.15 %–9 % at 662 keV. The Mariscotti significance keeps growing for filters
    wider than the peaks, so it cannot pick the trial; self-consistency does: keep the trial
    whose clean peaks (significance ≥ 8, single, χ²/dof < 4) come out closest to the width it
    assumed, fit FWHM² = a + b·E through them, and repeat the search and fit once with it.
    With fewer than three clean peaks the trial is only rescaled, so its shape matters: the
    generic one (a third of the FWHM at 662 keV as a constant term) made NaI 30 keV wide at
    100 keV (13 in truth) when K-40 was its one clean peak, and lost In-111.
    """
    if shape is None:
        trials = [_trial_model(rel) for rel in _TRIAL_REL_662]
    else:
        f_662 = float(shape.fwhm_keV(661.7))
        trials = [shape.scaled_to(k * f_662) for k in _TRIAL_SCALES]
    best: tuple[float, int, ResolutionModel, list[FittedPeak]] | None = None
    for model in trials:
        peaks = _clean_peaks(counts, calibration, model)
        if not peaks:
            continue
        e = np.array([p.energy_keV for p in peaks])
        ratio = np.array([p.fwhm_keV for p in peaks]) / model.fwhm_keV(e)
        miss = abs(float(np.log(np.median(ratio))))
        if best is None or (miss, -len(peaks)) < (best[0], -best[1]):
            best = (miss, len(peaks), model, peaks)
    if best is None:
        return None
    _, _, model, peaks = best
    model = fit_resolution(peaks, model)
    peaks = _clean_peaks(counts, calibration, model)
    return fit_resolution(peaks, model) if peaks else model


def _clean_peaks(
    counts: np.ndarray, calibration: EnergyCalibration, model: ResolutionModel
) -> list[FittedPeak]:
    plan = band_plan_for(counts.size, calibration, model)
    cand = search_channels(
        counts, plan.fwhm_ch, threshold=4.0, allow_doublet_lobes=False, plan=plan
    )
    peaks = fit_peaks(counts, cand, calibration, min_significance=8.0)
    return [p for p in peaks if p.multiplet == 1 and p.chi2_per_dof < 4.0]


def residual_pass(
    counts: np.ndarray,
    cum: np.ndarray,
    cand: Candidates,
    peaks: list[FittedPeak],
    calibration: EnergyCalibration,
    plan: BandPlan,
    threshold: float,
    min_significance: float,
    free_width: bool,
) -> list[FittedPeak]:
    """Look again where the fit is poor: a weak peak on the shoulder of a strong one.

    The Mariscotti lobes of two peaks 1.5–2 FWHM apart merge when one is much weaker, so
    the search sees one. Where a region fits badly (χ²/dof > 2), search the residual
    spectrum (fitted Gaussians subtracted, variance still that of the counts) and refit with
    the new candidates. Costs nothing when every region fits.
    """
    bad = [p for p in peaks if p.chi2_per_dof > 2.0]
    if not bad:
        return peaks
    n = counts.size
    model = np.zeros(n)
    for p in peaks:
        sigma = sigma_from_fwhm(p.fwhm_ch)
        lo, hi = (
            max(int(p.centroid_ch - 4 * p.fwhm_ch), 0),
            min(int(p.centroid_ch + 4 * p.fwhm_ch) + 1, n),
        )
        xs = np.arange(lo, hi)
        model[lo:hi] += p.height * np.exp(-0.5 * ((xs - p.centroid_ch) / sigma) ** 2)
    extra = search_channels(
        counts - model, plan.fwhm_ch, threshold=threshold, variance=counts, plan=plan
    )
    old = cand.centroid_ch
    keep = []
    for i, c in enumerate(extra.centroid_ch):
        in_bad = any(abs(c - p.centroid_ch) <= 2.5 * p.fwhm_ch for p in bad)
        is_new = old.size == 0 or np.min(np.abs(old - c)) > 0.5 * extra.fwhm_ch[i]
        if in_bad and is_new:
            keep.append(i)
    if not keep:
        return peaks
    k = np.array(keep)
    merged = Candidates(
        np.concatenate((cand.index, extra.index[k])),
        np.concatenate((cand.centroid_ch, extra.centroid_ch[k])),
        np.concatenate((cand.significance, extra.significance[k])),
        np.concatenate((cand.fwhm_ch, extra.fwhm_ch[k])),
    )
    refit = fit_peaks_cum(
        counts, cum, merged, calibration, min_significance=min_significance, free_width=free_width
    )
    # The refit is kept only when it keeps every strong peak of the first pass with at least
    # half its significance: a new candidate can make a multiplet degenerate (U-235
    # 185.7 keV in CsI: ±10⁴ areas, the 19σ peak dropped; Ba-133 356 keV in NaI beside a
    # 384 keV candidate held at its bound: 29σ → 4σ), which is worse than the poor fit it
    # was to mend.
    for p in peaks:
        if p.significance >= _KEEP_SIGNIFICANCE and not any(
            abs(q.centroid_ch - p.centroid_ch) <= 0.5 * p.fwhm_ch
            and q.significance >= 0.5 * p.significance
            for q in refit
        ):
            return peaks
    return refit


_KEEP_SIGNIFICANCE = 10.0


def analyze(
    spectrum: Spectrum,
    detector: str | DetectorPreset | None = None,
    *,
    fwhm_662_keV: float | None = None,
    threshold: float = 3.0,
    min_significance: float = 3.5,
    min_confidence: float = 0.4,
    library: LineLibrary | None = None,
) -> Analysis:
    """Search, fit and identify one spectrum.

    ``detector`` is a preset name ("czt", "clyc", "nai", "csi", "labr3", "hpge") or a preset;
    without it the file's detector kind picks one (CZT when unknown). A spectrum without an
    energy calibration is calibrated from its own peaks (``auto_calibrate``).
    """
    explicit = get_preset(detector) if isinstance(detector, str) else detector
    of_kind = preset_for_kind(spectrum.detector_kind)
    preset = explicit or of_kind or get_preset("czt")
    counts = spectrum.counts
    cal_tol = 0.0015
    if spectrum.calibration is not None:
        cal, cal_src = spectrum.calibration, "file"
    else:
        guess = preset.resolution.scaled_to(fwhm_662_keV) if fwhm_662_keV else preset.resolution
        cal = auto_calibrate(counts, guess)
        cal_src, cal_tol = "auto (peaks matched to common lines)", 0.02
    if fwhm_662_keV is not None:
        res, res_src = preset.resolution.scaled_to(fwhm_662_keV), "fwhm_662"
    elif explicit is not None:
        res, res_src = explicit.resolution, f"preset {explicit.name}"
    elif spectrum.resolution is not None:
        res, res_src = spectrum.resolution, "file"
    else:
        est = estimate_resolution(counts, cal, of_kind.resolution if of_kind else None)
        res, res_src = (est, "estimated") if est else (preset.resolution, f"preset {preset.name}")
    plan = band_plan_for(counts.size, cal, res)
    floor_ch = search_floor(counts, plan.fwhm_ch)
    cand = search_channels(counts, plan.fwhm_ch, threshold=threshold, floor=floor_ch, plan=plan)
    free = res_src in ("estimated", "file") or explicit is None
    cum = cumulative(counts)
    peaks = fit_peaks_cum(
        counts, cum, cand, cal, min_significance=min_significance, free_width=free
    )
    peaks = residual_pass(counts, cum, cand, peaks, cal, plan, threshold, min_significance, free)
    ident: Identification = identify(
        peaks,
        counts,
        cal,
        res,
        preset,
        library=library,
        calibration_tolerance=cal_tol,
        min_confidence=min_confidence,
        energy_min_keV=max(20.0, float(cal.energy(float(floor_ch)))),
        cumulative_counts=cum,
    )
    return Analysis(
        live_time_s=spectrum.live_time_s,
        peaks=peaks,
        nuclides=ident.nuclides,
        peak_labels=ident.peak_labels,
        calibration=cal,
        calibration_source=cal_src,
        resolution=res,
        resolution_source=res_src,
        detector=preset.name,
    )
