"""Sliding-window peak search and gain-drift tracking for the CZT stream. Pure (no I/O, no clock).

The service cuts its spectrum into periods (`--spectrum-period-s`); each closed period becomes
a `Chunk`. `PeakAnalyzer.update(chunks)` feeds every chunk to the spectra library's
`GainDriftTracker` (always at the *nominal* calibration, so each correction is relative to the
same reference and the tracker never needs a reset), then runs `shared.spectra.analyze` with
the `czt` preset on the sum of the last `n_chunks` chunks under the current calibration. It is
called from one worker thread at a time: a search of 4096 channels takes a few ms, which the
read loop must not spend (hidraw keeps only 64 reports).

Channel coordinates: the wire and the GR1 layer write E(ch) = Σ c_k ch^k with ch the channel
index (the centre of channel ch); the spectra library uses the channel-edge coordinate x
(channel i spans [i, i + 1), centre x = i + 0.5). `library_spectrum` shifts the polynomial by
half a channel, so peak energies agree with the ROIs to far below a channel.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.polynomial import Polynomial

from services.sensor_czt.accumulator import fwhm_keV
from shared.messages import NuclideId, Peak, PeakReport
from shared.spectra import (
    Analysis,
    EnergyCalibration,
    GainCorrection,
    GainDriftTracker,
    ResolutionModel,
    Spectrum,
    analyze,
    get_preset,
)

MAX_PEAKS = 256
MAX_NUCLIDES = 64
MAX_LINES_PER_NUCLIDE = 64
ENERGY_MAX_KEV = 100_000.0
FINITE_MAX = 1e18


@dataclass(frozen=True)
class Chunk:
    """One closed spectrum period: counts per channel over [start_t_ns, start + real time)."""

    start_t_ns: int
    real_time_s: float
    live_time_s: float
    counts: np.ndarray


def centre_to_edge_coeffs(coeffs: Sequence[float]) -> tuple[float, ...]:
    """E(ch), ch the channel index, as a polynomial in the edge coordinate x = ch + 0.5."""
    shifted = Polynomial([float(c) for c in coeffs])(Polynomial([-0.5, 1.0]))
    return tuple(float(c) for c in shifted.coef)


def resolution_model(fwhm_model_keV: Sequence[float]) -> ResolutionModel:
    """The library's FWHM(E) = √(a + bE + cE²) from `SensorInfo.fwhm_model_keV`."""
    a, b, c = [*fwhm_model_keV, 0.0, 0.0, 0.0][:3]
    return ResolutionModel(float(a), float(b), float(c))


def library_spectrum(
    counts: np.ndarray,
    *,
    live_time_s: float,
    real_time_s: float,
    start_t_ns: int,
    energy_cal_keV: Sequence[float],
    fwhm_model_keV: Sequence[float],
) -> Spectrum:
    """A `shared.spectra.Spectrum` of GR1 counts (calibration converted to edge coordinates)."""
    return Spectrum(
        np.asarray(counts, dtype=float),
        live_time_s,
        real_time_s,
        start_t_ns,
        EnergyCalibration(centre_to_edge_coeffs(energy_cal_keV)),
        resolution_model(fwhm_model_keV),
        "czt",
    )


def corrected_calibration(
    nominal_keV: Sequence[float],
    correction: GainCorrection,
    *,
    max_drift: float,
    max_gain_unc: float,
) -> tuple[float, ...] | None:
    """E' = gain·E + offset applied to the nominal calibration, or None if not trustworthy.

    A correction is used only when the gain is within `max_drift` of 1 and known to
    `max_gain_unc` (relative): a wrong line match must not move every ROI.
    """
    if not (math.isfinite(correction.gain) and math.isfinite(correction.offset_keV)):
        return None
    if abs(correction.gain - 1.0) > max_drift or correction.gain_unc > max_gain_unc:
        return None
    coeffs = [correction.gain * float(c) for c in nominal_keV]
    coeffs[0] += correction.offset_keV
    return tuple(coeffs)


@dataclass(frozen=True)
class WindowAnalysis:
    """What one `PeakAnalyzer.update` found."""

    start_t_ns: int
    real_time_s: float
    live_time_s: float
    energy_cal_keV: tuple[float, ...]
    """The calibration in use after this update (nominal, or drift-corrected)."""
    correction: GainCorrection | None
    analysis: Analysis


