"""95 % regions of the source positions: observed-information ellipses, checked by profiling.

Why a profile check: the inverse observed information is the exact covariance only when the
log-likelihood is quadratic over the region. It is far from that for a source seen from one
side (a perimeter around several sources, a source outside the surveyed hull): there the
ellipse from the Hessian is too small. Along each semi-axis, in both directions, the source's
position is fixed at the ellipse boundary and every other parameter re-fitted; the profile
deviance there should be χ²₂(0.95) = 5.991. Where it is lower, the axis is stretched
(s ← s·√(5.991/ΔD), at most doubling, a few times: the fixed point of a quadratic profile);
the reported semi-axis is the larger of its two directions. A region that is still open at
eight times the Hessian's axis is reported as unbounded.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from shared.localization.fit import Bounds, FitResult, maximize_likelihood
from shared.localization.model import Channel, Data

CHI2_2DOF_95 = 5.991464547107979
MAX_SCALE = 8.0
MIN_SCALE = 1.0  # never shrink: a re-fit stopped early overstates ΔD, never understates it
NON_ELLIPTICAL = 1.5  # an axis stretched by more than this is flagged


@dataclass(frozen=True)
class Ellipse:
    """Semi-axes in metres; angle of the major axis from east, counter-clockwise, in degrees."""

    major_m: float
    minor_m: float
    angle_deg: float


def ellipse_from_cov(cov_m2: np.ndarray, quantile: float = CHI2_2DOF_95) -> Ellipse:
    """The `quantile` region of a 2-D Gaussian with covariance `cov_m2`."""
    vals, vecs = np.linalg.eigh(cov_m2)
    vals = np.maximum(vals, 0.0)
    major = vecs[:, 1]
    angle = math.degrees(math.atan2(major[1], major[0]))
    angle = (angle + 90.0) % 180.0 - 90.0  # an axis, not a direction: (−90°, 90°]
    return Ellipse(math.sqrt(quantile * vals[1]), math.sqrt(quantile * vals[0]), angle)


def profile_axis_scales(
    data: Data,
    fit: FitResult,
    source: int,
    cov_m2: np.ndarray,
    channel: Channel,
    background_cps: float | None,
    bounds: Bounds,
    rounds: int = 3,
) -> tuple[float, float]:
    """Stretch factors (major, minor) that make the ellipse a 95 % profile-likelihood region."""
    vals, vecs = np.linalg.eigh(cov_m2)
    theta = fit.theta
    j = 3 * source
    fixed = np.zeros(theta.size, bool)
    fixed[j : j + 2] = True
    free = ~fixed
    h = fit.hessian
    try:
        h_ff = np.linalg.inv(h[np.ix_(free, free)])
    except np.linalg.LinAlgError:
        return MAX_SCALE, MAX_SCALE
    coupling = h_ff @ h[np.ix_(free, fixed)]
    scales = []
    for axis in (1, 0):
        semi = math.sqrt(CHI2_2DOF_95 * max(vals[axis], 1e-12))
        worst = 0.0
        for sign in (1.0, -1.0):
            s = 1.0
            for _ in range(rounds):
                shift = sign * s * semi * vecs[:, axis]
                start = theta.copy()
                start[j : j + 2] += shift
                start[free] -= coupling @ shift  # the conditional optimum of a quadratic
                refit = maximize_likelihood(
                    data,
                    start,
                    fit.n_sources,
                    channel,
                    background_cps,
                    bounds,
                    fixed=fixed,
                    max_iter=8,
                    tol=1e-4,
                )
                delta = 2.0 * (refit.nll - fit.nll)
                if not np.isfinite(delta):
                    break
                ratio = CHI2_2DOF_95 / max(delta, 1e-9)
                if abs(ratio - 1.0) < 0.1:
                    break
                # At most doubling per round: a flat or not-quite-converged profile (ΔD ≤ 0)
                # must not jump straight to "unbounded".
                s = float(np.clip(s * min(math.sqrt(ratio), 2.0), MIN_SCALE, MAX_SCALE))
            worst = max(worst, s)
        scales.append(worst)
    return scales[0], scales[1]


def inside_hull(points_m: np.ndarray, query_m: np.ndarray, tolerance_m: float = 0.5) -> bool:
    """Whether `query_m` lies inside the convex hull of the measurement positions."""
    from scipy.spatial import ConvexHull, QhullError

    try:
        hull = ConvexHull(points_m)
    except (QhullError, ValueError):
        return False
    return bool(np.all(hull.equations[:, :2] @ query_m + hull.equations[:, 2] <= tolerance_m))
