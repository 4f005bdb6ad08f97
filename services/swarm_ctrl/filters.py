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


class InformationAverage:
    """Information-weighted mean of level and gradient over an adaptive window.

    Why: with Poisson counts the useful averaging time depends on the count rate — a few tenths
    of a second near a strong source, seconds at 50 cps. Each tick brings its estimate with its
    information (inverse variance; for the gradient the 2×2 matrix Σ w_i p_i p_iᵀ). The window
    grows back from the newest tick, at least `min_window_s`, until the accumulated information
    reaches the target uncertainty or `max_window_s` is reached; the achieved uncertainty is
    returned so the caller can slow down when even the longest window is not enough.
    """

    def __init__(self, min_window_s: float, max_window_s: float):
        if not 0 <= min_window_s <= max_window_s:
            raise ValueError("need 0 <= min_window_s <= max_window_s")
        self.min_window_s = min_window_s
        self.max_window_s = max_window_s
        self._samples: deque[tuple[float, float, float, float, float, float]] = deque()

    def reset(self) -> None:
        self._samples.clear()

    def update_vector(
        self,
        t_s: float,
        g: tuple[float, float],
        info: tuple[float, float, float],
        sigma_target_rad: float,
    ) -> tuple[tuple[float, float] | None, float]:
        """Add (g, J = (jxx, jxy, jyy)); return (mean g or None if unobservable, σ of its angle)."""
        jxx, jxy, jyy = info
        self._samples.append((t_s, jxx, jxy, jyy, jxx * g[0] + jxy * g[1], jxy * g[0] + jyy * g[1]))
        while self._samples and self._samples[0][0] < t_s - self.max_window_s:
            self._samples.popleft()
        sxx = sxy = syy = bx = by = 0.0
        best: tuple[tuple[float, float] | None, float] = (None, math.inf)
        for ts, a, b, c, u, v in reversed(self._samples):
            sxx += a
            sxy += b
            syy += c
            bx += u
            by += v
            det = sxx * syy - sxy * sxy
            if det <= 1e-12 * max(1e-300, (sxx + syy) ** 2):
                continue
            gx = (syy * bx - sxy * by) / det
            gy = (sxx * by - sxy * bx) / det
            g2 = gx * gx + gy * gy
            if g2 <= 0:
                continue
            # Var of the angle: u⊥ᵀ J⁻¹ u⊥ / |g|², u⊥ = (−gy, gx)/|g|
            var = (gy * gy * syy + 2 * gx * gy * sxy + gx * gx * sxx) / det / (g2 * g2)
            sigma = math.sqrt(max(var, 0.0))
            best = ((gx, gy), sigma)
            if t_s - ts >= self.min_window_s and sigma <= sigma_target_rad:
                break
        return best

    def update_scalar(
        self, t_s: float, value: float, info: float, sigma_target: float
    ) -> tuple[float, float]:
        """Add (value, inverse variance); return (mean, its standard deviation)."""
        self._samples.append((t_s, info, info * value, 0.0, 0.0, 0.0))
        while self._samples and self._samples[0][0] < t_s - self.max_window_s:
            self._samples.popleft()
        w = s = 0.0
        for ts, a, b, *_ in reversed(self._samples):
            w += a
            s += b
            if t_s - ts >= self.min_window_s and w > 0 and 1.0 / math.sqrt(w) <= sigma_target:
                break
        if w <= 0:
            return value, math.inf
        return s / w, 1.0 / math.sqrt(w)