class PeakAnalyzer:
    """Sliding window of chunks, the gain-drift tracker and the current calibration."""

    def __init__(
        self,
        *,
        n_chunks: int,
        n_channels: int,
        energy_cal_keV: Sequence[float],
        fwhm_model_keV: Sequence[float],
        drift_window_s: float = 600.0,
        max_drift: float = 0.06,
        max_gain_unc: float = 0.005,
        detector: str = "czt",
    ) -> None:
        if n_chunks < 1:
            raise ValueError(f"the peak window needs at least one chunk, got {n_chunks}")
        self.n_chunks = n_chunks
        self.n_channels = n_channels
        self.nominal_keV = tuple(float(c) for c in energy_cal_keV)
        self.energy_cal_keV = self.nominal_keV
        self.fwhm_model_keV = tuple(float(c) for c in fwhm_model_keV)
        self.max_drift = max_drift
        self.max_gain_unc = max_gain_unc
        self.preset = get_preset(detector)
        self._fwhm_662_keV = fwhm_keV(self.fwhm_model_keV, 661.66)
        self.tracker = GainDriftTracker(
            resolution_model(self.fwhm_model_keV), window_s=drift_window_s
        )
        self._chunks: deque[Chunk] = deque()
        self._sum = np.zeros(n_channels, dtype=np.int64)
        self.rejected_corrections = 0
        """Drift corrections seen but not applied (out of range or too uncertain)."""

    def _add(self, chunk: Chunk) -> None:
        if chunk.counts.shape != (self.n_channels,):
            raise ValueError(f"chunk has {chunk.counts.shape} channels, need {self.n_channels}")
        self._chunks.append(chunk)
        self._sum += chunk.counts
        while len(self._chunks) > self.n_chunks:
            self._sum -= self._chunks.popleft().counts

    def _track(self, chunk: Chunk) -> GainCorrection | None:
        if chunk.live_time_s <= 0.0:
            return None
        spectrum = library_spectrum(
            chunk.counts,
            live_time_s=chunk.live_time_s,
            real_time_s=chunk.real_time_s,
            start_t_ns=chunk.start_t_ns,
            energy_cal_keV=self.nominal_keV,
            fwhm_model_keV=self.fwhm_model_keV,
        )
        correction = self.tracker.update(spectrum)
        if correction is None:
            return None
        calibration = corrected_calibration(
            self.nominal_keV, correction, max_drift=self.max_drift, max_gain_unc=self.max_gain_unc
        )
        if calibration is None:
            self.rejected_corrections += 1
            return None
        self.energy_cal_keV = calibration
        return correction

    def update(self, chunks: Iterable[Chunk]) -> WindowAnalysis:
        """Add closed periods (oldest first), track the gain, analyse the window."""
        correction = None
        for chunk in chunks:
            self._add(chunk)
            correction = self._track(chunk) or correction
        if not self._chunks:
            raise ValueError("update needs at least one chunk")
        real = sum(c.real_time_s for c in self._chunks)
        live = sum(c.live_time_s for c in self._chunks)
        start = self._chunks[0].start_t_ns
        spectrum = library_spectrum(
            self._sum,
            live_time_s=live,
            real_time_s=real,
            start_t_ns=start,
            energy_cal_keV=self.energy_cal_keV,
            fwhm_model_keV=self.fwhm_model_keV,
        )
        analysis = analyze(spectrum, self.preset, fwhm_662_keV=self._fwhm_662_keV)
        return WindowAnalysis(start, real, live, self.energy_cal_keV, correction, analysis)


def _finite(value: float, lo: float, hi: float) -> bool:
    return math.isfinite(value) and lo <= value <= hi


def peak_report(
    result: WindowAnalysis, *, uas_id: str, sensor_id: str, seq: int
) -> tuple[PeakReport, int]:
    """The `PeakReport` of a window analysis and the number of peaks/nuclides left out.

    Values the wire schema cannot carry (non-finite, out of range) are left out and counted
    rather than failing the whole report; beyond 256 peaks the least significant are dropped.
    """
    rejected = 0
    peaks: list[Peak] = []
    for p in sorted(result.analysis.peaks, key=lambda p: -p.significance):
        ok = (
            _finite(p.energy_keV, 0.0, ENERGY_MAX_KEV)
            and _finite(p.fwhm_keV, 0.0, FINITE_MAX)
            and _finite(p.net_area, -FINITE_MAX, FINITE_MAX)
            and _finite(p.net_area_unc, 0.0, FINITE_MAX)
            and _finite(p.significance, -FINITE_MAX, FINITE_MAX)
            and _finite(p.centroid_ch, 0.0, FINITE_MAX)
        )
        if not ok or len(peaks) >= MAX_PEAKS:
            rejected += 1
            continue
        peaks.append(  # float(): the analysis may hand numpy scalars, the wire takes floats
            Peak(
                energy_keV=float(p.energy_keV),
                fwhm_keV=float(p.fwhm_keV),
                net_area=float(p.net_area),
                net_area_unc=float(p.net_area_unc),
                significance=float(p.significance),
                channel=float(p.centroid_ch),
            )
        )
    peaks.sort(key=lambda p: p.energy_keV)
    nuclides: list[NuclideId] = []
    for n in result.analysis.nuclides:
        lines = [e for e in n.lines_keV if _finite(e, 0.0, ENERGY_MAX_KEV)]
        ok = _finite(n.confidence, 0.0, 1.0) and 1 <= len(n.name) <= 64 and len(n.category) <= 32
        if not ok or len(nuclides) >= MAX_NUCLIDES:
            rejected += 1
            continue
        nuclides.append(
            NuclideId(
                name=n.name,
                confidence=float(n.confidence),
                lines_keV=[float(e) for e in lines[:MAX_LINES_PER_NUCLIDE]],
                category=n.category,
            )
        )
    report = PeakReport(
        t_ns=result.start_t_ns,
        seq=seq,
        uas_id=uas_id,
        sensor_id=sensor_id,
        live_time_s=result.live_time_s,
        real_time_s=result.real_time_s,
        peaks=peaks,
        nuclides=nuclides,
    )
    return report, rejected
