"""One plug session's data path: raw buffers + device counters → mesh messages. Pure.

No I/O and no clock: the reader thread hands in chunks (the raw buffers read during one
count window, the device's statistics read right after them, and the host time of that read);
this module turns them into `CountBatch`, `Spectrum`, `PsdSummary` and the input and output
of the peak analysis (`PeakReport`). The service only moves the results onto the mesh.

Time. Real and dead time of a window come from the eMorpho's own counters (SR0 real time,
SR3 dead time, in units of 65536 ADC clocks = 1.6384 ms), as differences between consecutive
reads: right at every rate, unlike the 16-bit event clock, which cannot see rollovers below
~5 kcps (see `timeline`). Quantisation adds ±1.6 ms of jitter per window and telescopes away
over successive windows. A window's `t_ns` (fleet timebase) is the host UTC right after its
counters were read minus its device real time: the window is taken to end when its counters
were read. Its counts are the events of the buffers read before that; the device holds back at
most one partly filled buffer (≤ 340 events, closed after 0.2 s at low rates), so counts lag
their window by at most that much.

Cadence: a count window per chunk; every `windows_per_spectrum` windows a spectrum period ends
(cumulative gamma spectrum and PSD state are published, and the peak analysis runs on the
spectrum of the last `segments_per_peaks` periods: the window slides by one period).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field, fields

import numpy as np

from services.sensor_clyc.driver import DeviceInfo, Statistics
from services.sensor_clyc.stream import ClycStream, CountWindow
from shared.devices.emorpho.listmode import MCA_BINS, DecodeCounts
from shared.devices.emorpho.psd import PsdEstimate
from shared.messages import (
    CountBatch,
    NuclideId,
    Peak,
    PeakReport,
    PsdSummary,
    RoiCounts,
    SensorInfo,
    Spectrum,
)
from shared.spectra import Analysis, EnergyCalibration, get_preset
from shared.spectra import Spectrum as AnalysisSpectrum

N_CHANNELS = MCA_BINS
_U32_MAX = 2**32 - 1
_MAX_PEAKS = 256
_MAX_NUCLIDES = 64
_MAX_LINES = 64
_MAX_KEV = 100_000.0
ROI_HALF_WIDTH_FWHM = 1.5
DEFAULT_ROI_LINES_KEV: tuple[tuple[str, float], ...] = (
    ("am241_60", 59.54),
    ("cs137_662", 661.66),
    ("co60_1173", 1173.23),
    ("co60_1332", 1332.49),
    ("k40_1461", 1460.82),
)
"""(name, line energy) of the default gamma ROIs: the names and lines the CZT service reports,
so a mission's `roi` means the same line on either detector."""


