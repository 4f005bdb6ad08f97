"""The counting model of point sources over a plane, and its exact Poisson likelihood.

Why exact derivatives: the fit is Newton/Levenberg–Marquardt on the observed information, and
the same Hessian is the covariance of the estimate, so both come from one closed form instead
of finite differences (which would be slower and noisy at 10⁴ measurements).

Measurement i (position p_i, live time t_i, counts y_i) is Poisson with mean

    m_i = o_i + t_i (b + Σ_k S_k g(d_ik)),   g(d) = exp(−μ d) / d²,

d_ik = max(√(|p_i − s_k|² + h_i²), d_min) the distance from the source at s_k (east, north on
the source plane) to the detector at height h_i above that plane, and o_i a known offset: counts
expected from neither the point sources of this channel nor the flat background (in a
photopeak channel, the Compton continuum other lines leave under the peak). The offset is a
constant, so it enters the derivatives only through m_i. The parameters are, per
source, (east_m, north_m, ln S) with S in counts/s at 1 m, then ln b when the background is
fitted. The objective is the negative log-likelihood up to a constant, written as half the
Poisson deviance: L = Σ m_i − y_i − y_i ln(m_i / y_i).

When the offsets come with a variance (a continuum measured in side windows), o_i is not
taken as known: each window's continuum is a nuisance parameter profiled out of the on/off
likelihood (`continuum.py`), and L, its gradient and Hessian are those of the profile; m_i is
then λ_i + ĉ_i, the model plus the continuum that best fits there.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from shared.localization.continuum import profile_continuum, ratio_and_off
from shared.localization.continuum import terms as onoff_terms
from shared.localization.obstacles import Box, transmission

PARAMS_PER_SOURCE = 3


@dataclass(frozen=True)
class Channel:
    """What the fit needs to know about one counting channel (gross, an ROI, neutrons).

    `air_mu_per_m` is the attenuation of air at the channel's line energy; `min_distance_m`
    clips d so that a pass over the source gives a large but finite mean (as the simulator's
    field does).
    """

    air_mu_per_m: float
    min_distance_m: float = 0.1
    obstacles: tuple[Box, ...] = ()
    """Known attenuating boxes. Their transmission multiplies g; in the derivatives it is held
    constant at the current source position (exact away from shadow edges, where a box is
    either crossed by a long chord or not at all; the value of L is always exact)."""


@dataclass(frozen=True)
class Data:
    """Validated measurement arrays of one channel: positions, heights, live times, counts,
    the offset counts o_i (None means zeros) and their variance (None: the offsets are
    exact; else the continuum is profiled, with `default_ratio` the α of windows whose side
    windows counted nothing, see `continuum.py`)."""

    east_m: np.ndarray
    north_m: np.ndarray
    height_m: np.ndarray
    live_time_s: np.ndarray
    counts: np.ndarray
    offset_counts: np.ndarray | None = None
    offset_var_counts: np.ndarray | None = None
    default_ratio: float = 0.0

    def offset(self) -> np.ndarray | float:
        """The offsets o_i, or the scalar 0 when there are none (saves an array add)."""
        return 0.0 if self.offset_counts is None else self.offset_counts

    @property
    def n(self) -> int:
        return int(self.counts.size)

    def binned(self, cell_m: float) -> Data:
        """Measurements summed per square cell (counts, offsets, live time; live-time-weighted
        position).

        Why: start finding and the candidate scan need the whole survey but not every 0.05 s
        window; a cell a fraction of the source distance wide changes g by little there.
        """
        ix = np.floor(self.east_m / cell_m).astype(np.int64)
        iy = np.floor(self.north_m / cell_m).astype(np.int64)
        key = (ix - ix.min()) * (iy.max() - iy.min() + 1) + (iy - iy.min())
        uniq, inv = np.unique(key, return_inverse=True)
        t = np.bincount(inv, self.live_time_s, uniq.size)
        safe = np.where(t > 0, t, 1.0)
        return Data(
            east_m=np.bincount(inv, self.east_m * self.live_time_s, uniq.size) / safe,
            north_m=np.bincount(inv, self.north_m * self.live_time_s, uniq.size) / safe,
            height_m=np.bincount(inv, self.height_m * self.live_time_s, uniq.size) / safe,
            live_time_s=t,
            counts=np.bincount(inv, self.counts, uniq.size),
            offset_counts=(
                None
                if self.offset_counts is None
                else np.bincount(inv, self.offset_counts, uniq.size)
            ),
            offset_var_counts=(
                None
                if self.offset_var_counts is None
                else np.bincount(inv, self.offset_var_counts, uniq.size)
            ),
            default_ratio=self.default_ratio,
        )

    @cached_property
    def onoff(self) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """(rows, α, B) of the windows whose continuum is profiled; None when there are none.
        Computed once per data set: every likelihood evaluation needs it."""
        if self.offset_counts is None or self.offset_var_counts is None:
            return None
        ratio, off = ratio_and_off(self.offset_counts, self.offset_var_counts, self.default_ratio)
        rows = ratio > 0
        if not rows.any():
            return None
        return rows, ratio[rows], off[rows]


def split(theta: np.ndarray, n_sources: int) -> tuple[np.ndarray, float | None]:
    """(n_sources, 3) source rows and ln b (None when the background is given)."""
    src = theta[: PARAMS_PER_SOURCE * n_sources].reshape(n_sources, PARAMS_PER_SOURCE)
    rest = theta[PARAMS_PER_SOURCE * n_sources :]
    return src, (float(rest[0]) if rest.size else None)


def _geometry(
    data: Data, src: np.ndarray, channel: Channel
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """dx, dy (K, n: source-major, contiguous rows), clipped distance d, unclipped mask, g(d)."""
    dx = data.east_m[None, :] - src[:, 0:1]
    dy = data.north_m[None, :] - src[:, 1:2]
    d2 = dx * dx + dy * dy + data.height_m * data.height_m
    d_min2 = channel.min_distance_m * channel.min_distance_m
    free = d2 > d_min2
    np.maximum(d2, d_min2, out=d2)
    d = np.sqrt(d2)
    g = np.exp(-channel.air_mu_per_m * d) / d2
    if channel.obstacles:
        for k in range(src.shape[0]):
            g[k] *= transmission(
                channel.obstacles, float(src[k, 0]), float(src[k, 1]), data.east_m, data.north_m
            )
    return dx, dy, d, free, g


def mean_counts(
    data: Data, theta: np.ndarray, n_sources: int, channel: Channel, background_cps: float | None
) -> np.ndarray:
    """Expected counts m_i for parameters theta (background from theta unless given): o_i + λ_i,
    or λ_i + ĉ_i where the continuum is profiled."""
    lam = _lam(data, theta, n_sources, channel, background_cps)
    m = data.offset() + lam
    onoff = data.onoff
    if onoff is not None:
        rows, ratio, off = onoff
        m[rows] = lam[rows] + profile_continuum(lam[rows], data.counts[rows], off, ratio)
    return m


def nll(
    data: Data, theta: np.ndarray, n_sources: int, channel: Channel, background_cps: float | None
) -> float:
    """L = Σ m_i − y_i − y_i ln(m_i/y_i): −ln L(θ) up to a constant (half the deviance); with
    profiled continua, those windows' terms are the on/off profile's (`continuum.py`)."""
    lam = _lam(data, theta, n_sources, channel, background_cps)
    return _terms(data, lam, data.onoff)[0]


def _lam(
    data: Data, theta: np.ndarray, n_sources: int, channel: Channel, background_cps: float | None
) -> np.ndarray:
    """λ_i = t_i (b + Σ S_k g_ik): the channel's own expected counts, without any offset."""
    src, ln_b = split(theta, n_sources)
    b = background_cps if ln_b is None else float(np.exp(ln_b))
    _, _, _, _, g = _geometry(data, src, channel)
    return data.live_time_s * (b + np.exp(src[:, 2]) @ g)


