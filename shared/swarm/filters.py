"""Moving averages over a time window (Barzilov et al. §4.1: on the gradient and on the heading).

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
    Sums over the newest m samples come from running totals (total − prefix), and m is found by
    bisection, so a tick costs O(log window) rather than O(window).
    """

    def __init__(self, min_window_s: float, max_window_s: float):
        if not 0 <= min_window_s <= max_window_s:
            raise ValueError("need 0 <= min_window_s <= max_window_s")
        self.min_window_s = min_window_s
        self.max_window_s = max_window_s
        self.reset()

    def reset(self) -> None:
        # (t, running totals *before* this sample was added); `_total` includes all samples.
        self._samples: deque[tuple[float, tuple[float, ...]]] = deque()
        self._total = (0.0, 0.0, 0.0, 0.0, 0.0)

    def _push(self, t_s: float, increment: tuple[float, ...]) -> None:
        self._samples.append((t_s, self._total))
        self._total = tuple(a + b for a, b in zip(self._total, increment, strict=True))
        while len(self._samples) > 1 and self._samples[0][0] < t_s - self.max_window_s:
            self._samples.popleft()

    def _sums(self, m: int) -> tuple[float, ...]:
        """Sums over the newest m samples."""
        before = self._samples[len(self._samples) - m][1]
        return tuple(a - b for a, b in zip(self._total, before, strict=True))

    def _min_count(self, t_s: float) -> int:
        """Fewest newest samples spanning at least min_window_s (all if none does)."""
        n = len(self._samples)
        lo, hi = 1, n
        while lo < hi:
            mid = (lo + hi) // 2
            if t_s - self._samples[n - mid][0] >= self.min_window_s:
                hi = mid
            else:
                lo = mid + 1
        return lo

    def _search(self, t_s: float, sigma_of, target: float):
        """Smallest m ≥ min window with σ(m) ≤ target (σ falls as m grows), else all."""
        n = len(self._samples)
        lo = self._min_count(t_s)
        best = sigma_of(self._sums(n))
        if best[1] > target or lo >= n:
            return best
        hi = n
        while lo < hi:
            mid = (lo + hi) // 2
            if sigma_of(self._sums(mid))[1] <= target:
                hi = mid
            else:
                lo = mid + 1
        return sigma_of(self._sums(lo))

    def update_vector(
        self,
        t_s: float,
        g: tuple[float, float],
        info: tuple[float, float, float],
        sigma_target_rad: float,
        prior: tuple[float, float] = (0.0, 0.0),
        ridge: float = 1e-2,
    ) -> tuple[tuple[float, float] | None, float]:
        """Add (g, J = (jxx, jxy, jyy)); return (mean g or None if unobservable, σ of its angle).

        A weak prior (ridge × trace(J) × I towards `prior`, the previous estimate) keeps the
        mean defined when the window's geometry is degenerate (two members, a collinear
        formation): the unobserved component then stays where it was instead of being noise.
        """
        jxx, jxy, jyy = info
        self._push(t_s, (jxx, jxy, jyy, jxx * g[0] + jxy * g[1], jxy * g[0] + jyy * g[1]))

        def mean(sums: tuple[float, ...]) -> tuple[tuple[float, float] | None, float]:
            sxx, sxy, syy, bx, by = sums
            eps = ridge * 0.5 * (sxx + syy)
            return _vector_mean(
                (sxx + eps, sxy, syy + eps, bx + eps * prior[0], by + eps * prior[1])
            )

        return self._search(t_s, mean, sigma_target_rad)

    def update_scalar(
        self, t_s: float, value: float, info: float, sigma_target: float
    ) -> tuple[float, float]:
        """Add (value, inverse variance); return (mean, its standard deviation)."""
        self._push(t_s, (info, info * value, 0.0, 0.0, 0.0))
        mean, sigma = self._search(t_s, _scalar_mean, sigma_target)
        return (value if mean is None else mean), sigma


def _vector_mean(sums: tuple[float, ...]) -> tuple[tuple[float, float] | None, float]:
    """(J⁻¹ b, σ of its angle) from summed (Jxx, Jxy, Jyy, bx, by)."""
    sxx, sxy, syy, bx, by = sums
    det = sxx * syy - sxy * sxy
    if det <= 1e-12 * max(1e-300, (sxx + syy) ** 2):
        return None, math.inf
    gx = (syy * bx - sxy * by) / det
    gy = (sxx * by - sxy * bx) / det
    g2 = gx * gx + gy * gy
    if g2 <= 0:
        return None, math.inf
    # Var of the angle: u⊥ᵀ J⁻¹ u⊥ / |g|² with u⊥ = (−gy, gx)/|g| and J⁻¹ = adj(J)/det.
    var = (gy * gy * syy + 2 * gx * gy * sxy + gx * gx * sxx) / det / (g2 * g2)
    return (gx, gy), math.sqrt(max(var, 0.0))


def _scalar_mean(sums: tuple[float, ...]) -> tuple[float | None, float]:
    w, s = sums[0], sums[1]
    if w <= 0:
        return None, math.inf
    return s / w, 1.0 / math.sqrt(w)
