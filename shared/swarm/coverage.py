"""How much of a survey area a set of tracks covered. Pure.

Why cells and not lanes: "the area was covered" must be judged from where the drones really
flew (the world's true tracks), not from the plan's bookkeeping that decided they were done.
The area is cut into square cells of the line spacing; a cell is covered when a track point
lies in it. A lawnmower flown at that spacing passes through every cell of each row; a lane
skipped leaves its whole row uncovered.
"""

from __future__ import annotations

import math

import numpy as np


def area_coverage(
    points_m: np.ndarray,
    area_min_m: tuple[float, float],
    area_max_m: tuple[float, float],
    cell_m: float,
) -> float:
    """Fraction of the area's cells (cell_m squares) that hold at least one of `points_m`."""
    (e0, n0), (e1, n1) = area_min_m, area_max_m
    if not (e0 < e1 and n0 < n1) or cell_m <= 0:
        raise ValueError(f"bad survey area {area_min_m}..{area_max_m} or cell {cell_m} m")
    nx = max(1, math.floor((e1 - e0) / cell_m + 1e-9))
    ny = max(1, math.floor((n1 - n0) / cell_m + 1e-9))
    pts = np.asarray(points_m, dtype=float).reshape(-1, 2)
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    inside = (pts[:, 0] >= e0) & (pts[:, 0] <= e1) & (pts[:, 1] >= n0) & (pts[:, 1] <= n1)
    pts = pts[inside]
    if pts.size == 0:
        return 0.0
    ix = np.minimum(((pts[:, 0] - e0) / (e1 - e0) * nx).astype(int), nx - 1)
    iy = np.minimum(((pts[:, 1] - n0) / (n1 - n0) * ny).astype(int), ny - 1)
    return float(np.unique(iy * nx + ix).size / (nx * ny))