def _terms(
    data: Data, lam: np.ndarray, onoff: tuple[np.ndarray, np.ndarray, np.ndarray] | None
) -> tuple[float, np.ndarray, np.ndarray]:
    """L and, per window, ∂L/∂λ and ∂²L/∂λ² (fixed offsets: Poisson in m = o + λ; profiled
    continua: the on/off profile). L is inf where a fixed-offset mean is not positive."""
    y = data.counts
    m = data.offset() + lam
    if onoff is not None:
        rows = onoff[0]
        m = np.where(rows, 1.0, m)  # the profiled rows are handled below
    if not np.all(m > 0):
        return float("inf"), np.zeros_like(lam), np.zeros_like(lam)
    r = 1.0 - y / m
    w2 = (1.0 - r) / m
    if onoff is None:
        return _half_deviance(m, y), r, w2
    rows, ratio, off = onoff
    plain = ~rows
    value = _half_deviance(m[plain], y[plain])
    _, half, d1, d2 = onoff_terms(lam[rows], y[rows], off, ratio)
    r[rows], w2[rows] = d1, d2
    return value + float(np.sum(half)), r, w2


def _half_deviance(m: np.ndarray, y: np.ndarray) -> float:
    """Σ m − y − y ln(m/y): L minus its saturated value, summed in terms that are small at
    the optimum, so that differences of 1e-6 survive float rounding at 10⁴ measurements."""
    log_ratio = np.log(m / np.where(y > 0, y, 1.0))
    return float(np.sum(m - y - y * log_ratio))


