"""Point-source estimate from recent readings: where the maximum is, for `seek`.

Why a fit: near the source the formation straddles it and a plane fit of ln T no longer points
the way (the inverse-square field is far from linear over the formation). The readings of the
last seconds, taken at many positions by a spinning, moving formation, pin the source down: fit
ln T_i = ln S − 2 ln |x_i − s| by Gauss–Newton on (s_x, s_y, ln S), weighted by the counts
(Var ln T ≈ 1/counts). Background and air attenuation are negligible where this is used (a few
metres from the source, at rates far above background).
"""

from __future__ import annotations

import math

import numpy as np


def fit_point_source(
    positions_m: np.ndarray,
    log_rates: np.ndarray,
    weights: np.ndarray,
    initial_m: tuple[float, float],
    iterations: int = 12,
    min_distance_m: float = 0.1,
) -> tuple[float, float, float, float] | None:
    """Return (s_x, s_y, ln S, weighted RMS residual) or None when the fit is ill-posed."""
    if positions_m.shape[0] < 4:
        return None
    s = np.array(initial_m, dtype=float)
    w = np.asarray(weights, dtype=float)
    y = np.asarray(log_rates, dtype=float)
    dist0 = np.maximum(np.hypot(*(positions_m - s).T), min_distance_m)
    ln_s = float(np.average(y + 2 * np.log(dist0), weights=w))
    sqrt_w = np.sqrt(w)
    for _ in range(iterations):
        d = positions_m - s
        r2 = np.maximum(np.einsum("ij,ij->i", d, d), min_distance_m**2)
        model = ln_s - np.log(r2)
        resid = y - model
        # ∂model/∂s = 2 (x − s)/r², ∂model/∂lnS = 1
        J = np.column_stack([2 * d[:, 0] / r2, 2 * d[:, 1] / r2, np.ones_like(r2)])
        A = J * sqrt_w[:, None]
        b = resid * sqrt_w
        step, *_ = np.linalg.lstsq(A, b, rcond=None)
        max_move = 2.0
        move = math.hypot(step[0], step[1])
        if move > max_move:
            step *= max_move / move
        s = s + step[:2]
        ln_s += float(step[2])
        if move < 1e-4:
            break
    if not (np.all(np.isfinite(s)) and math.isfinite(ln_s)):
        return None
    d = positions_m - s
    r2 = np.maximum(np.einsum("ij,ij->i", d, d), min_distance_m**2)
    resid = y - (ln_s - np.log(r2))
    rms = float(np.sqrt(np.average(resid * resid, weights=w)))
    return float(s[0]), float(s[1]), ln_s, rms
