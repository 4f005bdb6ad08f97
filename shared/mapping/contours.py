"""Scoring a run against the true field: distance of the centre from the true contour.

Pure functions: the true contour is extracted from the field on a grid by marching squares
(contourpy, matplotlib's own contouring engine), and a point's distance to it is the distance to
the nearest segment of any of its polylines. The contour's size is its equivalent radius
√(area/π), the area being where rate ≥ level. Time-varying fields (moving sources) are scored
against the contour at the nearest sampled time.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from shared.radiation_field import Field


def contour_lines(
    x_m: np.ndarray, y_m: np.ndarray, z: np.ndarray, level: float
) -> list[np.ndarray]:
    """Polylines (each (k, 2)) of the level set z = level; z has shape (len(y), len(x))."""
    import contourpy

    gen = contourpy.contour_generator(x_m, y_m, z, line_type=contourpy.LineType.Separate)
    return [np.asarray(line, dtype=float) for line in gen.lines(level) if len(line) >= 2]


def densify(line: np.ndarray, max_segment_m: float) -> np.ndarray:
    """Insert vertices so that no segment is longer than `max_segment_m` (same polyline)."""
    seg = np.hypot(*np.diff(line, axis=0).T)
    pieces = np.maximum(1, np.ceil(seg / max_segment_m).astype(int))
    if np.all(pieces == 1):
        return line
    out = [line[:1]]
    for a, b, n in zip(line[:-1], line[1:], pieces, strict=True):
        u = np.arange(1, n + 1)[:, None] / n
        out.append(a + u * (b - a))
    return np.concatenate(out)


def distance_to_polylines(
    points_m: np.ndarray,
    lines: Sequence[np.ndarray],
    max_segment_m: float = 0.25,
    candidates: int = 8,
) -> np.ndarray:
    """Euclidean distance from each point (m, 2) to the nearest segment of the polylines.

    Lines are densified to segments ≤ `max_segment_m`; the `candidates` nearest vertices (found
    by a chunked |p − v|² matrix product, which is cheaper than importing a k-d tree for the few
    thousand points of a run) nominate their adjacent segments, and the exact point-to-segment
    distance is taken over those. The result is exact when the nearest segment is nominated,
    and never more than max_segment_m/2 too large otherwise.
    """
    points = np.asarray(points_m, dtype=float).reshape(-1, 2)
    if not lines:
        return np.full(points.shape[0], np.inf)
    lines = [densify(np.asarray(ln, dtype=float), max_segment_m) for ln in lines]
    verts = np.concatenate(lines)
    ends = np.cumsum([len(ln) for ln in lines])
    starts = ends - np.array([len(ln) for ln in lines])
    is_first = np.zeros(len(verts), dtype=bool)
    is_first[starts] = True
    is_last = np.zeros(len(verts), dtype=bool)
    is_last[ends - 1] = True
    k = min(candidates, len(verts))
    idx = _nearest_vertices(points, verts, k)
    best = np.full(points.shape[0], np.inf)
    for seg_start, valid in ((idx - 1, ~is_first[idx]), (idx, ~is_last[idx])):
        a_i = np.where(valid, seg_start, idx)
        b_i = np.where(valid, seg_start + 1, idx)
        a = verts[a_i]
        ab = verts[b_i] - a
        ab2 = np.maximum(np.einsum("pkj,pkj->pk", ab, ab), 1e-18)
        ap = points[:, None, :] - a
        u = np.clip(np.einsum("pkj,pkj->pk", ap, ab) / ab2, 0.0, 1.0)
        diff = ap - u[..., None] * ab
        best = np.minimum(best, np.sqrt(np.einsum("pkj,pkj->pk", diff, diff)).min(axis=1))
    return best


def _nearest_vertices(points: np.ndarray, verts: np.ndarray, k: int) -> np.ndarray:
    """Indices (m, k) of the k nearest vertices of each point (unordered)."""
    v2 = np.einsum("ij,ij->i", verts, verts)
    out = np.empty((points.shape[0], k), dtype=np.intp)
    rows = max(1, 500_000 // max(1, verts.shape[0]))
    for start in range(0, points.shape[0], rows):
        p = points[start : start + rows]
        d2 = v2[None, :] - 2.0 * (p @ verts.T)  # + |p|², constant per row
        if k < verts.shape[0]:
            out[start : start + rows] = np.argpartition(d2, k - 1, axis=1)[:, :k]
        else:
            out[start : start + rows] = np.arange(k)[None, :]
    return out


def equivalent_radius_m(x_m: np.ndarray, y_m: np.ndarray, z: np.ndarray, level: float) -> float:
    """√(area/π) of the region z ≥ level (cell-centred count on the grid)."""
    dx = float(np.mean(np.diff(x_m)))
    dy = float(np.mean(np.diff(y_m)))
    area = float(np.count_nonzero(z >= level)) * dx * dy
    return math.sqrt(area / math.pi)


def evaluation_grid(
    points_m: np.ndarray, field: Field, margin_m: float, max_cells: int
) -> tuple[np.ndarray, np.ndarray]:
    """A square-celled grid covering the points, the sources, obstacles and grid data."""
    pts = [np.asarray(points_m, dtype=float).reshape(-1, 2)]
    for t in (0.0,):
        pts.append(field.source_positions(t))
    for box in field.obstacles:
        pts.append(np.array([box.min_m, box.max_m]))
    allp = np.concatenate([p for p in pts if p.size])
    allp = allp[np.all(np.isfinite(allp), axis=1)]
    lo = allp.min(axis=0) - margin_m
    hi = allp.max(axis=0) + margin_m
    step = max(float(np.max(hi - lo)) / max_cells, 0.02)
    x = np.arange(lo[0], hi[0] + step, step)
    y = np.arange(lo[1], hi[1] + step, step)
    return x, y


def contour_metrics(
    field: Field,
    t_s: np.ndarray,
    centers_m: np.ndarray,
    level_cps: float,
    sample_dt_s: float = 1.0,
    max_cells: int = 400,
) -> dict[str, float | None]:
    """time_to_contour_s, contour_rmse_m, contour_rel_rmse, equivalent_radius_m.

    "Reached" is the first time the centre is within 2 % of the equivalent radius of the
    contour (or crosses it); the RMS is over all samples from then on.
    """
    centers = np.asarray(centers_m, dtype=float)
    size = float(np.ptp(centers[np.all(np.isfinite(centers), axis=1)], axis=0).max())
    margin = max(20.0, 0.5 * size)
    x, y = evaluation_grid(centers, field, margin, max_cells if field.static else max_cells // 2)
    gx, gy = np.meshgrid(x, y)
    if field.static:
        sample_times = np.array([0.0])
    else:
        sample_times = np.arange(0.0, float(t_s[-1]) + sample_dt_s, sample_dt_s)
    which = np.clip(np.rint(t_s / sample_dt_s).astype(int), 0, len(sample_times) - 1)
    if field.static:
        which[:] = 0
    dist = np.full(len(t_s), np.inf)
    radii = []
    for j, ts in enumerate(sample_times):
        sel = np.nonzero(which == j)[0]
        if sel.size == 0:
            continue
        z = field.rate_cps(gx, gy, float(ts))
        lines = contour_lines(x, y, z, level_cps)
        radii.append(equivalent_radius_m(x, y, z, level_cps))
        dist[sel] = distance_to_polylines(centers[sel], lines)
    r_eq = float(np.mean(radii)) if radii else 0.0
    out: dict[str, float | None] = {
        "equivalent_radius_m": r_eq,
        "time_to_contour_s": None,
        "contour_rmse_m": None,
        "contour_rel_rmse": None,
        "contour_max_error_m": None,
    }
    if r_eq <= 0 or not np.any(np.isfinite(dist)):
        return out
    rate_at_c = field.rate_cps(centers[:, 0], centers[:, 1], 0.0) if field.static else None
    reached = dist <= 0.02 * r_eq
    if rate_at_c is not None:
        side = rate_at_c >= level_cps
        reached |= np.concatenate([[False], side[1:] != side[:-1]])
    hits = np.nonzero(reached)[0]
    if hits.size == 0:
        return out
    first = int(hits[0])
    tail = dist[first:]
    tail = tail[np.isfinite(tail)]  # rows where no member's position is known (a gap)
    if tail.size == 0:
        return out
    rmse = float(np.sqrt(np.mean(tail * tail)))
    out.update(
        time_to_contour_s=float(t_s[first]),
        contour_rmse_m=rmse,
        contour_rel_rmse=rmse / r_eq,
        contour_max_error_m=float(tail.max()),
    )
    return out


def path_lengths_m(members_m: np.ndarray) -> np.ndarray:
    """Flown path length of each member (NaN rows — a lost member — are skipped)."""
    d = np.diff(members_m, axis=0)
    seg = np.hypot(d[..., 0], d[..., 1])
    return np.nansum(seg, axis=0)