def nll_grad_hess(
    data: Data, theta: np.ndarray, n_sources: int, channel: Channel, background_cps: float | None
) -> tuple[float, np.ndarray, np.ndarray]:
    """L, its gradient and its exact Hessian (the observed information) at theta.

    With m_i = o_i + Σ_j m_ij (o_i constant), ∇L = Σ (1 − y/m) ∇m and
    ∇²L = Σ (y/m²) ∇m ∇mᵀ + (1 − y/m) ∇²m.
    For source k, m_ik = t S g(d): ∇ ln m_ik = (−f′ dx/d, −f′ dy/d, 1) in (east, north, ln S)
    with f = ln g, f′ = −μ − 2/d, f″ = 2/d², and the position block of ∇² ln m_ik is
    (f″ − f′/d) w wᵀ/d² + (f′/d) I, w = (dx, dy); ∇²m = m (∇ln m ∇ln mᵀ + ∇² ln m).
    Inside the clip radius g is constant and its position derivatives are zero.
    """
    k = n_sources
    p = theta.size
    parts = _first_order(data, theta, n_sources, channel, background_cps)
    if parts is None:
        return float("inf"), np.zeros(p), np.eye(p)
    value, r, w2, jac, m_k, geo = parts
    dx, dy, d, fp_d, ux, uy = geo
    c = np.where(fp_d != 0.0, (2.0 / d - fp_d * d) / (d * d * d), 0.0)  # (f″ − f′/d)/d²
    grad = jac @ r
    hess = (jac * w2) @ jac.T
    # Second derivatives of m: per source, ∇²m = m (∇ln m ∇ln mᵀ + ∇² ln m); weight r.
    rm = r * m_k
    cx = c * dx
    sxx = np.einsum("kn,kn->k", rm, ux * ux + cx * dx + fp_d)
    syy = np.einsum("kn,kn->k", rm, uy * uy + c * dy * dy + fp_d)
    sxy = np.einsum("kn,kn->k", rm, ux * uy + cx * dy)
    sx = np.einsum("kn,kn->k", rm, ux)
    sy = np.einsum("kn,kn->k", rm, uy)
    ss = rm.sum(axis=1)
    for j in range(k):
        a = 3 * j
        hess[a, a] += sxx[j]
        hess[a + 1, a + 1] += syy[j]
        hess[a, a + 1] += sxy[j]
        hess[a + 1, a] += sxy[j]
        hess[a, a + 2] += sx[j]
        hess[a + 2, a] += sx[j]
        hess[a + 1, a + 2] += sy[j]
        hess[a + 2, a + 1] += sy[j]
        hess[a + 2, a + 2] += ss[j]
    if p > 3 * k:
        hess[3 * k, 3 * k] += float(r @ jac[3 * k])
    return value, grad, hess


def _first_order(
    data: Data, theta: np.ndarray, n_sources: int, channel: Channel, background_cps: float | None
) -> tuple[float, np.ndarray, np.ndarray, np.ndarray, np.ndarray, tuple[np.ndarray, ...]] | None:
    """L, per window ∂L/∂m and ∂²L/∂m², the Jacobian of m (p, n: rows east_k, north_k, lnS_k,
    then ln b), the per-source means m_ik and the geometry (dx, dy, d, f′/d, ∂ln m/∂east,
    ∂ln m/∂north); None where L is infinite."""
    src, ln_b = split(theta, n_sources)
    k = n_sources
    dx, dy, d, free, g = _geometry(data, src, channel)
    t = data.live_time_s
    m_k = g * t * np.exp(src[:, 2:3])  # (K, n)
    b = background_cps if ln_b is None else float(np.exp(ln_b))
    m_b = t * b
    value, r, w2 = _terms(data, m_b + m_k.sum(axis=0), data.onoff)  # ∂L/∂m, ∂²L/∂m²
    if not np.isfinite(value):
        return None
    inv_d = 1.0 / d
    fp_d = np.where(free, (-channel.air_mu_per_m - 2.0 * inv_d) * inv_d, 0.0)  # f′/d
    ux = -fp_d * dx  # ∂ ln m_ik / ∂ east_k
    uy = -fp_d * dy
    jac = np.empty((theta.size, data.counts.size))
    jac[0 : 3 * k : 3] = m_k * ux
    jac[1 : 3 * k : 3] = m_k * uy
    jac[2 : 3 * k : 3] = m_k
    if ln_b is not None:
        jac[3 * k] = m_b
    return value, r, w2, jac, m_k, (dx, dy, d, fp_d, ux, uy)


def window_scores(
    data: Data, theta: np.ndarray, n_sources: int, channel: Channel, background_cps: float | None
) -> np.ndarray | None:
    """Each window's score ∂L_i/∂θ (p, n), for a sandwich covariance; None where L is inf."""
    parts = _first_order(data, theta, n_sources, channel, background_cps)
    if parts is None:
        return None
    _, r, _, jac, _, _ = parts
    return jac * r
