"""Source estimates from the fused measurements the ground station holds. Pure: no I/O, no clock.

Why binned per channel: the live estimate runs every second on everything received so far;
holding each channel as counts and live time summed per spatial cell (live-time-weighted mean
position) makes a snapshot O(cells), caps the estimator's input at `max_bins` whatever the
mission's length, and loses little (a 0.1 s window already spans 0.2 m of flight).

Channels (docs/localization.md, "At the ground station"):

- `gross`: the CZT's gross counts;
- one per nuclide whose ROIs the CZT batches carry (`cs137_662` → `Cs137`; a nuclide's ROIs are
  summed, e.g. `co60_1173` + `co60_1332`): the counts in those energy windows, with the
  continuum the sensor estimated under the peaks (counts − net counts, summed, clipped at 0) as
  the fit's known offset, so that another nuclide's Compton continuum is not taken for a
  source of this one, and the variance of that estimate (net variance − counts: the side
  windows' share) as the offset's variance, so that its noise is not taken for sources either.
  A sensor that sends no net counts (net fields all 0 with counts > 0) gives offset 0 and
  variance 0: its channel is gross ROI counts;
- `neutron`: the CLYC's neutron counts.

Left out: stale measurements (position held), fixes other than RTK fixed, windows without
live time.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any

import numpy as np

from shared.localization import Channel, Estimate, EstimatorConfig, Measurements, estimate_sources
from shared.localization.activity import counts_per_decay_at_1m, dose_rate_usv_h_per_mbq_at_1m
from shared.localization.air import mu_per_m_of_lines
from shared.localization.entries import source_entry
from shared.localization.obstacles import Box
from shared.mapping.rate_map import is_sensor_kind
from shared.messages import FusedMeasurement, RoiCounts

GROSS = "gross"
NEUTRON = "neutron"
CS137 = "Cs137"
RTK = "rtk_fixed"
MAIN_LINE_MIN_KEV = 100.0

CountsPerPhoton = Callable[[float, tuple[float, float] | None], float]
"""The CZT's counts per incident photon at an energy (keV): with a window (lo, hi keV), the net
counts the sensor's side-window subtraction reports in that ROI; without, all the counts of its
spectrum (its gross rate). The launcher passes the detector model it knows."""


@lru_cache(maxsize=1)
def _library_names() -> dict[str, str]:
    from shared.spectra.library import load_library

    return {name.lower(): name for name in load_library().names}


def _lines_of(nuclide: str) -> list[tuple[float, float]]:
    from shared.spectra.library import load_library

    return load_library().lines_of(nuclide)


def canonical_nuclides(names: Iterable[str]) -> set[str]:
    """Identified names as line-library keys (`Cs-137`, `cs137` → `Cs137`); others dropped."""
    library = _library_names()
    return {n for name in names if (n := library.get(name.replace("-", "").lower()))}


def roi_nuclide(roi_name: str) -> str | None:
    """The line-library nuclide an ROI belongs to, from its name (`cs137_662` → `Cs137`)."""
    return _library_names().get(roi_name.split("_", 1)[0].lower())


@dataclass(frozen=True)
class ChannelSpec:
    """What the estimator and the products need to know of one channel."""

    name: str
    nuclide: str | None
    """The nuclide its counts come from (None: gross or neutron)."""
    air_mu_per_m: float
    to_gross: float = 1.0
    """Channel strength → CZT gross strength at 1 m (1 when unknown or for gross)."""
    cps_at_1m_per_mbq: float | None = None
    """Channel counts/s at 1 m per MBq of the nuclide (None: response unknown)."""
    dose_uSv_h_per_mbq: float | None = None


def channel_spec(
    name: str,
    roi_windows_keV: Sequence[tuple[float, float]],
    identified: Iterable[str],
    counts_per_photon: CountsPerPhoton | None,
) -> ChannelSpec:
    """The spec of a channel: air attenuation at its lines and, with a detector model, the
    factors to the gross strength, activity and dose (docs/localization.md §5)."""
    if name == NEUTRON:
        return ChannelSpec(name, None, 0.0)
    if name == GROSS:
        found = sorted(canonical_nuclides(identified))
        nuclide = found[0] if len(found) == 1 else CS137
        return ChannelSpec(name, None, _air_mu(nuclide))
    lines = _lines_of(name)
    counted = [(e, i) for e, i in lines if any(lo <= e < hi for lo, hi in roi_windows_keV)]
    spec = ChannelSpec(name, name, _air_mu(name))
    if counts_per_photon is None or not counted:
        return spec

    rois = same_roi_windows(roi_windows_keV)

    def net(e: float) -> float:
        # every line's net in every ROI of the channel, as a check source would calibrate it:
        # the photopeak inside the window minus what its tail and continuum put into the side
        # windows (a window seen in several placements counts once, at their mean response)
        return sum(sum(counts_per_photon(e, w) for w in windows) / len(windows) for windows in rois)

    def gross(e: float) -> float:
        return counts_per_photon(e, None)

    per_bq = counts_per_decay_at_1m(lines, net)
    # the gross equivalent counts every line of the nuclide, X-rays too, as a bare source emits
    # them and the emulated world sends them (Cs-137's 32 keV Ba X-rays add ~20 % to its gross)
    gross_per_bq = counts_per_decay_at_1m(lines, gross)
    if per_bq <= 0:
        return spec
    return ChannelSpec(
        name,
        name,
        spec.air_mu_per_m,
        to_gross=gross_per_bq / per_bq,
        cps_at_1m_per_mbq=per_bq * 1e6,
        dose_uSv_h_per_mbq=dose_rate_usv_h_per_mbq_at_1m(lines),
    )


def same_roi_windows(
    windows_keV: Iterable[tuple[float, float]],
) -> list[list[tuple[float, float]]]:
    """Windows grouped into ROIs: overlapping windows are one ROI placed differently over the
    mission (another resolution model, a restarted sensor), distinct lines do not overlap."""
    groups: list[list[tuple[float, float]]] = []
    for lo, hi in sorted(windows_keV):
        if groups and lo < max(h for _, h in groups[-1]):
            groups[-1].append((lo, hi))
        else:
            groups.append([(lo, hi)])
    return groups


def _air_mu(nuclide: str) -> float:
    lines = [(e, i) for e, i in _lines_of(nuclide) if e >= MAIN_LINE_MIN_KEV]
    return mu_per_m_of_lines(lines or _lines_of(nuclide))


def roi_channels(rois: Iterable[RoiCounts]) -> dict[str, list[RoiCounts]]:
    """The ROIs of one measurement grouped by their nuclide's channel."""
    out: dict[str, list[RoiCounts]] = {}
    for roi in rois:
        nuclide = roi_nuclide(roi.name)
        if nuclide is not None:
            out.setdefault(nuclide, []).append(roi)
    return out