@dataclass(frozen=True, slots=True)
class PipelineConfig:
    """Cadence and calibration of a CLYC plug session (validated: bad values raise)."""

    window_s: float = 0.1
    spectrum_period_s: float = 5.0
    peaks_window_s: float = 30.0
    kev_per_bin: float | None = None
    """Overrides the device's gain; None: the device's, else PSD self-calibration."""
    roi_lines_keV: tuple[tuple[str, float], ...] = DEFAULT_ROI_LINES_KEV
    """Gamma ROIs as (name, line keV); each is the line ± 1.5 FWHM of the CLYC resolution."""

    def __post_init__(self) -> None:
        names = [name for name, _ in self.roi_lines_keV]
        if len(set(names)) != len(names) or len(names) > 64:
            raise ValueError(f"ROI names must be unique and at most 64: {names}")
        for name, energy in self.roi_lines_keV:
            if not (math.isfinite(energy) and 0.0 < energy <= 10_000.0):
                raise ValueError(f"ROI {name}: line energy {energy} keV outside (0, 10000]")
        for name in ("window_s", "spectrum_period_s", "peaks_window_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and 0.0 < value <= 3600.0):
                raise ValueError(f"{name} must be in (0, 3600] s, got {value}")
        if self.spectrum_period_s < self.window_s:
            raise ValueError(
                f"the spectrum period ({self.spectrum_period_s} s) must be at least "
                f"the count window ({self.window_s} s)"
            )
        if self.peaks_window_s < self.spectrum_period_s:
            raise ValueError(
                f"the peaks window ({self.peaks_window_s} s) must be at least "
                f"the spectrum period ({self.spectrum_period_s} s)"
            )
        if self.kev_per_bin is not None and not (
            math.isfinite(self.kev_per_bin) and self.kev_per_bin > 0
        ):
            raise ValueError(f"kev_per_bin must be a positive number, got {self.kev_per_bin}")

    @property
    def windows_per_spectrum(self) -> int:
        return max(1, round(self.spectrum_period_s / self.window_s))

    @property
    def segments_per_peaks(self) -> int:
        return max(1, math.ceil(self.peaks_window_s / self.spectrum_period_s - 1e-9))


def roi_windows(lines_keV: tuple[tuple[str, float], ...]) -> list[tuple[str, float, float]]:
    """(name, lo_keV, hi_keV) per line: ± 1.5 FWHM of the CLYC preset's resolution."""
    res = get_preset("clyc").resolution
    out = []
    for name, energy in lines_keV:
        half = ROI_HALF_WIDTH_FWHM * float(res.fwhm_keV(energy))
        out.append((name, max(0.0, energy - half), energy + half))
    return out


def roi_counts(
    spectrum: np.ndarray,
    gain_keV_per_bin: float,
    windows: list[tuple[str, float, float]],
    live_s: float,
) -> list[RoiCounts]:
    """Counts of the channels whose centre, gain·(i + ½), lies in [lo, hi) of each ROI."""
    cumulative = np.concatenate([[0], np.cumsum(spectrum)])
    n = spectrum.size
    out = []
    for name, lo, hi in windows:
        first = min(n, max(0, math.ceil(lo / gain_keV_per_bin - 0.5)))
        last = min(n, max(0, math.ceil(hi / gain_keV_per_bin - 0.5)))
        counts = int(cumulative[last] - cumulative[first])
        out.append(
            RoiCounts(
                name=name,
                lo_keV=min(lo, _MAX_KEV),
                hi_keV=min(hi, _MAX_KEV),
                counts=counts,
                rate_cps=_rate(counts, live_s),
            )
        )
    return out


def sensor_info(
    info: DeviceInfo,
    *,
    uas_id: str,
    sensor_id: str,
    model: str,
    devnode: str,
    t_ns: int,
    kev_per_bin: float | None,
) -> SensorInfo:
    """The `info` queryable's answer: identity, firmware, calibration, nominal resolution."""
    gain = kev_per_bin if kev_per_bin is not None else info.gain_keV_per_bin
    res = get_preset("clyc").resolution
    return SensorInfo(
        t_ns=t_ns,
        seq=0,
        uas_id=uas_id,
        sensor_id=sensor_id,
        kind="clyc",
        model=(model or "Bridgeport eMorpho CLYC")[:64],
        serial=(info.serial or "unknown")[:64],
        firmware=(
            f"fw {info.firmware_version} build {info.build} custom {info.custom}, "
            f"{info.adc_bits}-bit {info.adc_rate_hz / 1e6:g} MHz"
        )[:64],
        n_channels=N_CHANNELS,
        energy_cal_keV=[0.0, gain] if gain is not None else [],
        fwhm_model_keV=[res.a_keV2, res.b_keV, res.c],
        device_path=devnode[:1024],
        plugged_t_ns=t_ns,
    )


@dataclass
class DeviceClock:
    """Real and dead time between successive reads of the device's u32 statistics counters."""

    last: Statistics

    def advance(self, stats: Statistics) -> tuple[float, float]:
        """(real_s, dead_s) since the previous reading; a wrapped counter is unwrapped."""
        real = _delta(stats.real_time_s, self.last.real_time_s)
        dead = _delta(stats.dead_time_s, self.last.dead_time_s)
        self.last = stats
        return real, dead


_COUNTER_SPAN_S = (_U32_MAX + 1) * 65536 * 25e-9


def _delta(new: float, old: float) -> float:
    d = new - old
    return d + _COUNTER_SPAN_S if d < 0 else d


@dataclass(frozen=True, slots=True)
class WindowResult:
    """What one chunk produced: a closed count window (None while the device clock has not
    advanced a tick), the decode counters of the chunk, and whether a spectrum period ended."""

    window: CountWindow | None
    real_time_s: float
    live_time_s: float
    t_end_ns: int
    decoded: DecodeCounts
    period_closed: bool


@dataclass
class _Segment:
    """The gamma spectrum and times of one spectrum period."""

    t_ns: int
    counts: np.ndarray = field(default_factory=lambda: np.zeros(N_CHANNELS, dtype=np.int64))
    real_time_s: float = 0.0
    live_time_s: float = 0.0


class ClycPipeline:
    """Per plug session: chunks in, message contents out. Not thread-safe: one caller at a time
    (the service awaits each step, so a worker thread and the event loop never overlap)."""

    def __init__(
        self,
        config: PipelineConfig,
        *,
        uas_id: str,
        sensor_id: str,
        device_gain_keV_per_bin: float | None,
        baseline: Statistics,
        t0_ns: int,
    ) -> None:
        self.config = config
        self.uas_id = uas_id
        self.sensor_id = sensor_id
        given = config.kev_per_bin if config.kev_per_bin is not None else device_gain_keV_per_bin
        self.given_gain = given
        self.stream = ClycStream(kev_per_bin=given)
        self.clock = DeviceClock(baseline)
        self.t0_ns = t0_ns
        self.real_time_s = 0.0
        self.live_time_s = 0.0
        self.windows = 0
        self.gammas = 0
        self.neutrons = 0
        self._pending_real = 0.0
        self._pending_dead = 0.0
        self._segment = _Segment(t0_ns)
        self._segments: deque[_Segment] = deque(maxlen=config.segments_per_peaks)
        self._roi_windows = roi_windows(config.roi_lines_keV)

    # --- the heavy step (a worker thread) -----------------------------------------------------

    def add_chunk(self, buffers: list[bytes], stats: Statistics, t_end_ns: int) -> WindowResult:
        """Decode and classify the chunk's buffers; close a count window when time advanced."""
        before = _copy_counts(self.stream.totals)
        if buffers:
            self.stream.add(b"".join(buffers))
        decoded = _diff_counts(self.stream.totals, before)
        real, dead = self.clock.advance(stats)
        self._pending_real += real
        self._pending_dead += dead
        if self._pending_real <= 0.0:
            # Less than one counter tick since the last window: keep accumulating.
            return WindowResult(None, 0.0, 0.0, t_end_ns, decoded, False)
        window = self.stream.take_window()
        real_s = self._pending_real
        live_s = max(0.0, real_s - self._pending_dead)
        self._pending_real = self._pending_dead = 0.0
        self.real_time_s += real_s
        self.live_time_s += live_s
        self.gammas += window.gammas
        self.neutrons += window.neutrons
        seg = self._segment
        seg.counts += window.gamma_spectrum
        seg.real_time_s += real_s
        seg.live_time_s += live_s
        self.windows += 1
        closed = self.windows % self.config.windows_per_spectrum == 0
        if closed:
            self._segments.append(seg)
            self._segment = _Segment(t_end_ns)
        return WindowResult(window, real_s, live_s, t_end_ns, decoded, closed)

    # --- messages (cheap, on the event loop) ---------------------------------------------------

    def count_batch(self, result: WindowResult, seq: int) -> CountBatch | None:
        """The CountBatch of a closed window (None if the chunk closed none)."""
        w = result.window
        if w is None:
            return None
        duration_ns = max(1, round(result.real_time_s * 1e9))
        live = result.live_time_s
        gross = w.gammas + w.neutrons
        gain = self.gain_keV_per_bin
        rois = (
            roi_counts(w.gamma_spectrum, gain, self._roi_windows, live) if gain is not None else []
        )
        return CountBatch(
            t_ns=max(0, result.t_end_ns - duration_ns),
            seq=seq,
            uas_id=self.uas_id,
            sensor_id=self.sensor_id,
            duration_ns=min(duration_ns, 3_600_000_000_000),
            live_time_s=live,
            gross_counts=gross,
            gross_rate_cps=_rate(gross, live),
            rois=rois,
            gamma_counts=w.gammas,
            gamma_rate_cps=_rate(w.gammas, live),
            neutron_counts=w.neutrons,
            neutron_rate_cps=_rate(w.neutrons, live),
            dropped_events=result.decoded.zero_energy_events
            + result.decoded.short_sum_gt_energy_events,
        )

    @property
    def gain_keV_per_bin(self) -> float | None:
        """The given gain, else the PSD's self-calibration (None until the neutron peak)."""
        return (
            self.given_gain
            if self.given_gain is not None
            else self.stream.estimate.gain_keV_per_bin
        )

    def _calibration(self) -> list[float]:
        gain = self.gain_keV_per_bin
        return [0.0, gain] if gain is not None else []

    def spectrum(self, seq: int) -> Spectrum:
        """The cumulative gamma spectrum since the plug (`t_ns` = start of accumulation)."""
        res = get_preset("clyc").resolution
        return Spectrum(
            t_ns=self.t0_ns,
            seq=seq,
            uas_id=self.uas_id,
            sensor_id=self.sensor_id,
            real_time_s=self.real_time_s,
            live_time_s=self.live_time_s,
            counts=np.minimum(self.stream.spectrum, _U32_MAX).tolist(),
            energy_cal_keV=self._calibration(),
            fwhm_model_keV=[res.a_keV2, res.b_keV, res.c],
        )

    def psd_summary(self, t_ns: int, seq: int) -> PsdSummary:
        """The n/γ separation since the plug; `fom` 0 while it cannot be estimated."""
        est = self.stream.estimate
        events = self.gammas + self.neutrons
        peak = est.neutron_peak_keVee
        return PsdSummary(
            t_ns=t_ns,
            seq=seq,
            uas_id=self.uas_id,
            sensor_id=self.sensor_id,
            events=events,
            gammas=self.gammas,
            neutrons=self.neutrons,
            fom=est.fom if est.fom is not None else 0.0,
            fom_unc=est.fom_unc if est.fom_unc is not None else 0.0,
            psd_boundary=est.boundary if est.boundary is not None else 0.0,
            neutron_fraction=self.neutrons / events if events else 0.0,
            neutron_peak_keVee=min(peak, _MAX_KEV) if peak is not None else 0.0,
        )

    def peaks_input(self) -> AnalysisSpectrum | None:
        """The sliding window's gamma spectrum for `shared.spectra.analyze` (None if empty)."""
        if not self._segments:
            return None
        counts = np.sum([s.counts for s in self._segments], axis=0)
        if not counts.any():
            return None
        gain = self.gain_keV_per_bin
        return AnalysisSpectrum(
            counts=counts.astype(float),
            live_time_s=sum(s.live_time_s for s in self._segments),
            real_time_s=sum(s.real_time_s for s in self._segments),
            start_t_ns=self._segments[0].t_ns,
            calibration=EnergyCalibration.linear(gain) if gain is not None else None,
            detector_kind="CLYC",
        )

    def peak_report(self, analysed: AnalysisSpectrum, analysis: Analysis, seq: int) -> PeakReport:
        """The analysis of `analysed` (from `peaks_input`) as a PeakReport."""
        peaks = [
            Peak(
                energy_keV=_clip(p.energy_keV, 0.0, _MAX_KEV),
                fwhm_keV=_clip(p.fwhm_keV, 0.0, _MAX_KEV),
                net_area=_clip(p.net_area, -1e18, 1e18),
                net_area_unc=_clip(p.net_area_unc, 0.0, 1e18),
                significance=_clip(p.significance, -1e18, 1e18),
                channel=_clip(p.centroid_ch, 0.0, 1e18),
            )
            for p in analysis.peaks[:_MAX_PEAKS]
        ]
        nuclides = [
            NuclideId(
                name=(n.name or "?")[:64],
                confidence=_clip(n.confidence, 0.0, 1.0),
                lines_keV=[_clip(e, 0.0, _MAX_KEV) for e in n.lines_keV[:_MAX_LINES]],
                category=n.category[:32],
            )
            for n in analysis.nuclides[:_MAX_NUCLIDES]
        ]
        return PeakReport(
            t_ns=analysed.start_t_ns or 0,
            seq=seq,
            uas_id=self.uas_id,
            sensor_id=self.sensor_id,
            live_time_s=analysed.live_time_s,
            real_time_s=analysed.real_time_s,
            peaks=peaks,
            nuclides=nuclides,
        )


FOM_DEGRADED = 1.0
"""Below this FOM (by more than 3σ) neutrons and gammas overlap: neutron counts are unreliable."""


def psd_health(sensor_id: str, est: PsdEstimate) -> str:
    """Why this unit's n/γ separation is not trustworthy, or "" when it is (or not yet known:
    no neutron peak is normal without a neutron source)."""
    if est.fom is None or est.fom_unc is None:
        return ""
    if est.fom + 3.0 * est.fom_unc < FOM_DEGRADED:
        return f"{sensor_id}: PSD FOM {est.fom:.2f} ± {est.fom_unc:.2f} < {FOM_DEGRADED}"
    return ""


def _rate(counts: int, live_s: float) -> float:
    """Counts per live second; 0 when the window had no live time (device saturated)."""
    return counts / live_s if live_s > 0.0 else 0.0


def _clip(value: float, lo: float, hi: float) -> float:
    v = float(value)
    if math.isnan(v):
        return lo
    return min(max(v, lo), hi)


def _copy_counts(c: DecodeCounts) -> DecodeCounts:
    out = DecodeCounts()
    out += c
    return out


def _diff_counts(after: DecodeCounts, before: DecodeCounts) -> DecodeCounts:
    out = DecodeCounts()
    for f in fields(DecodeCounts):
        setattr(out, f.name, getattr(after, f.name) - getattr(before, f.name))
    return out
