"""Attenuating boxes (buildings) in the source plane: path length of a ray inside each box.

Why shared: the simulator's field attenuates by them and the estimator, when the caller knows
the buildings, models the same shadow; one slab-method implementation serves both.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Box:
    """An axis-aligned box (east/north extent) with a linear attenuation coefficient."""

    min_m: tuple[float, float]
    max_m: tuple[float, float]
    mu_per_m: float


def box_path_length_m(
    box_min_m: tuple[float, float],
    box_max_m: tuple[float, float],
    sx: float,
    sy: float,
    px: np.ndarray,
    py: np.ndarray,
) -> np.ndarray:
    """Length of each segment (sx, sy) → (px, py) inside the box (slab method, vectorized)."""
    t_lo = np.zeros(np.broadcast(px, py).shape)
    t_hi = np.ones_like(t_lo)
    for s, p, lo, hi in (
        (sx, px, box_min_m[0], box_max_m[0]),
        (sy, py, box_min_m[1], box_max_m[1]),
    ):
        d = p - s
        parallel = d == 0.0
        safe = np.where(parallel, 1.0, d)
        t1 = (lo - s) / safe
        t2 = (hi - s) / safe
        inside_slab = lo <= s <= hi
        near = np.where(parallel, -np.inf if inside_slab else np.inf, np.minimum(t1, t2))
        far = np.where(parallel, np.inf if inside_slab else -np.inf, np.maximum(t1, t2))
        t_lo = np.maximum(t_lo, near)
        t_hi = np.minimum(t_hi, far)
    length = np.hypot(px - sx, py - sy)
    return np.clip(t_hi - t_lo, 0.0, None) * length


def transmission(
    boxes: tuple[Box, ...], sx: float, sy: float, px: np.ndarray, py: np.ndarray
) -> np.ndarray:
    """exp(−Σ_j μ_j z_j) along each ray source → point."""
    exponent = np.zeros(np.broadcast(px, py).shape)
    for b in boxes:
        exponent -= b.mu_per_m * box_path_length_m(b.min_m, b.max_m, sx, sy, px, py)
    return np.exp(exponent)