def usable(m: FusedMeasurement) -> bool:
    """RTK fixed, not stale, with live time: the measurements the estimate may use."""
    return m.fix == RTK and not m.stale and m.live_time_s > 0.0


def measurement_channels(m: FusedMeasurement) -> dict[str, int]:
    """Counts per channel of one fused measurement (empty for a sensor of another kind)."""
    if is_sensor_kind(m.sensor_id, "clyc"):
        return {NEUTRON: m.neutron_counts}
    if not is_sensor_kind(m.sensor_id, "czt"):
        return {}
    out = {GROSS: m.gross_counts}
    for nuclide, rois in roi_channels(m.rois).items():
        out[nuclide] = sum(r.counts for r in rois)
    return out


def net_measured(roi: RoiCounts) -> bool:
    """Whether the sensor sent net counts for this ROI: an older sensor leaves every net field
    at 0 even when the window has counts (a measured net of exactly 0 has `net_var` > 0)."""
    return not (
        roi.counts > 0 and roi.net_counts == 0 and roi.net_var == 0 and roi.net_rate_cps == 0
    )


def continuum_counts(rois: Iterable[RoiCounts]) -> float:
    """The continuum the sensor estimated under a nuclide's ROIs: Σ (counts − net counts),
    clipped at 0. ROIs without net counts add 0: their continuum is unknown, not zero, and 0
    leaves the channel the gross ROI counts such a sensor measures (no guessed continuum)."""
    total = sum(r.counts - r.net_counts for r in rois if net_measured(r))
    return max(float(total), 0.0)


