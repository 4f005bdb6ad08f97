"""The count-rate map estimated from the fused measurements, and its contour. Pure.

Each fused measurement is `c` counts in `t` s of live time at a point (local ENU). The map is
made in two kernel steps, both computed as Gaussian convolutions of values deposited on a
regular grid by bilinear (cloud-in-cell) binning — the "binned kernel estimator"
(M. P. Wand, J. Comput. Graph. Stat. 3 (1994) 433–445): O(cells), independent of the number
of measurements.

1. Pooling (σ = `pool_m`, 1 m): each measurement's rate is re-estimated from its neighbours
   as Σ K c / Σ K t, the kernel-weighted Poisson maximum-likelihood rate of a locally constant
   field. It weighs every window by its exposure, needs no special case for windows with zero
   counts, and turns 0.1 s windows of a few counts into rates good enough to take the log of.
2. Interpolation (σ = `bandwidth_m`, 2.5 m): local-linear regression of the log of those
   rates, weighted by live time (Fan & Gijbels, "Local Polynomial Modelling and Its
   Applications", 1996). Log, because rates fall off exponentially (air) and as 1/R², so the
   log is nearly linear between flight lines where the rate is not; local-*linear*, because
   flight lines sample the plane very unevenly and a local mean (inverse-distance weighting,
   Nadaraya–Watson) is then pulled towards the nearer line. For a 1/R² field the log is
   harmonic in the plane, so the estimator's second-order bias ½σ²∇²(ln λ) vanishes. A small
   ridge on the slopes keeps a cell seen from one straight line only well-posed (it falls back
   to the local mean across the line).

Cells farther than `mask_radius_m` from every measurement are NaN: the map says nothing where
nobody flew. The contour is marching squares (contourpy, via `shared.mapping.contours`) on the
log rate. Measured on a spiral survey of a 1/R² source (tests/shared/mapping/test_rate_map.py):
the estimated 500 cps contour is within 1 % (rms) of the true one for 5 m between turns, 1.2 %
for 8 m.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from shared.messages import FusedMeasurement

GROSS = "gross"


@dataclass(frozen=True)
class MapOptions:
    """How the map is gridded and smoothed."""

    pool_m: float = 1.0
    """σ of the pooling kernel (step 1): a few windows along a track and across the formation."""
    bandwidth_m: float = 2.5
    """σ of the interpolation kernel (step 2): about half the spacing of the flight lines, and
    below the blur of the field itself at flight altitude (≈ the height, 10 m)."""
    ridge: float = 0.05
    """Slope penalty, in units of the kernel's weight × σ²."""
    floor_cps: float = 0.01
    """Pooled rates below this (zero counts far from anything) are taken as this before the log."""
    mask_radius_m: float = 4.0
    """Cells farther than this from every measurement are left empty (NaN)."""
    max_cells: int = 400
    """Cells along the longer side of the map, at most."""
    min_cell_m: float = 0.25

    def __post_init__(self) -> None:
        sizes = (self.pool_m, self.bandwidth_m, self.mask_radius_m, self.min_cell_m, self.floor_cps)
        if not all(v > 0 for v in sizes) or self.ridge < 0:
            raise ValueError(f"map kernels, mask, cell and floor must be > 0, ridge >= 0: {self}")
        if self.max_cells < 8:
            raise ValueError(f"a map needs at least 8 cells a side, got {self.max_cells}")


@dataclass(frozen=True)
class Samples:
    """The measurements a map is made from: counts in live time at local ENU points."""

    east_m: np.ndarray
    north_m: np.ndarray
    counts: np.ndarray
    live_time_s: np.ndarray
    roi: str

    def __len__(self) -> int:
        return int(self.east_m.size)


@dataclass(frozen=True)
class RateMap:
    """A regular grid of estimated rates (cps); NaN where no measurement is near."""

    east_m: np.ndarray
    """Cell centres, shape (nx,)."""
    north_m: np.ndarray
    """Cell centres, shape (ny,)."""
    rate_cps: np.ndarray
    """Shape (ny, nx): row k is north_m[k]."""
    cell_m: float
    roi: str
    n_measurements: int

    def peak(self) -> tuple[float, float, float]:
        """(east_m, north_m, rate_cps) of the highest mapped cell."""
        if not np.isfinite(self.rate_cps).any():
            raise ValueError("the map has no mapped cell")
        k = int(np.nanargmax(self.rate_cps))
        row, col = divmod(k, self.rate_cps.shape[1])
        return float(self.east_m[col]), float(self.north_m[row]), float(self.rate_cps[row, col])


def is_sensor_kind(sensor_id: str, kind: str) -> bool:
    """Sensor ids are `{kind}-{serial}` (shared.ids.sensor_id)."""
    return sensor_id == kind or sensor_id.startswith(f"{kind}-")


def follow_counts(m: FusedMeasurement, roi: str) -> int | None:
    """Counts of the rate the swarm follows: gross, or the named ROI (None if absent)."""
    if roi == GROSS:
        return m.gross_counts
    for r in m.rois:
        if r.name == roi:
            return r.counts
    return None


