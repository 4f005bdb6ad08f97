"""Start positions for one more source: where adding a source would raise the likelihood most.

Why a scan and not only the rate map's maxima: on a contour lap the highest rates are on the
track, not at the sources inside it, and a second source hides in the first one's residual. For
each point q of a grid over the surveyed area (plus a margin), with everything else held at the
current fit, the best strength S_q ≥ 0 of an added source at q is found by a few safeguarded
Newton steps on the (convex) one-dimensional likelihood; the gain L(0) − L(S_q) is a score map
whose separated local maxima are the starts.
"""

from __future__ import annotations

import numpy as np

from shared.localization.model import Channel, Data


def scan_candidates(
    data: Data,
    current_mean: np.ndarray,
    channel: Channel,
    east_range_m: tuple[float, float],
    north_range_m: tuple[float, float],
    grid_points: int = 900,
    max_candidates: int = 4,
    min_separation_m: float = 3.0,
    newton_steps: int = 8,
) -> list[tuple[float, float, float, float]]:
    """Up to `max_candidates` (east_m, north_m, strength_cps_at_1m, gain) best first.

    `current_mean` is the fitted mean counts per measurement of `data` without the new source:
    the fixed part of the model, so it must include the data's known offset counts
    (`mean_counts` does).
    """
    (e0, e1), (n0, n1) = east_range_m, north_range_m
    aspect = max(e1 - e0, 1e-3) / max(n1 - n0, 1e-3)
    nx = max(4, round(np.sqrt(grid_points * aspect)))
    ny = max(4, round(grid_points / nx))
    gx, gy = np.meshgrid(np.linspace(e0, e1, nx), np.linspace(n0, n1, ny))
    qx, qy = gx.ravel(), gy.ravel()
    dx = data.east_m[None, :] - qx[:, None]
    dy = data.north_m[None, :] - qy[:, None]
    d = np.sqrt(dx * dx + dy * dy + (data.height_m * data.height_m)[None, :])
    d = np.maximum(d, channel.min_distance_m)
    a = data.live_time_s[None, :] * np.exp(-channel.air_mu_per_m * d) / (d * d)  # (G, n)
    y = data.counts[None, :]
    m0 = current_mean[None, :]
    sum_a = a.sum(axis=1)
    s = np.zeros(qx.size)
    for _ in range(newton_steps):
        m = m0 + a * s[:, None]
        ratio = y / m
        f1 = sum_a - np.einsum("gi,gi->g", a, ratio)
        f2 = np.einsum("gi,gi->g", a * a, ratio / m)
        s_new = s - f1 / np.maximum(f2, 1e-300)
        s = np.maximum(s_new, 0.1 * s)  # stay positive; convexity makes this safe
    m = m0 + a * s[:, None]
    gain = -(s * sum_a) + np.einsum("gi,gi->g", y, np.log(m / m0))  # L(0) − L(S)
    gain_map = gain.reshape(ny, nx)
    padded = np.pad(gain_map, 1, constant_values=-np.inf)
    peak = np.ones_like(gain_map, dtype=bool)
    for oy in (-1, 0, 1):
        for ox in (-1, 0, 1):
            if ox or oy:
                peak &= gain_map >= padded[1 + oy : 1 + oy + ny, 1 + ox : 1 + ox + nx]
    order = np.argsort(-gain)
    chosen: list[tuple[float, float, float, float]] = []
    for idx in order:
        if not peak.ravel()[idx] or gain[idx] <= 0 or s[idx] <= 0:
            continue
        if any(np.hypot(qx[idx] - c[0], qy[idx] - c[1]) < min_separation_m for c in chosen):
            continue
        chosen.append((float(qx[idx]), float(qy[idx]), float(s[idx]), float(gain[idx])))
        if len(chosen) >= max_candidates:
            break
    return chosen
