"""How much more the data scatter than Poisson, per source: a cluster-robust sandwich.

Why: the ellipses and strength intervals come from the observed information, which is the
covariance only if the counts are Poisson about the model. They are not quite: a detector's
windows are closed by a clock that jitters against its event stream, positions carry RTK and
timing errors, the model is an idealisation (point sources, straight 1/R², known buildings).
At a few hundred counts per window that is lost in the counting noise; orbiting a source at
5000 cps it is not, and an ellipse of a centimetre can miss a truth 2 cm away. The
Huber–White sandwich H⁻¹ B H⁻¹, B = Σ_c s_c s_cᵀ over the per-window scores summed in spatial
clusters (windows within `CLUSTER_M` of each other share their errors), measures the scatter
that is there. Each source's position covariance is scaled by the mean eigenvalue of the
sandwich block against the information block (the largest one is biased up by the few
clusters near a source), and its ln-strength variance by their ratio — never below 1, so that
a lucky draw does not shrink an ellipse.
"""

from __future__ import annotations

import numpy as np

from shared.localization.model import Channel, Data, window_scores

CLUSTER_M = 1.0
MIN_CLUSTERS_PER_PARAMETER = 3
"""Fewer clusters than this per parameter estimate B too poorly: no scaling then."""


def dispersion_scales(
    data: Data,
    theta: np.ndarray,
    n_sources: int,
    cov: np.ndarray,
    channel: Channel,
    background_cps: float | None,
) -> list[tuple[float, float]]:
    """Per source (position variance factor, ln-strength variance factor), each ≥ 1."""
    ones = [(1.0, 1.0)] * n_sources
    scores = window_scores(data, theta, n_sources, channel, background_cps)
    if scores is None or not np.all(np.isfinite(cov)):
        return ones
    cells = np.floor(np.column_stack([data.east_m, data.north_m]) / CLUSTER_M).astype(np.int64)
    _, cluster = np.unique(cells, axis=0, return_inverse=True)
    cluster = cluster.ravel()
    n_clusters = int(cluster.max()) + 1 if cluster.size else 0
    if n_clusters < MIN_CLUSTERS_PER_PARAMETER * theta.size:
        return ones
    summed = np.stack([np.bincount(cluster, row, n_clusters) for row in scores])
    robust = cov @ (summed @ summed.T) @ cov
    out = []
    for j in range(n_sources):
        a = 3 * j
        info = cov[a : a + 2, a : a + 2]
        try:
            root = np.linalg.cholesky(info)
        except np.linalg.LinAlgError:
            out.append((1.0, 1.0))
            continue
        inv = np.linalg.inv(root)
        ratio = inv @ robust[a : a + 2, a : a + 2] @ inv.T
        position = max(1.0, 0.5 * float(np.trace(ratio)))
        strength = max(1.0, float(robust[a + 2, a + 2] / cov[a + 2, a + 2]))
        out.append((position, strength))
    return out
