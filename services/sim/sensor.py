"""Detector models for the fast simulator: what a member reports for one control tick.

Why sliding windows: the brain runs at 10 Hz but a count window is 0.5 s; a reading published
every tick over the trailing window keeps control latency low while giving enough counts.
Counts are drawn per simulation step as Poisson(λ·dt) (independent increments), so each window
sum is exactly Poisson with the integrated rate along the flown path, and overlapping windows are
correlated exactly as on a real detector. The reported position is the member's mean position
over the window (what fusion reports: the position at the window's mid-time).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from shared.radiation_field import Field


@dataclass(frozen=True)
class SensorWindow:
    """One reading per member: counts in the window, live time, mean position, rate."""

    counts: np.ndarray  # (n,)
    live_time_s: float
    positions_m: np.ndarray  # (n, 2)
    rate_cps: np.ndarray  # (n,)


class PoissonSensor:
    """Poisson counts in a sliding window of `window_s` (the default model)."""

    def __init__(self, n_members: int, window_s: float, dt_s: float, rng: np.random.Generator):
        self._n_slots = max(1, round(window_s / dt_s))
        self._dt_s = dt_s
        self._rng = rng
        self._counts = np.zeros((self._n_slots, n_members))
        self._pos = np.zeros((self._n_slots, n_members, 2))
        self._filled = 0
        self._index = 0

    def step(self, field: Field, t_s: float, positions_m: np.ndarray) -> None:
        """Count for one step of length dt at the members' current positions."""
        lam = field.rate_cps(positions_m[:, 0], positions_m[:, 1], t_s)
        self._counts[self._index] = self._rng.poisson(lam * self._dt_s)
        self._pos[self._index] = positions_m
        self._index = (self._index + 1) % self._n_slots
        self._filled = min(self._filled + 1, self._n_slots)

    def read(self, field: Field, t_s: float) -> SensorWindow:
        """The trailing window (shorter at the very start, with its true live time)."""
        k = self._filled
        rows = slice(None) if k == self._n_slots else slice(0, k)
        counts = self._counts[rows].sum(axis=0)
        live = k * self._dt_s
        return SensorWindow(counts, live, self._pos[rows].mean(axis=0), counts / live)


class RadiusJitterSensor:
    """The seed's noise model: each source distance jittered uniformly by ±`jitter_m`.

    The reading is the jittered rate at the member's current position; `counts` is the rate
    times the window so that estimators weighting by counts see the same window length.
    """

    def __init__(self, window_s: float, jitter_m: float, rng: np.random.Generator):
        self._window_s = window_s
        self._jitter_m = jitter_m
        self._rng = rng
        self._pos: np.ndarray | None = None

    def step(self, field: Field, t_s: float, positions_m: np.ndarray) -> None:
        self._pos = positions_m

    def read(self, field: Field, t_s: float) -> SensorWindow:
        if self._pos is None:
            raise RuntimeError("RadiusJitterSensor.read() before the first step()")
        pos = self._pos
        offsets = self._rng.uniform(
            -self._jitter_m, self._jitter_m, size=(len(field.sources), pos.shape[0])
        )
        rate = field.rate_cps(pos[:, 0], pos[:, 1], t_s, distance_offsets_m=offsets)
        return SensorWindow(rate * self._window_s, self._window_s, pos.copy(), rate)
