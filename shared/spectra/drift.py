"""Energy-gain drift from background lines (K-40 1460.8, Bi-214 609.3, Tl-208 2614.5 keV).

Scintillator and CZT gains drift with temperature by a few tenths of a percent per kelvin.
The lines of the natural background are always there, so the ratio of their true to their
observed energies is a gain correction: E_true = gain·E_observed + offset (offset only when two
or more lines are seen). ``estimate_gain`` is the pure estimator on one spectrum;
``GainDriftTracker`` accumulates a sliding window of live time so that a service fed with
few-second spectra still gets enough counts in the weak background lines.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from shared.spectra.fit import fit_peaks
from shared.spectra.model import ResolutionModel, Spectrum
from shared.spectra.search import search_channels

__all__ = ["BACKGROUND_LINES_KEV", "GainCorrection", "GainDriftTracker", "estimate_gain"]

BACKGROUND_LINES_KEV = (609.3, 1460.8, 2614.5)


@dataclass(frozen=True)
class GainCorrection:
    """E_true = gain·E_observed + offset_keV, with 1σ uncertainties."""

    gain: float
    gain_unc: float
    offset_keV: float
    offset_unc_keV: float
    lines_keV: tuple[float, ...]
    observed_keV: tuple[float, ...]
    live_time_s: float

    def to_dict(self) -> dict[str, object]:
        return {
            "gain": self.gain,
            "gain_unc": self.gain_unc,
            "offset_keV": self.offset_keV,
            "offset_unc_keV": self.offset_unc_keV,
            "lines_keV": list(self.lines_keV),
            "observed_keV": list(self.observed_keV),
            "live_time_s": self.live_time_s,
        }


def estimate_gain(
    spectrum: Spectrum,
    resolution: ResolutionModel,
    lines_keV: Sequence[float] = BACKGROUND_LINES_KEV,
    *,
    max_drift: float = 0.06,
    min_significance: float = 5.0,
) -> GainCorrection | None:
    """Gain (and offset) correction from the reference lines seen in ``spectrum``, or None.

    A line counts when a fitted peak of at least ``min_significance`` lies within
    ``max_drift`` (relative) of its nominal energy under the current calibration.
    """
    cal = spectrum.calibration
    if cal is None:
        raise ValueError("estimate_gain needs a calibrated spectrum")
    x = np.arange(spectrum.n_channels) + 0.5
    fwhm_ch = resolution.fwhm_keV(cal.energy(x)) / np.maximum(cal.slope(x), 1e-9)
    cand = search_channels(spectrum.counts, fwhm_ch, threshold=3.0)
    peaks = fit_peaks(spectrum.counts, cand, cal, min_significance=min_significance)
    ref, obs, unc = [], [], []
    for e_ref in lines_keV:
        near = [p for p in peaks if abs(p.energy_keV - e_ref) <= max_drift * e_ref]
        if not near:
            continue
        best = max(near, key=lambda p: p.significance)
        ref.append(e_ref)
        obs.append(best.energy_keV)
        unc.append(max(best.energy_unc_keV, 1e-6))
    if not ref:
        return None
    r, o, u = np.array(ref), np.array(obs), np.array(unc)
    if r.size == 1:
        g = r[0] / o[0]
        return GainCorrection(
            float(g), float(g * u[0] / o[0]), 0.0, 0.0, tuple(ref), tuple(obs), spectrum.live_time_s
        )
    # Weighted least squares r = g·o + b, with σ(r) ≈ g·σ(o) ≈ σ(o) for g ≈ 1.
    w = 1.0 / u**2
    a = np.stack([o, np.ones_like(o)], axis=1)
    cov = np.linalg.inv(a.T @ (a * w[:, None]))
    g, b = cov @ (a.T @ (w * r))
    if r.size > 2:
        chi2 = float((w * (r - a @ np.array([g, b])) ** 2).sum() / (r.size - 2))
        cov = cov * max(chi2, 1.0)
    return GainCorrection(
        float(g),
        float(np.sqrt(cov[0, 0])),
        float(b),
        float(np.sqrt(cov[1, 1])),
        tuple(ref),
        tuple(obs),
        spectrum.live_time_s,
    )


_COUNT_DTYPES = (np.uint8, np.uint16, np.uint32)


def compact_counts(counts: np.ndarray) -> np.ndarray:
    """The counts in the narrowest unsigned integer type that holds them exactly, or a float64
    copy when they are not whole non-negative numbers below 2³².

    Why: the tracker keeps every part of its window until it leaves (a 600 s window of 5 s
    spectra is 120 parts), only to subtract it then. As float64 a 4096-channel part is 32 KB,
    3.9 MB for the window, which a sensor service fills over its first ten minutes; a
    few-second spectrum of counts fits in one or two bytes a channel, so the same window
    holds 0.5–1 MB, and subtracting the integers gives the same sum.
    """
    values = np.asarray(counts)
    if values.size and np.all(values >= 0) and np.all(np.floor(values) == values):
        top = values.max()
        for dtype in _COUNT_DTYPES:
            if top <= np.iinfo(dtype).max:
                return values.astype(dtype)
    return np.array(values, dtype=np.float64)


class GainDriftTracker:
    """Sliding-window gain estimator a sensor service feeds spectra into.

    Each ``update`` takes one window spectrum (counts over its own live time, not a running
    total), adds it to the window of the last ``window_s`` seconds of live time, and re-estimates.
    The correction refers to the calibration of the spectra fed; call ``reset`` after applying
    a correction to the device or changing the calibration, since older counts sit at the old
    gain.
    """

    def __init__(
        self,
        resolution: ResolutionModel,
        lines_keV: Sequence[float] = BACKGROUND_LINES_KEV,
        *,
        window_s: float = 600.0,
        min_significance: float = 5.0,
    ) -> None:
        if not window_s > 0:
            raise ValueError(f"window_s must be positive, got {window_s}")
        self._resolution = resolution
        self._lines = tuple(lines_keV)
        self._window_s = float(window_s)
        self._min_sig = min_significance
        self._parts: deque[tuple[np.ndarray, float]] = deque()
        self._sum: np.ndarray | None = None
        self._live = 0.0
        self.latest: GainCorrection | None = None

    def reset(self) -> None:
        self._parts.clear()
        self._sum = None
        self._live = 0.0

    @property
    def live_time_s(self) -> float:
        return self._live

    def update(self, spectrum: Spectrum) -> GainCorrection | None:
        """Add a spectrum; return the current correction (None until lines are seen)."""
        if self._sum is not None and self._sum.size != spectrum.n_channels:
            self.reset()
        counts = spectrum.counts
        self._parts.append((compact_counts(counts), spectrum.live_time_s))
        self._sum = counts.copy() if self._sum is None else self._sum + counts
        self._live += spectrum.live_time_s
        while len(self._parts) > 1 and self._live - self._parts[0][1] >= self._window_s:
            old, lt = self._parts.popleft()
            self._sum -= old
            self._live -= lt
        total = Spectrum(
            np.maximum(self._sum, 0.0),
            self._live,
            self._live,
            spectrum.start_t_ns,
            spectrum.calibration,
            self._resolution,
        )
        est = estimate_gain(total, self._resolution, self._lines, min_significance=self._min_sig)
        if est is not None:
            self.latest = est
        return est