def samples(measurements: Iterable[FusedMeasurement], roi: str, kind: str = "czt") -> Samples:
    """The usable measurements of one sensor kind for `roi`.

    Left out: other sensor kinds, stale positions (held, not measured), windows with no live
    time, and windows that do not carry the ROI.
    """
    rows = []
    for m in measurements:
        if not is_sensor_kind(m.sensor_id, kind) or m.stale or m.live_time_s <= 0.0:
            continue
        counts = follow_counts(m, roi)
        if counts is not None:
            rows.append((m.east_m, m.north_m, counts, m.live_time_s))
    table = np.array(rows, dtype=float).reshape(-1, 4)
    return Samples(table[:, 0], table[:, 1], table[:, 2], table[:, 3], roi)


def rate_map(data: Samples, options: MapOptions | None = None) -> RateMap:
    """The map of `data`: pooled rates, then local-linear log-rate regression (see above)."""
    from scipy.ndimage import distance_transform_edt, gaussian_filter, map_coordinates

    opts = options or MapOptions()
    if len(data) == 0:
        raise ValueError("no measurements to map")
    pts = np.column_stack([data.east_m, data.north_m])
    lo = pts.min(axis=0) - opts.mask_radius_m
    hi = pts.max(axis=0) + opts.mask_radius_m
    cell = max(opts.min_cell_m, float(np.max(hi - lo)) / opts.max_cells)
    nx, ny = (math.ceil(float(v)) + 1 for v in (hi - lo) / cell)
    shape = (ny, nx)
    local = (pts - lo) / cell  # grid coordinates: column, row

    def smoothed(values: np.ndarray, sigma_m: float) -> np.ndarray:
        grid = _deposit(local, values, shape)
        return gaussian_filter(grid, sigma_m / cell, mode="constant", truncate=4.0)

    # 1. pooled rate at each measurement
    at = [local[:, 1], local[:, 0]]
    pooled_counts = map_coordinates(smoothed(data.counts, opts.pool_m), at, order=1)
    pooled_live = map_coordinates(smoothed(data.live_time_s, opts.pool_m), at, order=1)
    z = np.log(np.maximum(pooled_counts / np.maximum(pooled_live, 1e-300), opts.floor_cps))

    # 2. local-linear fit of z about every cell centre, from kernel moments
    u, v, w = local[:, 0] * cell, local[:, 1] * cell, data.live_time_s
    s0, su, sv = (smoothed(w * f, opts.bandwidth_m) for f in (1.0, u, v))
    suu, suv, svv = (smoothed(w * f, opts.bandwidth_m) for f in (u * u, u * v, v * v))
    sz, suz, svz = (smoothed(w * z * f, opts.bandwidth_m) for f in (1.0, u, v))
    x0, y0 = np.meshgrid(cell * np.arange(nx), cell * np.arange(ny))
    penalty = opts.ridge * opts.bandwidth_m**2 * s0
    a_uu = suu - 2 * x0 * su + x0 * x0 * s0 + penalty
    a_vv = svv - 2 * y0 * sv + y0 * y0 * s0 + penalty
    a_uv = suv - x0 * sv - y0 * su + x0 * y0 * s0
    a_u, a_v = su - x0 * s0, sv - y0 * s0
    b_u, b_v = suz - x0 * sz, svz - y0 * sz
    # intercept of the 3×3 normal equations by Cramer's rule (vectorized, no per-cell solve)
    det = s0 * (a_uu * a_vv - a_uv**2) - a_u * (a_u * a_vv - a_uv * a_v) + a_v * (
        a_u * a_uv - a_uu * a_v
    )  # fmt: skip
    num = sz * (a_uu * a_vv - a_uv**2) - a_u * (b_u * a_vv - a_uv * b_v) + a_v * (
        b_u * a_uv - a_uu * b_v
    )  # fmt: skip
    far_m = distance_transform_edt(_deposit(local, w, shape) <= 0.0) * cell
    keep = (far_m <= opts.mask_radius_m) & (s0 > 1e-9 * float(w.sum())) & (np.abs(det) > 0)
    rate = np.full(shape, np.nan)
    # never beyond the pooled rates measured: a local-linear fit extrapolates where one side is
    # unsampled (the unvisited spot over a source), and cells with few points are ill-posed
    rate[keep] = np.exp(np.clip(num[keep] / det[keep], z.min(), z.max()))
    x = lo[0] + cell * np.arange(nx)
    y = lo[1] + cell * np.arange(ny)
    return RateMap(x, y, rate, cell, data.roi, len(data))


def _deposit(local: np.ndarray, values: np.ndarray | float, shape: tuple[int, int]) -> np.ndarray:
    """Cloud-in-cell: each value (at grid coordinates column, row) split over 4 cells."""
    f = local
    values = np.broadcast_to(np.asarray(values, dtype=float), (len(local),))
    i0 = np.floor(f).astype(int)
    w = f - i0
    grid = np.zeros(shape)
    for dx, dy in ((0, 0), (1, 0), (0, 1), (1, 1)):
        weight = (w[:, 0] if dx else 1 - w[:, 0]) * (w[:, 1] if dy else 1 - w[:, 1])
        np.add.at(grid, (i0[:, 1] + dy, i0[:, 0] + dx), values * weight)
    return grid


def contour_enu(rate: RateMap, level_cps: float) -> list[np.ndarray]:
    """Polylines (each (k, 2), east/north m) of the map's level set; closed ones repeat p0."""
    from shared.mapping.contours import contour_lines

    if not level_cps > 0.0:
        raise ValueError(f"contour level must be > 0 cps, got {level_cps}")
    z = np.log(np.maximum(rate.rate_cps, level_cps * 1e-9))  # NaN stays NaN: masked
    return contour_lines(rate.east_m, rate.north_m, z, math.log(level_cps))
