"""The ROI set of a CZT drone, growing with what the fleet identified. Pure.

Why: a drone reports net photopeak counts only for the ROIs it has, and a nuclide one drone
identifies (say Ir-192, seen from its side of the area) must be mapped by every drone, also by
those that never saw enough of it to identify it themselves. So each CZT service listens to the
peak reports of the whole fleet (`rs/{fleet}/uas/*/sensor/*/peaks`) and adds the main lines of
every identified nuclide (`shared/spectra/roi_lines.py`) to its ROI set. Every drone hears the
same reports, so the sets converge without a coordinator; a set only grows (an ROI that came
and went would leave holes in the maps), up to the wire's 64 ROIs.
"""

from __future__ import annotations

from collections.abc import Sequence

from shared.spectra.roi_lines import roi_lines

MAX_ROIS = 64
"""`CountBatch.rois` holds at most 64."""


class RoiSet:
    """Named ROI lines (name, keV): the configured ones, then those of identified nuclides."""

    def __init__(self, base: Sequence[tuple[str, float]]) -> None:
        self.lines: list[tuple[str, float]] = list(dict.fromkeys(base))[:MAX_ROIS]
        self.nuclides: set[str] = set()
        self.version = 0
        """Bumped at every change: sessions re-place their ROIs when it moves."""

    def add_nuclide(self, nuclide: str) -> list[str]:
        """Add the main-line ROIs of `nuclide`; returns the names added (none if known).

        Raises KeyError for a nuclide the line library does not have, ValueError when the
        set is full.
        """
        if nuclide in self.nuclides:
            return []
        new = [(name, e) for name, e in roi_lines(nuclide) if name not in self.names]
        if len(self.lines) + len(new) > MAX_ROIS:
            raise ValueError(f"ROI set full ({MAX_ROIS}): {nuclide} not added")
        self.nuclides.add(nuclide)
        if new:
            self.lines += new
            self.version += 1
        return [name for name, _ in new]

    @property
    def names(self) -> set[str]:
        return {name for name, _ in self.lines}
