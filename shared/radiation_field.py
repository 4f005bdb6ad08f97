"""Radiation field models in the plane of flight: what a drone's detector counts per second.

Why one `Field` class with a vectorized `rate_cps(x_m, y_m, t_s)`: the fast simulator asks for
three points per step, the true-contour computation and the plots ask for a million, and the
fleet's world process will ask "rate at (x, y, t)" for emulated devices. The same code answers
all of them, so what is scored is what is flown.

Counting physics (docs/design.md §6): λ = Σ_k S_k e^(−μ d_k)/d_k² × e^(−Σ_j μ_j z_jk) + background
+ grid, with S_k in cps at 1 m, μ the air attenuation, z_jk the path length of the ray source k →
point through attenuating box j. Distances are clipped at `min_distance_m` so that a drone passing
over a source sees a large but finite rate (the detector is never at the source itself).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

ArrayLike = float | np.ndarray


class FieldError(ValueError):
    """A field definition or grid file is invalid; the message names the file and the array."""


@dataclass(frozen=True)
class PointSource:
    """An isotropic point source, optionally moving at constant velocity (positions at t = 0)."""

    position_m: tuple[float, float]
    strength_cps_at_1m: float
    velocity_mps: tuple[float, float] = (0.0, 0.0)

    def position_at(self, t_s: float) -> tuple[float, float]:
        """Where the source is at time `t_s` (straight line, constant velocity)."""
        return (
            self.position_m[0] + self.velocity_mps[0] * t_s,
            self.position_m[1] + self.velocity_mps[1] * t_s,
        )

    @property
    def moving(self) -> bool:
        return self.velocity_mps[0] != 0.0 or self.velocity_mps[1] != 0.0


@dataclass(frozen=True)
class BoxObstacle:
    """An axis-aligned attenuating box (e.g. a concrete building), in the plane of flight."""

    min_m: tuple[float, float]
    max_m: tuple[float, float]
    mu_per_m: float

    def path_length_m(self, sx: float, sy: float, px: np.ndarray, py: np.ndarray) -> np.ndarray:
        """Length of each segment source (sx, sy) → point (px, py) inside the box (slab method)."""
        t_lo = np.zeros(np.broadcast(px, py).shape)
        t_hi = np.ones_like(t_lo)
        for s, p, lo, hi in (
            (sx, px, self.min_m[0], self.max_m[0]),
            (sy, py, self.min_m[1], self.max_m[1]),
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


@dataclass(frozen=True)
class GridField:
    """A gridded rate map (e.g. an MCNP mesh tally at flight height), bilinear between nodes.

    Outside the grid the value of the nearest edge is used (a tally says nothing beyond its
    mesh; holding the edge value keeps the field continuous instead of inventing a cliff).
    """

    x_m: np.ndarray
    y_m: np.ndarray
    rate_cps: np.ndarray  # shape (len(y_m), len(x_m))

    @classmethod
    def load(cls, path: str | Path) -> GridField:
        """Load an `.npz` with 1-D ascending `x_m`, `y_m` and `rate_cps` of shape (ny, nx)."""
        path = Path(path)
        try:
            with np.load(path, allow_pickle=False) as data:
                arrays = {
                    k: np.asarray(data[k], dtype=float)
                    for k in ("x_m", "y_m", "rate_cps")
                    if k in data
                }
        except (OSError, ValueError) as exc:
            raise FieldError(f"{path}: cannot read grid file: {exc}") from exc
        for key in ("x_m", "y_m", "rate_cps"):
            if key not in arrays:
                raise FieldError(f"{path}: grid file lacks the array `{key}`")
        return cls.from_arrays(arrays["x_m"], arrays["y_m"], arrays["rate_cps"], where=str(path))

    @classmethod
    def from_arrays(
        cls, x_m: np.ndarray, y_m: np.ndarray, rate_cps: np.ndarray, where: str = "grid"
    ) -> GridField:
        """Validate and wrap arrays; errors name `where` and the offending array."""
        x_m, y_m, rate_cps = (np.asarray(a, dtype=float) for a in (x_m, y_m, rate_cps))
        for name, axis in (("x_m", x_m), ("y_m", y_m)):
            if axis.ndim != 1 or axis.size < 2:
                raise FieldError(f"{where}: `{name}` must be 1-D with at least 2 values")
            if not np.all(np.isfinite(axis)) or not np.all(np.diff(axis) > 0):
                raise FieldError(f"{where}: `{name}` must be finite and strictly ascending")
        if rate_cps.shape != (y_m.size, x_m.size):
            raise FieldError(
                f"{where}: `rate_cps` has shape {rate_cps.shape}, expected "
                f"(len(y_m), len(x_m)) = {(y_m.size, x_m.size)}"
            )
        if not np.all(np.isfinite(rate_cps)) or np.any(rate_cps < 0):
            raise FieldError(f"{where}: `rate_cps` must be finite and non-negative")
        return cls(x_m, y_m, rate_cps)

    def rate(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Bilinear interpolation at points (x, y) (any broadcastable shapes)."""
        fx = np.interp(x, self.x_m, np.arange(self.x_m.size, dtype=float))
        fy = np.interp(y, self.y_m, np.arange(self.y_m.size, dtype=float))
        ix = np.minimum(fx.astype(int), self.x_m.size - 2)
        iy = np.minimum(fy.astype(int), self.y_m.size - 2)
        ux = fx - ix
        uy = fy - iy
        z = self.rate_cps
        return (
            z[iy, ix] * (1 - ux) * (1 - uy)
            + z[iy, ix + 1] * ux * (1 - uy)
            + z[iy + 1, ix] * (1 - ux) * uy
            + z[iy + 1, ix + 1] * ux * uy
        )

    @property
    def extent_m(self) -> tuple[float, float, float, float]:
        return (float(self.x_m[0]), float(self.x_m[-1]), float(self.y_m[0]), float(self.y_m[-1]))


