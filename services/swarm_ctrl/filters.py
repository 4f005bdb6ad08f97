"""Moving averages over a time window (seed §4.1: on the gradient and on the heading).

Why a time window rather than a sample count: the brain's tick is nominally 10 Hz but ticks
jitter and stall on a lossy link; a window in seconds keeps the same smoothing. Headings are
averaged as unit vectors so that −179° and +179° average to 180°, not 0°.
"""

from __future__ import annotations

import math
from collections import deque


class VectorMovingAverage:
    """Mean of 2-D vectors sampled in the last `window_s` seconds (always keeps the newest)."""

    def __init__(self, window_s: float):
        if window_s < 0:
            raise ValueError("window_s must be >= 0")
        self.window_s = window_s
        self._samples: deque[tuple[float, float, float]] = deque()
        self._sx = 0.0
        self._sy = 0.0

    def reset(self) -> None:
        self._samples.clear()
        self._sx = self._sy = 0.0

    def update(self, t_s: float, x: float, y: float) -> tuple[float, float]:
        self._samples.append((t_s, x, y))
        self._sx += x
        self._sy += y
        while len(self._samples) > 1 and self._samples[0][0] <= t_s - self.window_s:
            _, ox, oy = self._samples.popleft()
            self._sx -= ox
            self._sy -= oy
        n = len(self._samples)
        return self._sx / n, self._sy / n

    def __len__(self) -> int:
        return len(self._samples)


class AngleMovingAverage:
    """Circular mean of angles in the last `window_s` seconds."""

    def __init__(self, window_s: float):
        self._avg = VectorMovingAverage(window_s)

    def reset(self) -> None:
        self._avg.reset()

    def update(self, t_s: float, angle_rad: float) -> float:
        x, y = self._avg.update(t_s, math.cos(angle_rad), math.sin(angle_rad))
        return math.atan2(y, x)
