"""The fast simulator's measurement log: every step's counts per member and channel.

Why per step and not the controller's sliding windows: the windows overlap (0.5 s every 0.1 s),
so each count would enter a likelihood five times; the step counts are independent Poisson
draws at known positions, exactly what the estimator's model assumes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class MeasurementLog:
    """Arrays of shape (steps, members) (positions (steps, members, 2)); counts per channel."""

    dt_s: float
    positions_m: np.ndarray
    alive: np.ndarray
    counts: dict[str, np.ndarray]


class LogBuilder:
    """Collects rows during a run; `build` stacks them."""

    def __init__(self, dt_s: float, channels: list[str]):
        self.dt_s = dt_s
        self._pos: list[np.ndarray] = []
        self._alive: list[np.ndarray] = []
        self._counts: dict[str, list[np.ndarray]] = {c: [] for c in channels}

    def add(self, positions_m: np.ndarray, alive: np.ndarray, counts: dict[str, np.ndarray]):
        self._pos.append(np.array(positions_m, dtype=float))
        self._alive.append(alive.copy())
        for c, v in counts.items():
            self._counts[c].append(np.asarray(v, dtype=float))

    def build(self) -> MeasurementLog:
        n = self._pos[0].shape[0] if self._pos else 0
        return MeasurementLog(
            self.dt_s,
            np.array(self._pos).reshape(-1, n, 2),
            np.array(self._alive, dtype=bool).reshape(-1, n),
            {c: np.array(v).reshape(-1, n) for c, v in self._counts.items()},
        )
