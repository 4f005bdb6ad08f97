"""The ROI set of a CZT drone, growing with what the fleet identified. Pure.

Why: a drone reports net photopeak counts only for the ROIs it has, and a nuclide one drone
identifies (say Ir-192, seen from its side of the area) must be mapped by every drone, also by
those that never saw enough of it to identify it themselves. So each CZT service listens to the
peak reports of the whole fleet (`rs/{fleet}/uas/*/sensor/*/peaks`) and adds the main lines of
every nuclide a CZT names in two successive reports (`ConfirmedIdentifications`;
`shared/spectra/roi_lines.py` for the lines) to its ROI set. Every drone hears the
same reports, so the sets converge without a coordinator; a set only grows (an ROI that came
and went would leave holes in the maps), up to the wire's 64 ROIs.
"""

from __future__ import annotations

from collections.abc import Sequence

from shared.spectra.roi_lines import roi_lines

MAX_ROIS = 64
"""`CountBatch.rois` holds at most 64."""
MAX_SENSORS = 256
"""Sensors whose last report the gate remembers (a bound on what the mesh can make it hold)."""


class ConfirmedIdentifications:
    """Nuclides a CZT sensor named in two successive peak reports.

    Why two: a single report of a nuclide is often a passing guess from a spectrum of few
    counts or a mixture (Zn-65's 1116 keV read in a Co-60 continuum, once); a nuclide that is
    there stays in the sliding window's reports. Only CZT reports count: the ROIs are CZT
    windows, and the CLYC's 5 % resolution mistakes mixtures (Cs-137 next to Co-60 read as
    Ag-110m's 658 keV) more often.
    """

    def __init__(self) -> None:
        self._last: dict[str, frozenset[str]] = {}

    def confirm(self, sensor_id: str, names: frozenset[str]) -> frozenset[str]:
        """The names of this report that the sensor's previous report also had."""
        if not sensor_id.startswith("czt-"):
            return frozenset()
        previous = self._last.pop(sensor_id, frozenset())
        if len(self._last) >= MAX_SENSORS:
            self._last.pop(next(iter(self._last)))
        self._last[sensor_id] = names
        return names & previous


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
