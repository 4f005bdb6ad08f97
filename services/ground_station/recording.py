"""What the ground station keeps of a mission, and which fused measurements are still missing.

Pure: messages go in with `add`; `missing_ranges` says, per UAS, which `seq` ranges of the
fused stream have not arrived (gaps between received seqs, and the tail up to the newest seq a
drone reports; `ledger.py`). Spectra are kept as the latest message and as a per-sensor running
sum over the mission (`spectrum_sums`, see `spectrum_sum.py`), for the mission's N42 files.

The live ground station does not keep one of these (it would grow with the mission): it keeps
a `FusedLedger` and writes everything to the recording on disk; at the end the products are
computed from a `Recording` read back from the mission's MCAP files (`replay.py`).
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass, field

from services.ground_station.ledger import FusedLedger
from services.ground_station.spectrum_sum import SpectrumSum
from shared.messages import (
    FusedMeasurement,
    Message,
    Mission,
    NavFix,
    PeakReport,
    PsdSummary,
    Spectrum,
    SwarmState,
)

SensorKey = tuple[str, str]
"""(uas_id, sensor_id)."""


@dataclass
class Recording:
    """The mission's data, as the products need it."""

    mission: Mission | None = None
    fixes: dict[str, list[NavFix]] = field(default_factory=lambda: defaultdict(list))
    fused: dict[str, dict[int, FusedMeasurement]] = field(default_factory=lambda: defaultdict(dict))
    spectra: dict[SensorKey, Spectrum] = field(default_factory=dict)
    """The latest spectrum message per sensor."""
    spectrum_sums: dict[SensorKey, SpectrumSum] = field(default_factory=dict)
    """Every sensor's spectra summed over the mission."""
    peaks: dict[SensorKey, PeakReport] = field(default_factory=dict)
    psd: dict[SensorKey, PsdSummary] = field(default_factory=dict)
    swarm: list[SwarmState] = field(default_factory=list)
    ledger: FusedLedger = field(default_factory=FusedLedger)
    identified: set[str] = field(default_factory=set)
    """Every nuclide any sensor identified during the mission (the source estimate's channels)."""
    revisions: list[Mission] = field(default_factory=list)
    """Every mission revision recorded (a few per operator action: the refinement's legs)."""

    @property
    def newest_seq(self) -> dict[str, int]:
        return self.ledger.newest_seq

    @property
    def duplicates(self) -> int:
        return self.ledger.duplicates

    def add(self, message: Message) -> bool:
        """Keep a message; returns False for a fused measurement already held (a duplicate)."""
        if isinstance(message, FusedMeasurement):
            if not self.ledger.add(message.uas_id, message.seq):
                return False
            self.fused[message.uas_id][message.seq] = message
        elif isinstance(message, NavFix):
            self.fixes[message.uas_id].append(message)
        elif isinstance(message, Spectrum):
            key = (message.uas_id, message.sensor_id)
            self.spectra[key] = message
            self.spectrum_sums.setdefault(key, SpectrumSum()).add(message)
        elif isinstance(message, PeakReport):
            self.peaks[(message.uas_id, message.sensor_id)] = message
            self.identified.update(n.name for n in message.nuclides)
        elif isinstance(message, PsdSummary):
            self.psd[(message.uas_id, message.sensor_id)] = message
        elif isinstance(message, SwarmState):
            self.swarm.append(message)
        elif isinstance(message, Mission):
            self.mission = message
            self.revisions.append(message)
        return True

    def note_newest(self, uas_id: str, seq: int) -> None:
        """A drone's fused stream reached `seq` (from a sample or from a `last` query)."""
        self.ledger.note_newest(uas_id, seq)

    def missing_ranges(self, uas_id: str, first_seq: int = 0) -> list[tuple[int, int]]:
        """Half-open [lo, hi) seq ranges of this UAS's fused stream not yet held."""
        return self.ledger.missing_ranges(uas_id, first_seq)

    def lost(self, first_seq: dict[str, int] | None = None) -> int:
        """How many fused measurements are still missing, over all UAS."""
        return self.ledger.lost(first_seq)

    def sorted_fused(self) -> list[FusedMeasurement]:
        """All fused measurements in time order."""
        return sorted(
            (m for per_uas in self.fused.values() for m in per_uas.values()),
            key=lambda m: (m.t_ns, m.uas_id, m.seq),
        )
