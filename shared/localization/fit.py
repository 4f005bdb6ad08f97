"""Maximum likelihood by Levenberg–Marquardt on the exact Hessian, with some parameters fixed.

Why LM and not a plain Newton step: away from the optimum the observed information of a
Poisson model is not always positive definite (the (1 − y/m) ∇²m term), and a source start far
from the truth needs a damped, bounded step. Near the optimum the damping vanishes and the
iteration is Newton's, which converges in a few steps.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from shared.localization.model import Channel, Data, nll, nll_grad_hess

MAX_POSITION_STEP_M = 10.0
MAX_LOG_STEP = 2.0
LN_S_BOUNDS = (np.log(1e-6), np.log(1e13))
LN_B_BOUNDS = (np.log(1e-9), np.log(1e9))


@dataclass(frozen=True)
class FitResult:
    """Parameters at the optimum, L there, the Hessian, and whether it converged."""

    theta: np.ndarray
    nll: float
    hessian: np.ndarray
    n_sources: int
    converged: bool
    iterations: int


@dataclass(frozen=True)
class Bounds:
    """Box for the source positions (a source may not wander off to infinity)."""

    east_m: tuple[float, float]
    north_m: tuple[float, float]


def _clip(theta: np.ndarray, n_sources: int, bounds: Bounds) -> np.ndarray:
    out = theta.copy()
    k = n_sources
    out[0 : 3 * k : 3] = np.clip(out[0 : 3 * k : 3], *bounds.east_m)
    out[1 : 3 * k : 3] = np.clip(out[1 : 3 * k : 3], *bounds.north_m)
    out[2 : 3 * k : 3] = np.clip(out[2 : 3 * k : 3], *LN_S_BOUNDS)
    if out.size > 3 * k:
        out[3 * k] = np.clip(out[3 * k], *LN_B_BOUNDS)
    return out


def _cap_step(step: np.ndarray, n_sources: int) -> np.ndarray:
    """Scale the whole step so no position moves > 10 m and no log > 2 (keeps the direction)."""
    k = n_sources
    pos = np.abs(np.concatenate([step[0 : 3 * k : 3], step[1 : 3 * k : 3]]))
    logs = np.abs(np.concatenate([step[2 : 3 * k : 3], step[3 * k :]]))
    worst = max(
        float(pos.max()) / MAX_POSITION_STEP_M if pos.size else 0.0,
        float(logs.max()) / MAX_LOG_STEP if logs.size else 0.0,
    )
    return step / worst if worst > 1.0 else step


def maximize_likelihood(
    data: Data,
    theta0: np.ndarray,
    n_sources: int,
    channel: Channel,
    background_cps: float | None,
    bounds: Bounds,
    fixed: np.ndarray | None = None,
    max_iter: int = 60,
    tol: float = 1e-7,
) -> FitResult:
    """Minimise L from theta0; `fixed` (bool mask) parameters keep their start value.

    Stops when the predicted decrease of L is below `tol` (L is in units of log-likelihood,
    so 1e-7 is far below any statistical resolution).
    """
    theta = _clip(np.asarray(theta0, dtype=float), n_sources, bounds)
    free = np.ones(theta.size, bool) if fixed is None else ~fixed
    value, grad, hess = nll_grad_hess(data, theta, n_sources, channel, background_cps)
    lam = 1e-4
    converged = False
    it = 0
    for it in range(1, max_iter + 1):  # noqa: B007 — the count is returned
        g = grad[free]
        h = hess[np.ix_(free, free)]
        scale = np.maximum(np.abs(np.diag(h)), 1e-12)
        step = None
        for _ in range(30):
            try:
                c = np.linalg.cholesky(h + lam * np.diag(scale))
            except np.linalg.LinAlgError:
                lam = max(lam * 10.0, 1e-6)
                continue
            step = -np.linalg.solve(c.T, np.linalg.solve(c, g))
            break
        if step is None:
            break
        full = np.zeros_like(theta)
        full[free] = step
        full = _cap_step(full, n_sources)
        predicted = -float(grad @ full) - 0.5 * float(full @ hess @ full)
        if abs(predicted) < tol and lam < 1e-2:
            converged = True
            break
        trial = _clip(theta + full, n_sources, bounds)
        v_trial = nll(data, trial, n_sources, channel, background_cps)
        if v_trial < value:
            theta = trial
            improvement = value - v_trial
            value, grad, hess = nll_grad_hess(data, theta, n_sources, channel, background_cps)
            lam = max(lam / 5.0, 1e-9)
            if improvement < tol:
                converged = True
                break
        else:
            lam *= 8.0
            if lam > 1e8:
                break
    return FitResult(theta, value, hess, n_sources, converged, it)


def fit_from_starts(
    data: Data,
    race: Data,
    starts: list[np.ndarray],
    n_sources: int,
    channel: Channel,
    background_cps: float | None,
    bounds: Bounds,
) -> FitResult:
    """Best of several starts: each is fitted on `race` (the survey binned into small cells,
    a few hundred to a few thousand rows), the winner is polished on every measurement.

    Why: the starts differ by metres, the cells by decimetres, so the race picks the right
    basin at a fraction of the cost; the polish removes the binning's small bias.
    """
    best: FitResult | None = None
    for theta0 in starts:
        res = maximize_likelihood(
            race, theta0, n_sources, channel, background_cps, bounds, max_iter=25
        )
        if best is None or res.nll < best.nll:
            best = res
    if best is None:
        raise ValueError("fit_from_starts needs at least one start")
    return maximize_likelihood(data, best.theta, n_sources, channel, background_cps, bounds)
