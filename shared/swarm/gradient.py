"""Average level and gradient from the members' readings (Barzilov et al. §3.1, constant corrected).

Why log space: counts are Poisson, so ln(rate) has variance ≈ 1/counts whatever the source
strength, and ∇ln T = ∇T / T has the gradient's direction. The level estimate is the mean of
ln T over the formation: for a point source without attenuation ln T = ln S − 2 ln d is harmonic
in the plane, so its mean over a circle equals its value at the centre (mean-value property) —
the formation centre, not some point near it, sits on the contour.

Two estimators:
- `circle_gradient`: the seed's circular-formation sum with the correct constant,
  ∇T ≈ (2/(N r²)) Σ T_i (x_i − c); exact for a linear field with N ≥ 3 evenly spaced members.
- `plane_fit`: weighted least squares T ≈ a + g·(x − c) from the actual positions (N ≥ 3, not
  collinear), for formations that are not perfect (a member lost, lagging, re-spacing). For an
  even circle it equals the circle estimate.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from shared.swarm.types import MemberReading

COUNTS_FLOOR = 0.5  # a zero-count window still says "low": ln((0 + ½)/t)


def log_rate(reading: MemberReading) -> tuple[float, float]:
    """(ln T, weight = inverse variance) of one reading, from counts when live time is known."""
    if reading.live_time_s > 0:
        counts = max(reading.counts, 0.0)
        return math.log((counts + COUNTS_FLOOR) / reading.live_time_s), counts + COUNTS_FLOOR
    rate = max(reading.rate_cps, 1e-9)
    return math.log(rate), 1.0


def circle_gradient(
    values: Sequence[float], offsets_m: Sequence[tuple[float, float]], radius_m: float
) -> tuple[float, float]:
    """(2/(N r²)) Σ v_i p_i with p_i = x_i − c; N members evenly on a circle of radius r."""
    n = len(values)
    if n == 0 or radius_m <= 0:
        raise ValueError("circle_gradient needs at least one value and a positive radius")
    k = 2.0 / (n * radius_m * radius_m)
    gx = k * sum(v * p[0] for v, p in zip(values, offsets_m, strict=True))
    gy = k * sum(v * p[1] for v, p in zip(values, offsets_m, strict=True))
    return gx, gy


def information(
    offsets_m: Sequence[tuple[float, float]], weights: Sequence[float]
) -> tuple[float, float, float]:
    """(Jxx, Jxy, Jyy) = Σ w_i p̃_i p̃_iᵀ about the weighted mean: the gradient's information
    (inverse covariance) when w_i is the inverse variance of reading i."""
    sw = sum(weights)
    mx = sum(w * p[0] for w, p in zip(weights, offsets_m, strict=True)) / sw
    my = sum(w * p[1] for w, p in zip(weights, offsets_m, strict=True)) / sw
    jxx = jxy = jyy = 0.0
    for p, w in zip(offsets_m, weights, strict=True):
        dx, dy = p[0] - mx, p[1] - my
        jxx += w * dx * dx
        jxy += w * dx * dy
        jyy += w * dy * dy
    return jxx, jxy, jyy


def plane_fit(
    values: Sequence[float],
    offsets_m: Sequence[tuple[float, float]],
    weights: Sequence[float],
    min_baseline_m: float = 1e-3,
) -> tuple[float, float, float, int]:
    """Weighted LSQ plane v ≈ a + g·p; returns (a, gx, gy, rank).

    rank 3: full fit. rank 2 (two members, or all collinear): only the gradient component along
    the baseline is observable; it is returned with the perpendicular component 0 and the caller
    keeps its previous perpendicular estimate. rank 1: only the level `a`.
    """
    n = len(values)
    if n == 0:
        raise ValueError("plane_fit needs at least one value")
    sw = sum(weights)
    if sw <= 0:
        raise ValueError("plane_fit needs positive total weight")
    mx = sum(w * p[0] for w, p in zip(weights, offsets_m, strict=True)) / sw
    my = sum(w * p[1] for w, p in zip(weights, offsets_m, strict=True)) / sw
    mv = sum(w * v for w, v in zip(weights, values, strict=True)) / sw
    sxx = sxy = syy = sxv = syv = 0.0
    for v, p, w in zip(values, offsets_m, weights, strict=True):
        dx, dy, dv = p[0] - mx, p[1] - my, v - mv
        sxx += w * dx * dx
        sxy += w * dx * dy
        syy += w * dy * dy
        sxv += w * dx * dv
        syv += w * dy * dv
    trace = sxx + syy
    if trace <= sw * min_baseline_m**2:
        return mv, 0.0, 0.0, 1
    det = sxx * syy - sxy * sxy
    if det > 1e-6 * trace * trace:
        gx = (syy * sxv - sxy * syv) / det
        gy = (sxx * syv - sxy * sxv) / det
        a = mv - gx * mx - gy * my
        return a, gx, gy, 3
    # Collinear: project on the principal axis of the positions.
    angle = 0.5 * math.atan2(2 * sxy, sxx - syy)
    ux, uy = math.cos(angle), math.sin(angle)
    s_uu = ux * ux * sxx + 2 * ux * uy * sxy + uy * uy * syy
    slope = (ux * sxv + uy * syv) / s_uu
    gx, gy = slope * ux, slope * uy
    return mv - gx * mx - gy * my, gx, gy, 2
