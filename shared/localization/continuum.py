"""A continuum measured beside the peak: its likelihood, profiled out window by window. Pure.

Why: in a photopeak channel the continuum under the peak is estimated from side windows, so it
is itself a count with Poisson noise about as large as its value. Taking that estimate o_i as
the known mean of the continuum (a fixed offset) is wrong twice over: the residual y − o has
twice the Poisson variance, so chance features pass the significance test; and, worse, the
Poisson likelihood is not linear in o (E[y/o] > 1 for a noisy o, Jensen's inequality), so it
reads a noisy continuum as an excess shaped like its source, i.e. a spurious source of this
channel's nuclide at another nuclide's source.

The statistically sound answer is the on/off likelihood (the W-statistic of Cash 1979, ApJ
228, 939; Wachter, Leach & Kellogg 1979, ApJ 230, 274): per window, the ROI counts
y ~ Poisson(λ + c) and the side-window counts B ~ Poisson(c / α), with λ the channel's model
(sources and flat background), c the continuum's unknown mean under the ROI and α the ratio
of ROI to side-window continuum (o = α B). c is a nuisance parameter, maximised out in closed
form for each λ; the fit then sees the profile likelihood of λ alone, whose deviance
differences and observed information include the continuum's noise and no bias from it.

The sensor's side-window estimate is o = c_L N_L + c_R N_R with variance v = c_L² N_L +
c_R² N_R; with α = v / o and B = o² / v (exact when c_L = c_R, as for the sensor's symmetric
windows) the two moments match. A window whose side windows counted nothing (o = v = 0) has
B = 0 and the channel's usual α: it says the continuum is small, not that it is zero.
"""

from __future__ import annotations

import numpy as np


def median_ratio(offset: np.ndarray | None, offset_var: np.ndarray | None) -> float:
    """The channel's usual α: the median v / o over windows with both > 0 (0: none, so
    nothing is profiled). One ROI set gives one α; the median ignores the odd window."""
    if offset is None or offset_var is None:
        return 0.0
    both = (offset > 0) & (offset_var > 0)
    return float(np.median(offset_var[both] / offset[both])) if both.any() else 0.0


def ratio_and_off(
    offset: np.ndarray, offset_var: np.ndarray, default_ratio: float
) -> tuple[np.ndarray, np.ndarray]:
    """(α, B) per window from the offset o and its variance v; α = `default_ratio` where both
    are 0. Windows with v = 0 < o (an exact offset) get α = 0: no continuum to profile."""
    has = offset > 0
    ratio = np.where(has & (offset_var > 0), offset_var / np.where(has, offset, 1.0), 0.0)
    ratio = np.where(~has & (offset_var <= 0), default_ratio, ratio)
    off = np.where(ratio > 0, offset / np.where(ratio > 0, ratio, 1.0), 0.0)
    return ratio, off


def profile_continuum(
    lam: np.ndarray, y: np.ndarray, off: np.ndarray, ratio: np.ndarray
) -> np.ndarray:
    """ĉ maximising y ln(λ + c) − (λ + c) + B ln c − c / α over c ≥ 0 (rows with α > 0).

    The stationary point solves β c² + (β λ − y − B) c − B λ = 0, β = 1 + 1/α; the positive
    root, written to avoid cancellation. With B = 0 it is max(0, y/β − λ).
    """
    beta = 1.0 + 1.0 / ratio
    p = beta * lam - y - off
    root = np.sqrt(p * p + 4.0 * beta * off * lam)
    with np.errstate(divide="ignore", invalid="ignore"):
        c = np.where(p > 0, 2.0 * off * lam / (p + root), (root - p) / (2.0 * beta))
    return np.maximum(np.where(np.isfinite(c), c, 0.0), 0.0)


def terms(
    lam: np.ndarray, y: np.ndarray, off: np.ndarray, ratio: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per window: ĉ, half deviance of the profile likelihood, its first and second
    derivatives in λ.

    Half deviance: (λ + ĉ) − y − y ln((λ + ĉ)/y) + ĉ/α − B − B ln(ĉ/(α B)), both Poisson terms
    measured from their saturated values (each ≥ 0, small at the optimum). By the envelope
    theorem ∂/∂λ = 1 − y/(λ + ĉ); with dĉ/dλ from the stationarity condition,
    ∂²/∂λ² = (y/μ²)(B/ĉ²) / (y/μ² + B/ĉ²), μ = λ + ĉ (y/μ² where ĉ sits at 0, and 0 where
    B = 0 < ĉ: there the ROI's excess over λ is continuum whatever λ is).
    """
    c = profile_continuum(lam, y, off, ratio)
    mu = lam + c
    safe_mu = np.where(mu > 0, mu, 1.0)
    on = mu - y - y * np.log(safe_mu / np.where(y > 0, y, 1.0))
    c_off = c / ratio
    with np.errstate(divide="ignore", invalid="ignore"):
        log_off = np.where(
            off > 0, np.log(np.where(c_off > 0, c_off, 1.0) / np.where(off > 0, off, 1.0)), 0.0
        )
    half = on + c_off - off - off * log_off
    d1 = 1.0 - y / safe_mu
    a = y / (safe_mu * safe_mu)
    with np.errstate(divide="ignore", invalid="ignore"):
        bc = np.where(c > 0, off / (c * c), np.inf)
        d2 = np.where(np.isinf(bc), a, np.where(a + bc > 0, a * bc / (a + bc), 0.0))
    return c, half, d1, d2