@dataclass(frozen=True)
class Field:
    """Sum of point sources (air- and box-attenuated), an optional grid, and a background."""

    sources: Sequence[PointSource] = ()
    obstacles: Sequence[BoxObstacle] = ()
    background_cps: float = 0.0
    air_mu_per_m: float = 0.0093
    grid: GridField | None = None
    min_distance_m: float = 0.1
    _static: bool = field(init=False, repr=False, default=True)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_static", not any(s.moving for s in self.sources))

    @property
    def static(self) -> bool:
        """True when the field does not change with time (no moving source)."""
        return self._static

    def rate_cps(
        self,
        x_m: ArrayLike,
        y_m: ArrayLike,
        t_s: float = 0.0,
        distance_offsets_m: np.ndarray | None = None,
    ) -> np.ndarray:
        """Expected count rate at points (x_m, y_m) and time t_s, vectorized.

        `distance_offsets_m` (shape (n_sources, *points)) perturbs each source distance: the
        seed's noise model (uniform jitter of the radius in the 1/R² law).
        """
        x = np.asarray(x_m, dtype=float)
        y = np.asarray(y_m, dtype=float)
        total = np.full(np.broadcast(x, y).shape, float(self.background_cps))
        for k, src in enumerate(self.sources):
            sx, sy = src.position_at(t_s)
            d = np.hypot(x - sx, y - sy)
            if distance_offsets_m is not None:
                d = d + distance_offsets_m[k]
            d = np.maximum(d, self.min_distance_m)
            exponent = -self.air_mu_per_m * d
            for box in self.obstacles:
                exponent = exponent - box.mu_per_m * box.path_length_m(sx, sy, x, y)
            total = total + src.strength_cps_at_1m * np.exp(exponent) / (d * d)
        if self.grid is not None:
            total = total + self.grid.rate(x, y)
        return total

    def source_positions(self, t_s: float = 0.0) -> np.ndarray:
        """(n_sources, 2) positions at time t_s."""
        return np.array([s.position_at(t_s) for s in self.sources], dtype=float).reshape(-1, 2)
