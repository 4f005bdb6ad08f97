"""The ground station's live source estimate: re-run at most once a period, off the event loop.

Why a worker process and not a thread: the estimator is numpy with Python between the calls, so
in a thread it would hold the GIL for most of a run and the recorder's event loop would lag by
as much. The loop awaits each run before it may start the next (never a queue of runs), and
starts one only when new measurements arrived and a full period has passed since the last
start. Time per run is bounded by the input: each channel is held in at most `max_bins`
cells (`sources.SourceInputs`), a run slower than `budget_s` halves the cells the next runs get
(merged 2 × 2 in the snapshot), and a run faster than a quarter of it doubles them again (up
to `max_bins`): a loaded machine gets coarser estimates, not a growing lag.
"""

from __future__ import annotations

import asyncio
import logging
import time
from collections.abc import Callable, Sequence
from concurrent.futures import Executor, ProcessPoolExecutor
from dataclasses import dataclass, field
from multiprocessing import get_context
from typing import Any

from services.ground_station.sources import (
    ChannelResult,
    ChannelSpec,
    EstimateOptions,
    SourceInputs,
    channel_spec,
    entries,
    estimate_all,
    reported_channels,
)
from shared.messages import (
    ChannelEstimate,
    Ellipse95,
    EstimatedSource,
    FusedMeasurement,
    Message,
    PeakReport,
    SourceEstimates,
    SwarmState,
)

log = logging.getLogger(__name__)

MAX_SOURCES = 64


@dataclass(frozen=True)
class LiveOptions:
    """Cadence and bounds of the live estimate."""

    period_s: float = 1.0
    budget_s: float = 3.0
    """A run slower than this halves the bins of the runs after it; one faster than a quarter
    of it doubles them (up to `max_bins`)."""
    cell_m: float = 0.5
    max_bins: int = 1500
    min_bins: int = 100
    estimate: EstimateOptions = field(default_factory=lambda: EstimateOptions(profile_check=False))
    """Live: ellipses from the observed information only (the products add the profile
    check, which re-fits along each axis and costs most of a run)."""

    def __post_init__(self) -> None:
        if self.period_s <= 0 or self.budget_s <= 0 or self.cell_m <= 0:
            raise ValueError(f"live estimate: period, budget and cell must be > 0: {self}")
        if not 1 <= self.min_bins <= self.max_bins:
            raise ValueError(f"live estimate: need 1 <= min_bins <= max_bins: {self}")


def identified_nuclides(report: PeakReport) -> set[str]:
    """The nuclides one peak report identifies."""
    return {n.name for n in report.nuclides}


def specs_for(
    inputs: SourceInputs,
    identified: set[str],
    counts_per_photon: Callable[[float, bool], float] | None,
) -> list[ChannelSpec]:
    """The spec of every channel the inputs hold (gross first)."""
    names = sorted(inputs.channels, key=lambda n: (n != "gross", n))
    return [
        channel_spec(n, sorted(inputs.roi_windows_keV.get(n, ())), identified, counts_per_photon)
        for n in names
    ]


def to_message(
    results: Sequence[ChannelResult],
    identified: set[str],
    *,
    t_ns: int,
    seq: int,
    mission_id: str,
    n_measurements: int,
    compute_ms: float,
) -> SourceEstimates:
    """The `SourceEstimates` of one run: every channel's sources, the reported ones marked."""
    chosen = set(reported_channels(results, identified))
    sources: list[EstimatedSource] = []
    for result in results:
        for entry in entries(result):
            sources.append(_source(entry, reported=result.spec.name in chosen))
    sources.sort(key=lambda s: -s.strength_cps_at_1m)
    channels = [
        ChannelEstimate(
            channel=r.spec.name,
            status=r.estimate.status,
            message=r.estimate.message[:1024],
            n_used=r.estimate.n_used,
            n_excluded=r.estimate.n_excluded,
            background_cps=r.estimate.background_cps,
        )
        for r in results
    ]
    return SourceEstimates(
        t_ns=t_ns,
        seq=seq,
        mission_id=mission_id[:64],
        n_measurements=n_measurements,
        compute_ms=compute_ms,
        sources=sources[:MAX_SOURCES],
        channels=channels[:MAX_SOURCES],
    )


