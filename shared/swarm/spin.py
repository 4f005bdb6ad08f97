"""Spinning formation: adaptive spin rate from the radius of curvature of the centre's path.

Why (Barzilov et al. §4.1, Fig. 12): spinning turns the formation relative to the field, so the
direction- dependent error of a 3-member gradient estimate averages out; but spinning lengthens
every member's path. On a straight approach the direction to the goal barely changes, so spin is
minimal; on a curved contour the gradient turns and spin pays. The rate is k / ρ (ρ = radius of
curvature, k in m·rad/s) bounded to [ω_min, ω_max], slew-limited so slots never jump.
"""

from __future__ import annotations

import math
from collections import deque


def circumradius_m(a: tuple[float, float], b: tuple[float, float], c: tuple[float, float]) -> float:
    """Radius of the circle through three points (inf when they are collinear or coincide)."""
    ab = math.dist(a, b)
    bc = math.dist(b, c)
    ca = math.dist(c, a)
    cross = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
    if abs(cross) < 1e-12:
        return math.inf
    return ab * bc * ca / (2.0 * abs(cross))


class PathCurvature:
    """Radius of curvature of a path from samples `span_s` and 2·`span_s` old."""

    def __init__(self, span_s: float = 2.0, min_chord_m: float = 0.5):
        if span_s <= 0:
            raise ValueError("span_s must be positive")
        self.span_s = span_s
        self.min_chord_m = min_chord_m
        self._samples: deque[tuple[float, float, float]] = deque()

    def reset(self) -> None:
        self._samples.clear()

    def update(self, t_s: float, x_m: float, y_m: float) -> float:
        """Add a sample; return ρ in m (inf while unknown or the path is straight)."""
        self._samples.append((t_s, x_m, y_m))
        while len(self._samples) > 2 and self._samples[1][0] <= t_s - 2 * self.span_s:
            self._samples.popleft()
        oldest = self._samples[0]
        if t_s - oldest[0] < 2 * self.span_s * 0.9:
            return math.inf
        middle = self._samples[len(self._samples) // 2]  # ticks are (nearly) uniform in time
        p0, p1, p2 = (oldest[1], oldest[2]), (middle[1], middle[2]), (x_m, y_m)
        if math.dist(p0, p1) < self.min_chord_m or math.dist(p1, p2) < self.min_chord_m:
            return math.inf
        return circumradius_m(p0, p1, p2)


class AdaptiveSpin:
    """Spin rate (signed by `direction`) and phase of the formation."""

    def __init__(
        self,
        min_radps: float = 0.05,
        max_radps: float = 0.3,
        gain_m_radps: float = 2.5,
        direction: int = 1,
        max_accel_radps2: float = 0.05,
        fixed_radps: float | None = None,
    ):
        if not 0 <= min_radps <= max_radps:
            raise ValueError("spin bounds need 0 <= min <= max")
        if direction not in (1, -1):
            raise ValueError("spin direction must be +1 (ccw) or -1 (cw)")
        self.min_radps = min_radps
        self.max_radps = max_radps
        self.gain_m_radps = gain_m_radps
        self.direction = direction
        self.max_accel_radps2 = max_accel_radps2
        self.fixed_radps = fixed_radps
        self.rate_radps = fixed_radps if fixed_radps is not None else direction * min_radps
        self.phase_rad = 0.0

    def target_radps(self, radius_of_curvature_m: float, seeking: bool) -> float:
        """Bounded k/ρ; the minimum while seeking or on a straight path."""
        if self.fixed_radps is not None:
            return self.fixed_radps
        if seeking or not math.isfinite(radius_of_curvature_m) or radius_of_curvature_m <= 0:
            magnitude = self.min_radps
        else:
            magnitude = self.gain_m_radps / radius_of_curvature_m
        return self.direction * min(self.max_radps, max(self.min_radps, magnitude))

    def step(self, dt_s: float, target_radps: float) -> tuple[float, float]:
        """Slew the rate towards the target, integrate the phase; returns (rate, phase)."""
        max_change = self.max_accel_radps2 * dt_s
        change = max(-max_change, min(max_change, target_radps - self.rate_radps))
        new_rate = self.rate_radps + change
        self.phase_rad = math.remainder(
            self.phase_rad + 0.5 * (self.rate_radps + new_rate) * dt_s, 2 * math.pi
        )
        self.rate_radps = new_rate
        return self.rate_radps, self.phase_rad