def continuum_var_counts(rois: Iterable[RoiCounts]) -> float:
    """The variance of `continuum_counts`: Σ (net variance − counts) over the ROIs with net
    counts, the side windows' counts propagated (`docs/czt.md`), clipped at 0 per ROI (float
    rounding). The ROI's own counts are the fit's Poisson part; this is the extra noise the
    subtracted continuum brings, about as large as the continuum itself."""
    return float(sum(max(r.net_var - r.counts, 0.0) for r in rois if net_measured(r)))


def measurement_offsets(m: FusedMeasurement) -> dict[str, float]:
    """Known offset counts per channel of one fused measurement (the channels of
    `measurement_channels`): the continuum for nuclide channels, 0 for gross and neutrons."""
    return _per_channel(m, continuum_counts)


def measurement_offset_vars(m: FusedMeasurement) -> dict[str, float]:
    """The variance of each channel's offset (`measurement_offsets`): 0 but for nuclide
    channels with net counts."""
    return _per_channel(m, continuum_var_counts)


def _per_channel(
    m: FusedMeasurement, of_rois: Callable[[Iterable[RoiCounts]], float]
) -> dict[str, float]:
    """`of_rois` of each nuclide channel's ROIs, 0 for the other channels of `m`."""
    out = dict.fromkeys(measurement_channels(m), 0.0)
    if is_sensor_kind(m.sensor_id, "czt"):
        for nuclide, rois in roi_channels(m.rois).items():
            out[nuclide] = of_rois(rois)
    return out


CELL_FIELDS = 7
"""Per cell: counts, live time, east·t, north·t, up·t, offset counts, offset variance."""


@dataclass
class ChannelBins:
    """One channel's measurements summed per square cell; coarsened (cell × 2) past `max_bins`.

    Per cell: counts, live time, live-time-weighted sums of east, north, up, offset counts and
    their variance (independent windows: variances add).
    """

    cell_m: float
    max_bins: int
    cells: dict[tuple[int, int], list[float]] = field(default_factory=dict)
    n_added: int = 0
    n_excluded: int = 0

    def add(
        self,
        east_m: float,
        north_m: float,
        up_m: float,
        live_s: float,
        counts: int,
        offset_counts: float = 0.0,
        offset_var_counts: float = 0.0,
    ) -> None:
        """Add one measurement (already checked usable)."""
        key = (math.floor(east_m / self.cell_m), math.floor(north_m / self.cell_m))
        cell = self.cells.get(key)
        if cell is None:
            self.cells[key] = [float(counts), live_s, east_m * live_s, north_m * live_s,
                               up_m * live_s, offset_counts, offset_var_counts]  # fmt: skip
            if len(self.cells) > self.max_bins:
                self._coarsen()
        else:
            cell[0] += counts
            cell[1] += live_s
            cell[2] += east_m * live_s
            cell[3] += north_m * live_s
            cell[4] += up_m * live_s
            cell[5] += offset_counts
            cell[6] += offset_var_counts
        self.n_added += 1

    def _coarsen(self) -> None:
        """Keep the memory bound: merge cells 2 × 2 until at most `max_bins` are held."""
        self.cells, self.cell_m = _merged(self.cells, self.cell_m, self.max_bins)

    def arrays(self, max_bins: int | None = None) -> BinnedChannel:
        """A snapshot: one row per cell (live-time-weighted mean positions), merged 2 × 2 until
        at most `max_bins` rows (the held cells stay as they are)."""
        cells, cell_m = self.cells, self.cell_m
        if max_bins is not None:
            cells, cell_m = _merged(cells, cell_m, max_bins)
        table = np.array(list(cells.values()), dtype=float).reshape(-1, CELL_FIELDS)
        live = table[:, 1]
        return BinnedChannel(
            east_m=table[:, 2] / live,
            north_m=table[:, 3] / live,
            up_m=table[:, 4] / live,
            live_time_s=live,
            counts=table[:, 0],
            offset_counts=table[:, 5],
            offset_var_counts=table[:, 6],
            n_measurements=self.n_added,
            n_excluded=self.n_excluded,
            cell_m=cell_m,
        )