def _source(entry: dict[str, Any], *, reported: bool) -> EstimatedSource:
    ellipse = entry["ellipse_95"]
    return EstimatedSource(
        channel=entry["channel"],
        nuclide=entry["nuclide"],
        east_m=entry["east_m"],
        north_m=entry["north_m"],
        strength_cps_at_1m=entry["strength_cps_at_1m"],
        strength_unc=entry["strength_unc"],
        channel_strength_cps_at_1m=entry["channel_strength_cps_at_1m"],
        ellipse_95=Ellipse95(ellipse["major_m"], ellipse["minor_m"], ellipse["angle_deg"]),
        significance=max(0.0, entry["significance"]) if entry["significance"] is not None else None,
        open=entry["open"],
        flags=entry["flags"][:8],
        activity_MBq=entry["activity_MBq"],
        dose_uSv_h_at_1m=entry["dose_uSv_h_at_1m"],
        reported=reported,
    )


@dataclass
class LiveSources:
    """Feeds on what the station records; publishes a `SourceEstimates` after every run."""

    publish: Callable[[SourceEstimates], None]
    mission_id: str = ""
    options: LiveOptions = field(default_factory=LiveOptions)
    counts_per_photon: Callable[[float, bool], float] | None = None
    count: Callable[[str], None] = lambda name: None
    clock: Callable[[], float] = time.monotonic
    identified: set[str] = field(default_factory=set)
    starts_m: list[tuple[float, float]] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.inputs = SourceInputs(self.options.cell_m, self.options.max_bins)
        self.max_bins = self.options.max_bins
        self.runs = 0
        self.last_run_s: float | None = None
        self._seq = 0
        self._n_at_last_run = 0

    def observe(self, key: str, message: Message) -> None:
        """A station observer: fused measurements, identifications and the brain's estimate."""
        if isinstance(message, FusedMeasurement):
            self.inputs.add(message)
        elif isinstance(message, PeakReport):
            self.identified |= identified_nuclides(message)
        elif isinstance(message, SwarmState) and message.source is not None:
            self.starts_m = [(message.source.east_m, message.source.north_m)]

    def has_news(self) -> bool:
        """New measurements since the last run started."""
        return self.inputs.n_measurements > self._n_at_last_run

    async def run(self, executor: Executor | None = None) -> None:
        """Re-estimate until cancelled: one run at a time, at most one start per period."""
        own = executor is None
        pool = executor or ProcessPoolExecutor(1, mp_context=get_context("spawn"))
        try:
            while True:
                started = self.clock()
                if self.has_news():
                    await self.run_once(pool)
                elapsed = self.clock() - started
                await asyncio.sleep(max(0.0, self.options.period_s - elapsed))
        finally:
            if own:
                pool.shutdown(wait=False, cancel_futures=True)

    async def run_once(self, executor: Executor) -> SourceEstimates | None:
        """One estimate on a snapshot of the inputs, in `executor`; publishes its message."""
        self._n_at_last_run = self.inputs.n_measurements
        data = self.inputs.snapshot(self.max_bins)
        specs = specs_for(self.inputs, self.identified, self.counts_per_photon)
        started = self.clock()
        self.last_run_s = started
        loop = asyncio.get_running_loop()
        try:
            results = await loop.run_in_executor(
                executor, estimate_all, specs, data, self.options.estimate, list(self.starts_m)
            )
        except Exception:  # a failed run is counted and logged; the next one may succeed
            self.count("source_estimate_errors")
            log.exception("source estimate failed")
            return None
        elapsed_s = self.clock() - started
        self.runs += 1
        self.count("source_estimates")
        if elapsed_s > self.options.budget_s and self.max_bins > self.options.min_bins:
            self.max_bins = max(self.options.min_bins, self.max_bins // 2)
            self.count("source_estimate_over_budget")
            fields = {"run_s": round(elapsed_s, 3), "max_bins": self.max_bins}
            log.warning("source estimate over budget, fewer bins", extra={"fields": fields})
        elif elapsed_s < self.options.budget_s / 4 and self.max_bins < self.options.max_bins:
            self.max_bins = min(self.options.max_bins, self.max_bins * 2)
        message = to_message(
            results,
            self.identified,
            t_ns=self.inputs.newest_t_ns,
            seq=self._seq,
            mission_id=self.mission_id,
            n_measurements=self.inputs.n_measurements,
            compute_ms=elapsed_s * 1e3,
        )
        self._seq += 1
        self.publish(message)
        return message
