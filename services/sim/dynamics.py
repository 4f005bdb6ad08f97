"""UAS dynamics: a double integrator with speed and acceleration limits tracking setpoints.

Why a double integrator (Barzilov et al. §4.1): kinematic points turn instantly and make any
controller look good; a vehicle with bounded acceleration lags its slot, which is what the brain
must cope with. The tracking law is a critically damped PD on position with velocity feed-forward.
"""

from __future__ import annotations

import numpy as np


class DoubleIntegrator:
    """N vehicles in the plane; `step` advances them by dt towards their setpoints."""

    def __init__(
        self,
        positions_m: np.ndarray,
        max_speed_mps: float,
        max_accel_mps2: float,
        bandwidth_radps: float = 2.0,
    ):
        self.positions_m = np.array(positions_m, dtype=float)
        self.velocities_mps = np.zeros_like(self.positions_m)
        self.max_speed_mps = max_speed_mps
        self.max_accel_mps2 = max_accel_mps2
        self._kp = bandwidth_radps**2
        self._kd = 2.0 * bandwidth_radps

    def step(self, target_m: np.ndarray, target_vel_mps: np.ndarray, dt_s: float) -> None:
        """Semi-implicit Euler step with |a| ≤ max_accel and |v| ≤ max_speed per vehicle."""
        accel = self._kp * (target_m - self.positions_m) + self._kd * (
            target_vel_mps - self.velocities_mps
        )
        a_norm = np.hypot(accel[:, 0], accel[:, 1])
        over = a_norm > self.max_accel_mps2
        if over.any():
            accel[over] *= (self.max_accel_mps2 / a_norm[over])[:, None]
        v = self.velocities_mps + accel * dt_s
        v_norm = np.hypot(v[:, 0], v[:, 1])
        over = v_norm > self.max_speed_mps
        if over.any():
            v[over] *= (self.max_speed_mps / v_norm[over])[:, None]
        self.velocities_mps = v
        self.positions_m = self.positions_m + v * dt_s