def _merged(
    cells: dict[tuple[int, int], list[float]], cell_m: float, max_bins: int
) -> tuple[dict[tuple[int, int], list[float]], float]:
    """The cells merged 2 × 2 (cell size doubled) until at most `max_bins` remain."""
    while len(cells) > max_bins:
        cell_m *= 2.0
        merged: dict[tuple[int, int], list[float]] = {}
        for (i, j), cell in cells.items():
            into = merged.get((i // 2, j // 2))
            if into is None:
                merged[(i // 2, j // 2)] = list(cell)
            else:
                for k in range(CELL_FIELDS):
                    into[k] += cell[k]
        cells = merged
    return cells, cell_m


@dataclass(frozen=True)
class BinnedChannel:
    """What the estimator gets for one channel (arrays of one row per cell)."""

    east_m: np.ndarray
    north_m: np.ndarray
    up_m: np.ndarray
    live_time_s: np.ndarray
    counts: np.ndarray
    offset_counts: np.ndarray
    """Known counts per cell from neither this channel's sources nor its background."""
    offset_var_counts: np.ndarray
    """Variance of `offset_counts` (0: exact)."""
    n_measurements: int
    n_excluded: int
    cell_m: float


@dataclass
class SourceInputs:
    """Every channel's bins, fed one fused measurement at a time (the ground station's copy)."""

    cell_m: float = 0.5
    max_bins: int = 2000
    channels: dict[str, ChannelBins] = field(default_factory=dict)
    roi_windows_keV: dict[str, set[tuple[float, float]]] = field(default_factory=dict)
    n_measurements: int = 0
    newest_t_ns: int = 0

    def add(self, m: FusedMeasurement) -> None:
        """Take one fused measurement into every channel it counts in."""
        self.n_measurements += 1
        self.newest_t_ns = max(self.newest_t_ns, m.t_ns)
        counts = measurement_channels(m)
        offsets = measurement_offsets(m)
        offset_vars = measurement_offset_vars(m)
        if is_sensor_kind(m.sensor_id, "czt"):  # the channels count CZT ROIs only
            for nuclide, rois in roi_channels(m.rois).items():
                self.roi_windows_keV.setdefault(nuclide, set()).update(
                    (r.lo_keV, r.hi_keV) for r in rois
                )
        ok = usable(m)
        for name, n in counts.items():
            bins = self.channels.get(name)
            if bins is None:
                bins = self.channels[name] = ChannelBins(self.cell_m, self.max_bins)
            if ok:
                bins.add(
                    m.east_m, m.north_m, m.up_m, m.live_time_s, n, offsets[name], offset_vars[name]
                )
            else:
                bins.n_excluded += 1

    def snapshot(self, max_bins: int | None = None) -> dict[str, BinnedChannel]:
        """Each channel's arrays now, at most `max_bins` rows each (channels with no usable
        measurement yet are empty)."""
        return {name: bins.arrays(max_bins) for name, bins in self.channels.items()}


@dataclass(frozen=True)
class EstimateOptions:
    """How the ground station estimates: source plane, sources per channel, known buildings."""

    source_plane_up_m: float | None = 0.0
    """Height of the sources' plane (local up, m); None: the flight plane (distances in 2-D,
    as in the planar field the emulated world computes)."""
    k_max: int = 4
    obstacles: tuple[Box, ...] = ()
    profile_check: bool = True


@dataclass(frozen=True)
class ChannelResult:
    """One channel's estimate, with the spec it was made with."""

    spec: ChannelSpec
    estimate: Estimate
    n_measurements: int


def estimate_channel(
    spec: ChannelSpec,
    data: BinnedChannel,
    options: EstimateOptions,
    starts_m: Sequence[tuple[float, float]] = (),
) -> ChannelResult:
    """The estimator on one channel's bins (never raises on bad or too little data)."""
    flat = options.source_plane_up_m is None
    meas = Measurements.from_arrays(
        data.east_m,
        data.north_m,
        data.live_time_s,
        data.counts,
        up_m=0.0 if flat else data.up_m,
        offset_counts=data.offset_counts,
        offset_var_counts=data.offset_var_counts,
    )
    config = EstimatorConfig(
        k_max=options.k_max,
        source_plane_up_m=0.0 if flat else float(options.source_plane_up_m or 0.0),
        profile_check=options.profile_check,
    )
    channel = Channel(air_mu_per_m=spec.air_mu_per_m, obstacles=options.obstacles)
    estimate = estimate_sources(meas, channel, config, starts_m)
    if data.n_excluded:
        estimate = _with_excluded(estimate, data.n_excluded)
    return ChannelResult(spec, estimate, data.n_measurements)


def _with_excluded(estimate: Estimate, n_excluded: int) -> Estimate:
    from dataclasses import replace

    return replace(estimate, n_excluded=estimate.n_excluded + n_excluded)


def estimate_all(
    specs: Sequence[ChannelSpec],
    data: dict[str, BinnedChannel],
    options: EstimateOptions,
    starts_m: Sequence[tuple[float, float]] = (),
) -> list[ChannelResult]:
    """Every channel in turn (the worker's whole job: picklable in, picklable out)."""
    return [estimate_channel(s, data[s.name], options, starts_m) for s in specs if s.name in data]


def entries(result: ChannelResult) -> list[dict[str, Any]]:
    """`sources_estimated` entries of one channel (strength as CZT gross at 1 m)."""
    spec = result.spec
    out = []
    for s in result.estimate.sources:
        activity = dose = None
        if spec.cps_at_1m_per_mbq:
            activity = s.strength_cps_at_1m / spec.cps_at_1m_per_mbq
            if spec.dose_uSv_h_per_mbq is not None:
                dose = activity * spec.dose_uSv_h_per_mbq
        out.append(
            source_entry(
                s,
                channel=spec.name,
                nuclide=spec.nuclide,
                to_gross=spec.to_gross,
                activity_MBq=activity,
                dose_uSv_h_at_1m=dose,
            )
        )
    return out


def reported_channels(results: Sequence[ChannelResult], identified: Iterable[str]) -> list[str]:
    """The channels the products list: each identified nuclide's channel that found a source;
    the gross channel when none did (then the nuclide is unknown: null)."""
    known = canonical_nuclides(identified)
    chosen = [
        r.spec.name
        for r in results
        if r.spec.nuclide is not None and r.spec.nuclide in known and r.estimate.sources
    ]
    return chosen or [GROSS]


def reported_entries(
    results: Sequence[ChannelResult], identified: Iterable[str]
) -> list[dict[str, Any]]:
    """`sources_estimated`: the reported channels' sources, strongest first; a nuclide source
    that is unambiguously a gross-channel source takes that one's position (gross_positions)."""
    from services.ground_station.gross_positions import adopt_gross_positions

    chosen = set(reported_channels(results, identified))
    out = [e for r in results if r.spec.name in chosen for e in entries(r)]
    gross = next((r for r in results if r.spec.name == GROSS), None)
    if GROSS in chosen or gross is None:
        out = [{**e, "position_channel": e["channel"]} for e in out]
    else:
        specs = {r.spec.name: r.spec for r in results if r.spec.name in chosen}
        out = adopt_gross_positions(
            out,
            entries(gross),
            {n: _mbq_per_gross_cps(s) for n, s in specs.items()},
            {n: s.dose_uSv_h_per_mbq for n, s in specs.items()},
        )
    out.sort(key=lambda e: -e["strength_cps_at_1m"])
    return out


def _mbq_per_gross_cps(spec: ChannelSpec) -> float | None:
    """MBq per gross cps at 1 m of the channel's nuclide (None: no detector model)."""
    if not spec.cps_at_1m_per_mbq:
        return None
    return 1.0 / (spec.cps_at_1m_per_mbq * spec.to_gross)
