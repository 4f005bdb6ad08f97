"""Cooperative Kalman filter for level, gradient and Hessian at the formation centre.

After Zhang & Leonard, "Cooperative filters and control for cooperative exploration", IEEE TAC
55(3), 2010: the formation's readings at known offsets p_i from the centre are measurements of a
local Taylor model, and the model is propagated as the centre moves. Here the state is
z = [a, g_x, g_y, h_xx, h_xy, h_yy] of u = ln T at the centre (log space: Poisson counts give
Var(ln T) ≈ 1/counts). Prediction over a centre step Δ:
    a ← a + g·Δ + ½ Δᵀ H Δ,   g ← g + H Δ,   H ← H   (+ process noise),
so the gradient turns as the centre moves along a curved contour *before* the readings say so
(a moving average lags instead). Measurements: y_i = a + g·p_i + ½ p_iᵀ H p_i + v_i, linear in z.
Three members cannot see H in one tick; the spinning formation and the moving centre make it
observable over a few seconds. The level-curve curvature follows from g and H:
    κ = (u_yy u_x² − 2 u_xy u_x u_y + u_xx u_y²) / |∇u|³
(negative around a maximum; 1/|κ| is the radius of the level curve).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np


class CooperativeKalman:
    """6-state KF in log space; call `predict(Δ, dt)` then `update(values, offsets, variances)`."""

    def __init__(
        self,
        q_level: float = 1e-3,
        q_gradient: float = 1e-4,
        q_hessian: float = 1e-5,
        p0_level: float = 10.0,
        p0_gradient: float = 1.0,
        p0_hessian: float = 0.1,
        hessian_limit: float = 5.0,
    ):
        self._q = np.array([q_level, q_gradient, q_gradient, q_hessian, q_hessian, q_hessian])
        self._p0 = np.diag([p0_level, p0_gradient, p0_gradient, p0_hessian, p0_hessian, p0_hessian])
        self.hessian_limit = hessian_limit
        self.z = np.zeros(6)
        self.P = self._p0.copy()
        self.initialized = False

    def reset(self) -> None:
        self.z = np.zeros(6)
        self.P = self._p0.copy()
        self.initialized = False

    def predict(self, dx_m: float, dy_m: float, dt_s: float) -> None:
        """Move the expansion point by (dx, dy) over dt."""
        F = np.eye(6)
        F[0, 1:] = [dx_m, dy_m, 0.5 * dx_m * dx_m, dx_m * dy_m, 0.5 * dy_m * dy_m]
        F[1, 3:5] = [dx_m, dy_m]
        F[2, 4:6] = [dx_m, dy_m]
        self.z = F @ self.z
        self.P = F @ self.P @ F.T + np.diag(self._q * max(dt_s, 0.0))

    def update(
        self,
        values: Sequence[float],
        offsets_m: Sequence[tuple[float, float]],
        variances: Sequence[float],
    ) -> None:
        """Fuse the readings y_i taken at offsets p_i from the expansion point."""
        p = np.asarray(offsets_m, dtype=float).reshape(-1, 2)
        y = np.asarray(values, dtype=float)
        if not self.initialized:
            self.z[0] = float(np.mean(y))
            self.initialized = True
        px, py = p[:, 0], p[:, 1]
        H = np.column_stack([np.ones_like(px), px, py, 0.5 * px * px, px * py, 0.5 * py * py])
        S = H @ self.P @ H.T + np.diag(np.asarray(variances, dtype=float))
        K = np.linalg.solve(S, H @ self.P).T
        self.z = self.z + K @ (y - H @ self.z)
        I_KH = np.eye(6) - K @ H
        self.P = I_KH @ self.P @ I_KH.T + K @ np.diag(np.asarray(variances, dtype=float)) @ K.T
        np.clip(self.z[3:], -self.hessian_limit, self.hessian_limit, out=self.z[3:])

    @property
    def level(self) -> float:
        return float(self.z[0])

    @property
    def gradient(self) -> tuple[float, float]:
        return float(self.z[1]), float(self.z[2])

    def uncertainty(self) -> tuple[float, float]:
        """(σ of the level, σ of the gradient's angle in rad) from the covariance."""
        gx, gy = self.gradient
        g2 = gx * gx + gy * gy
        sigma_level = math.sqrt(max(float(self.P[0, 0]), 0.0))
        if g2 <= 0:
            return sigma_level, math.inf
        pxx, pxy, pyy = float(self.P[1, 1]), float(self.P[1, 2]), float(self.P[2, 2])
        var = (gy * gy * pxx - 2 * gx * gy * pxy + gx * gx * pyy) / (g2 * g2)
        return sigma_level, math.sqrt(max(var, 0.0))

    def curvature_per_m(self) -> float:
        """Signed curvature of the level curve through the centre (0 if the gradient vanishes)."""
        _, ux, uy, uxx, uxy, uyy = (float(v) for v in self.z)
        g2 = ux * ux + uy * uy
        if g2 < 1e-12:
            return 0.0
        return (uyy * ux * ux - 2 * uxy * ux * uy + uxx * uy * uy) / (g2 * math.sqrt(g2))
