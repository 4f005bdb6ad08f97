"""The mission's sum of one sensor's spectra, whatever way its service publishes them. Pure.

Sensor services publish two kinds of `Spectrum` stream, and the message says which by its
`t_ns` (the start of the accumulation):

- per period (CZT): every message starts a new accumulation, so each `t_ns` is new and the
  mission's spectrum is the sum of all of them;
- cumulative (CLYC): every message repeats the same start and grows, so only the newest of
  that start counts; a replug starts a new accumulation (a new `t_ns`), which adds.

So: the newest message of each accumulation start is kept, and the sum is over the starts. The
current accumulation is held as a message (it may still grow); when a message with another
start arrives, the current one is folded into running counts, so memory stays one spectrum
per sensor however long the mission. A message for an accumulation already folded (a late or
repeated delivery) is rejected and counted, never summed twice.

Counts are summed channel by channel, with the newest calibration: the sensor services keep a
sensor's channel→energy map fixed within a plug (gain drift is corrected in their ROIs and peak
reports, not in the published counts' channels), so channels line up. A message with another
channel count than the sum (a different device under the same id) is rejected and counted.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from shared.messages import Spectrum


@dataclass
class SpectrumSum:
    """Running sum of one sensor's spectra over the mission."""

    folded_counts: np.ndarray | None = None
    folded_live_s: float = 0.0
    folded_real_s: float = 0.0
    folded_starts: set[int] = field(default_factory=set)
    current: Spectrum | None = None
    first_start_ns: int | None = None
    rejected: dict[str, int] = field(default_factory=dict)

    def add(self, spectrum: Spectrum) -> bool:
        """Take one published spectrum; returns False (and counts why) when it is not used."""
        n = len(spectrum.counts)
        width = self.n_channels
        if width is not None and n != width:
            return self._reject("channel_count_changed")
        start = spectrum.t_ns
        if start in self.folded_starts:
            return self._reject("accumulation_already_summed")
        current = self.current
        if current is not None and current.t_ns == start:
            if spectrum.real_time_s < current.real_time_s:
                return self._reject("older_than_held")
            self.current = spectrum
            return True
        if current is not None and start < current.t_ns:
            self._fold(spectrum)  # a late period: it is complete, sum it now
        else:
            if current is not None:
                self._fold(current)
            self.current = spectrum
        self.first_start_ns = start if self.first_start_ns is None else min(
            self.first_start_ns, start
        )  # fmt: skip
        return True

    @property
    def n_channels(self) -> int | None:
        if self.folded_counts is not None:
            return int(self.folded_counts.size)
        return len(self.current.counts) if self.current is not None else None

    def counts(self) -> np.ndarray:
        """The summed counts per channel (int64); empty before any spectrum."""
        total = (
            self.folded_counts.copy()
            if self.folded_counts is not None
            else np.zeros(self.n_channels or 0, dtype=np.int64)
        )
        if self.current is not None:
            total += np.asarray(self.current.counts, dtype=np.int64)
        return total

    @property
    def live_time_s(self) -> float:
        return self.folded_live_s + (self.current.live_time_s if self.current else 0.0)

    @property
    def real_time_s(self) -> float:
        return self.folded_real_s + (self.current.real_time_s if self.current else 0.0)

    @property
    def accumulations(self) -> int:
        """How many distinct accumulations (periods or plugs) are in the sum."""
        return len(self.folded_starts) + (1 if self.current is not None else 0)

    @property
    def latest(self) -> Spectrum | None:
        """The newest accumulation's message (its calibration and resolution are the sum's)."""
        return self.current

    def _fold(self, spectrum: Spectrum) -> None:
        counts = np.asarray(spectrum.counts, dtype=np.int64)
        if self.folded_counts is None:
            self.folded_counts = counts.copy()
        else:
            self.folded_counts += counts
        self.folded_live_s += spectrum.live_time_s
        self.folded_real_s += spectrum.real_time_s
        self.folded_starts.add(spectrum.t_ns)

    def _reject(self, reason: str) -> bool:
        self.rejected[reason] = self.rejected.get(reason, 0) + 1
        return False
