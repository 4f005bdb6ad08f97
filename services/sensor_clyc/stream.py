"""Live list-mode stream → n/γ counts, gamma spectrum and live time. Pure: no I/O, no clock.

The service's reader thread hands each raw buffer (from `EmorphoDriver.read_buffer`)
to `ClycStream.add`; whenever it publishes (e.g. once a second) it calls
`take_window()` for the counts since the previous window. Time comes only from the
events' own 25 ns clock, unwrapped across buffers, so the numbers do not depend on
when the host got around to reading.

Window real time is the clock advance between the last events of consecutive
windows. Below ~1 kcps some gaps hide a 16-bit rollover (see `timeline`), so at
low rates prefer the device's real/dead-time counters (`EmorphoDriver.read_statistics`)
for the window's real and live time; the counts here stay exact.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from services.sensor_clyc.analysis import ENERGY_TO_BIN_SHIFT
from shared.devices.emorpho.listmode import MCA_BINS, DecodeCounts, decode_buffers
from shared.devices.emorpho.psd import DEFAULT_WINDOW_FRAC, PsdEstimate, PsdTracker
from shared.devices.emorpho.timeline import (
    CLOCK_NS,
    DEFAULT_DEAD_TIME_NS,
    TimelineUnwrapper,
    live_time_s,
)


@dataclass(frozen=True, slots=True)
class CountWindow:
    """Counts since the previous `take_window` (rates are per live second)."""

    gammas: int
    neutrons: int
    triggers: int
    errors: int
    clock_start: int
    """Absolute clock (25 ns ticks since the stream's first event) where the window opens."""
    clock_end: int
    real_time_s: float
    live_time_s: float
    gamma_spectrum: np.ndarray
    """Gamma counts per MCA bin in this window (4096 channels, E = gain × channel)."""
    estimate: PsdEstimate

    @property
    def gamma_cps(self) -> float | None:
        return self.gammas / self.live_time_s if self.live_time_s > 0 else None

    @property
    def neutron_cps(self) -> float | None:
        return self.neutrons / self.live_time_s if self.live_time_s > 0 else None


class ClycStream:
    """Accumulates raw list-mode buffers into windows of classified counts."""

    def __init__(
        self,
        kev_per_bin: float | None = None,
        dead_time_ns: float = DEFAULT_DEAD_TIME_NS,
        window_frac: float = DEFAULT_WINDOW_FRAC,
    ) -> None:
        self.dead_time_ns = float(dead_time_ns)
        self.tracker = PsdTracker(kev_per_bin=kev_per_bin, window_frac=window_frac)
        self.timeline = TimelineUnwrapper(round(dead_time_ns / CLOCK_NS))
        self.totals = DecodeCounts()
        self.spectrum = np.zeros(MCA_BINS, dtype=np.int64)
        """Cumulative gamma spectrum per MCA bin since the stream started."""
        self._win_spectrum = np.zeros(MCA_BINS, dtype=np.int64)
        self._win = DecodeCounts()
        self._win_gammas = 0
        self._win_neutrons = 0
        self._clock_last = 0
        self._clock_window = 0

    @property
    def estimate(self) -> PsdEstimate:
        return self.tracker.estimate

    def add(self, raw: bytes | np.ndarray) -> None:
        """Decode, classify and accumulate one or more whole buffers."""
        ev = decode_buffers(raw)
        self.totals += ev.counts
        self._win += ev.counts
        if not len(ev):
            return
        clocks = self.timeline.unwrap(ev.time_raw)
        self._clock_last = int(clocks[-1])
        is_n = self.tracker.update(ev.energy, ev.short_sum)
        bins = ev.energy >> ENERGY_TO_BIN_SHIFT
        spec = np.bincount(bins, minlength=MCA_BINS)
        n_bins = bins[is_n]
        if n_bins.size:
            spec -= np.bincount(n_bins, minlength=MCA_BINS)
        self._win_spectrum += spec
        self.spectrum += spec
        self._win_neutrons += int(n_bins.size)
        self._win_gammas += len(ev) - int(n_bins.size)

    def take_window(self) -> CountWindow:
        """Counts since the last call; starts the next window."""
        real = (self._clock_last - self._clock_window) * CLOCK_NS * 1e-9
        win = CountWindow(
            gammas=self._win_gammas,
            neutrons=self._win_neutrons,
            triggers=self._win.triggers,
            errors=self._win.errors,
            clock_start=self._clock_window,
            clock_end=self._clock_last,
            real_time_s=real,
            live_time_s=live_time_s(real, self._win.triggers, self.dead_time_ns),
            gamma_spectrum=self._win_spectrum,
            estimate=self.tracker.estimate,
        )
        self._win_spectrum = np.zeros(MCA_BINS, dtype=np.int64)
        self._win = DecodeCounts()
        self._win_gammas = self._win_neutrons = 0
        self._clock_window = self._clock_last
        return win
