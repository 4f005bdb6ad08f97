"""Which fused measurements the ground station holds, in memory that does not grow with them.

Pure. Per UAS the held `seq`s are kept as sorted, merged half-open intervals: a stream that
arrives in order is one interval however long the mission, and each outage that is not yet
filled adds one. So the live station knows what to fetch from the drones' history
(`missing_ranges`) and which samples are duplicates without keeping the samples themselves
(those are in the recording on disk).
"""

from __future__ import annotations

from bisect import bisect_right
from dataclasses import dataclass, field


@dataclass
class FusedLedger:
    """Held seq intervals and the newest seq reported, per UAS."""

    held: dict[str, list[list[int]]] = field(default_factory=dict)
    """Per UAS: sorted, disjoint, non-adjacent [lo, hi) intervals of held seqs."""
    newest_seq: dict[str, int] = field(default_factory=dict)
    duplicates: int = 0
    count: int = 0

    def add(self, uas_id: str, seq: int) -> bool:
        """Note a received seq; False (and counted) if it was already held."""
        intervals = self.held.setdefault(uas_id, [])
        k = bisect_right(intervals, [seq, float("inf")]) - 1  # the interval starting at <= seq
        if k >= 0 and seq < intervals[k][1]:
            self.duplicates += 1
            return False
        joins_left = k >= 0 and intervals[k][1] == seq
        joins_right = k + 1 < len(intervals) and intervals[k + 1][0] == seq + 1
        if joins_left and joins_right:
            intervals[k][1] = intervals[k + 1][1]
            del intervals[k + 1]
        elif joins_left:
            intervals[k][1] = seq + 1
        elif joins_right:
            intervals[k + 1][0] = seq
        else:
            intervals.insert(k + 1, [seq, seq + 1])
        self.count += 1
        self.note_newest(uas_id, seq)
        return True

    def holds(self, uas_id: str, seq: int) -> bool:
        intervals = self.held.get(uas_id, [])
        k = bisect_right(intervals, [seq, float("inf")]) - 1
        return k >= 0 and seq < intervals[k][1]

    def note_newest(self, uas_id: str, seq: int) -> None:
        """A drone's fused stream reached `seq` (from a sample or from a `last` query)."""
        self.newest_seq[uas_id] = max(seq, self.newest_seq.get(uas_id, -1))

    def missing_ranges(self, uas_id: str, first_seq: int = 0) -> list[tuple[int, int]]:
        """Half-open [lo, hi) seq ranges of this UAS's stream from `first_seq` not yet held."""
        end = self.newest_seq.get(uas_id, -1) + 1
        ranges: list[tuple[int, int]] = []
        cursor = first_seq
        for lo, hi in self.held.get(uas_id, []):
            if hi <= cursor:
                continue
            if lo > cursor:
                ranges.append((cursor, min(lo, end)))
            cursor = max(cursor, hi)
            if cursor >= end:
                break
        if cursor < end:
            ranges.append((cursor, end))
        return [(lo, hi) for lo, hi in ranges if lo < hi]

    def lost(self, first_seq: dict[str, int] | None = None) -> int:
        """How many fused measurements are still missing, over all UAS."""
        first = first_seq or {}
        return sum(
            hi - lo for u in self.newest_seq for lo, hi in self.missing_ranges(u, first.get(u, 0))
        )

    def intervals(self) -> int:
        """How many intervals are held (the ledger's size)."""
        return sum(len(v) for v in self.held.values())
