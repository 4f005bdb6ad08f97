"""Histogram, ROI counts (gross and net photopeak), live time and 10 Hz count windows from GR1
events. Pure.

The GR1 sends events, not spectra: the host builds the 4096-channel histogram. This module does
that and cuts the event stream into fixed windows [t0 + k·W, t0 + (k+1)·W) that become
`CountBatch` messages. No clock: every call says what time it is.

Live time (dead-time correction): the GR1 is dead for τ = 10 µs after each recorded event
(Kromek SDK `EVENT_DEADTIME`), so over a real time T with n recorded events the detector was
live for L = T − n·τ, and the true rate estimate is n / L (the non-paralyzable model, Knoll,
*Radiation Detection and Measurement*, ch. 4). L is clipped at 0; a rate with L = 0 is reported
as 0 and should be read as "saturated".
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from services.sensor_czt.dose import DoseFunction
from services.sensor_czt.net_roi import net_windows
from shared.messages import CountBatch, RoiCounts, Spectrum

DEFAULT_WINDOW_NS = 100_000_000
MAX_EMPTY_WINDOWS = 600
"""After a longer silence (a stalled caller) the window grid jumps ahead instead of emitting
one empty batch per missed window; `skipped_windows` counts them."""


def fwhm_keV(fwhm_model_keV: Sequence[float], energy_keV: float) -> float:
    """FWHM(E) = √(a + bE + cE²) keV, the model `SensorInfo.fwhm_model_keV` carries."""
    a, b, c = [*fwhm_model_keV, 0.0, 0.0, 0.0][:3]
    return float(np.sqrt(max(a + b * energy_keV + c * energy_keV**2, 0.0)))


@dataclass(frozen=True)
class Roi:
    """A named energy window [lo_keV, hi_keV)."""

    name: str
    lo_keV: float
    hi_keV: float

    def __post_init__(self) -> None:
        if not 0.0 <= self.lo_keV < self.hi_keV:
            raise ValueError(
                f"ROI {self.name}: need 0 <= lo < hi, got {self.lo_keV}..{self.hi_keV}"
            )

    @classmethod
    def around(
        cls, name: str, energy_keV: float, fwhm_keV: float, half_width_fwhm: float = 1.5
    ) -> Roi:
        """The window energy ± half_width_fwhm·FWHM (e.g. `cs137_662` = 662 ± 1.5 FWHM)."""
        half = half_width_fwhm * fwhm_keV
        return cls(name, max(0.0, energy_keV - half), energy_keV + half)


DEFAULT_ROI_LINES_KEV: tuple[tuple[str, float], ...] = (
    ("am241_60", 59.54),
    ("cs137_662", 661.66),
    ("co60_1173", 1173.23),
    ("co60_1332", 1332.49),
    ("k40_1461", 1460.82),
)
"""(name, line energy) of the ROIs a CZT drone reports by default."""


def rois_around(
    lines_keV: Sequence[tuple[str, float]], fwhm_model_keV: Sequence[float]
) -> list[Roi]:
    """One ROI per (name, energy): energy ± 1.5 FWHM of the resolution model."""
    return [Roi.around(name, e, fwhm_keV(fwhm_model_keV, e)) for name, e in lines_keV]


def default_rois(fwhm_model_keV: Sequence[float]) -> list[Roi]:
    """The ROIs a CZT drone reports by default, each ± 1.5 FWHM of the calibrated model."""
    return rois_around(DEFAULT_ROI_LINES_KEV, fwhm_model_keV)


class Accumulator:
    """Builds the spectrum and emits `CountBatch` windows from events and the time they came."""

    def __init__(
        self,
        *,
        uas_id: str,
        sensor_id: str,
        start_t_ns: int,
        energy_cal_keV: Sequence[float],
        rois: Sequence[Roi] = (),
        window_ns: int = DEFAULT_WINDOW_NS,
        dead_time_s: float = 10e-6,
        n_channels: int = 4096,
        first_seq: int = 0,
        dose: bool = False,
    ) -> None:
        if window_ns <= 0:
            raise ValueError(f"window {window_ns} ns must be > 0")
        self.uas_id = uas_id
        self.sensor_id = sensor_id
        self.window_ns = int(window_ns)
        self.dead_time_s = float(dead_time_s)
        self.n_channels = n_channels
        self.rois = tuple(rois)
        self.with_dose = dose
        """Weigh every window's spectrum by the GR1's G(E) into an H*(10) rate (`dose.py`)."""
        self.dose: DoseFunction | None = None
        self.recalibrate(energy_cal_keV)
        self.seq = first_seq
        self.skipped_windows = 0
        self.late_events = 0
        """Events stamped before the open window (clock stepped back); counted in it anyway."""
        self._window_start_ns = int(start_t_ns)
        self._window = np.zeros(n_channels, dtype=np.int64)
        self._window_dropped = 0
        self.histogram = np.zeros(n_channels, dtype=np.int64)
        """Cumulative spectrum since `reset_spectrum` (closed windows and the open one)."""
        self._spectrum_start_ns = int(start_t_ns)

    def recalibrate(self, energy_cal_keV: Sequence[float]) -> None:
        """Use a new calibration (e.g. after a gain-drift correction) for ROIs and spectra.

        Channels already counted stay where they are; only the channel→keV map changes, so the
        ROIs follow their lines as the gain drifts.
        """
        if not energy_cal_keV:
            raise ValueError("an energy calibration is needed to place ROIs")
        self.energy_cal_keV = tuple(float(c) for c in energy_cal_keV)
        self._net = net_windows(self.rois, self.energy_cal_keV, self.n_channels)
        if self.with_dose:
            self.dose = DoseFunction(self.energy_cal_keV, self.n_channels)

    def set_rois(self, rois: Sequence[Roi]) -> None:
        """Report these ROIs from the open window on (it is counted in full, so its batch
        already has them)."""
        self.rois = tuple(rois)
        self._net = net_windows(self.rois, self.energy_cal_keV, self.n_channels)

    @property
    def window_start_ns(self) -> int:
        return self._window_start_ns

    def live_time_s(self, real_time_s: float, counts: int) -> float:
        """L = T − n·τ, clipped at 0."""
        return max(0.0, real_time_s - counts * self.dead_time_s)

    def add(self, channels: np.ndarray, t_ns: int, dropped: int = 0) -> list[CountBatch]:
        """Add events read at `t_ns` (and `dropped` rejected slots); returns closed windows."""
        closed = self.flush(t_ns)
        channels = np.asarray(channels)
        if t_ns < self._window_start_ns:
            self.late_events += int(channels.size)
        if channels.size:
            ok = channels < self.n_channels
            if not np.all(ok):
                dropped += int(channels.size - np.count_nonzero(ok))
                channels = channels[ok]
            counts = np.bincount(channels, minlength=self.n_channels)
            self._window += counts
            self.histogram += counts
        self._window_dropped += int(dropped)
        return closed

    def flush(self, t_ns: int) -> list[CountBatch]:
        """Close every window that ended at or before `t_ns` (empty ones too)."""
        out: list[CountBatch] = []
        n_due = (t_ns - self._window_start_ns) // self.window_ns
        if n_due <= 0:
            return out
        out.append(self._close())
        n_due -= 1
        if n_due > MAX_EMPTY_WINDOWS:
            self.skipped_windows += n_due - MAX_EMPTY_WINDOWS
            self._window_start_ns += (n_due - MAX_EMPTY_WINDOWS) * self.window_ns
            n_due = MAX_EMPTY_WINDOWS
        for _ in range(n_due):
            out.append(self._close())
        return out

    def _close(self) -> CountBatch:
        counts = self._window
        gross = int(counts.sum())
        real_s = self.window_ns * 1e-9
        live = self.live_time_s(real_s, gross)
        roi_counts, net, net_var = self._net.net(counts)
        rate = gross / live if live > 0 else 0.0
        dose, dose_unc = (-1.0, 0.0) if self.dose is None else self.dose.rate_usv_h(counts, live)
        batch = CountBatch(
            t_ns=self._window_start_ns,
            seq=self.seq,
            uas_id=self.uas_id,
            sensor_id=self.sensor_id,
            duration_ns=self.window_ns,
            live_time_s=live,
            gross_counts=gross,
            gross_rate_cps=rate,
            rois=[
                RoiCounts(
                    name=roi.name,
                    lo_keV=roi.lo_keV,
                    hi_keV=roi.hi_keV,
                    counts=int(n),
                    rate_cps=int(n) / live if live > 0 else 0.0,
                    net_counts=float(n_net),
                    net_var=float(v),
                    net_rate_cps=float(n_net) / live if live > 0 else 0.0,
                )
                for roi, n, n_net, v in zip(self.rois, roi_counts, net, net_var, strict=True)
            ],
            gamma_counts=gross,
            gamma_rate_cps=rate,
            dropped_events=self._window_dropped,
            dose_rate_usv_h=dose,
            dose_rate_unc_usv_h=dose_unc,
        )
        self.seq += 1
        self._window_start_ns += self.window_ns
        self._window = np.zeros(self.n_channels, dtype=np.int64)
        self._window_dropped = 0
        return batch

    def spectrum(self, t_ns: int, seq: int, fwhm_model_keV: Sequence[float] = ()) -> Spectrum:
        """The cumulative spectrum from `reset_spectrum` to `t_ns`, with its real and live time."""
        real_s = max(0, t_ns - self._spectrum_start_ns) * 1e-9
        total = int(self.histogram.sum())
        return Spectrum(
            t_ns=self._spectrum_start_ns,
            seq=seq,
            uas_id=self.uas_id,
            sensor_id=self.sensor_id,
            real_time_s=real_s,
            live_time_s=self.live_time_s(real_s, total),
            counts=self.histogram.tolist(),
            energy_cal_keV=list(self.energy_cal_keV),
            fwhm_model_keV=list(fwhm_model_keV),
        )

    def reset_spectrum(self, t_ns: int) -> None:
        """Start a new cumulative spectrum at `t_ns` (windows are not affected)."""
        self.histogram = np.zeros(self.n_channels, dtype=np.int64)
        self._spectrum_start_ns = int(t_ns)
