"""PID with anti-windup: R_c = K_p e + K_i ∫e dt + K_d de/dt (seed Eq. 3).

Why anti-windup: far from the contour e_s is large for tens of seconds; an unclamped integral
would then overshoot the contour by metres. The integral is clamped and frozen while the output
saturates in the direction of the error or the error is outside `integration_band`
(conditional integration: the integral only learns the small steady bias near the set point).
The derivative acts on a low-pass-filtered error so that Poisson noise is not amplified.
"""

from __future__ import annotations

import math


class PID:
    """A discrete PID; `update(e, dt)` returns the clamped output."""

    def __init__(
        self,
        kp: float,
        ki: float,
        kd: float,
        integral_limit: float,
        output_limit: float,
        derivative_tau_s: float = 0.5,
        integration_band: float = math.inf,
    ):
        if integral_limit < 0 or output_limit <= 0 or derivative_tau_s < 0:
            raise ValueError("PID limits must be positive and the derivative time constant >= 0")
        self.kp, self.ki, self.kd = kp, ki, kd
        self.integral_limit = integral_limit
        self.output_limit = output_limit
        self.derivative_tau_s = derivative_tau_s
        self.integration_band = integration_band
        self.reset()

    def reset(self) -> None:
        """Forget the integral and the derivative history (on a mode change)."""
        self.integral = 0.0
        self._e_filtered: float | None = None
        self._derivative = 0.0

    def update(self, error: float, dt_s: float) -> float:
        if not math.isfinite(error):
            raise ValueError(f"PID error must be finite, got {error}")
        if dt_s > 0:
            if self._e_filtered is None:
                self._e_filtered = error
            else:
                alpha = dt_s / (self.derivative_tau_s + dt_s)
                previous = self._e_filtered
                self._e_filtered = previous + alpha * (error - previous)
                self._derivative = (self._e_filtered - previous) / dt_s
        unsat = self.kp * error + self.ki * self.integral + self.kd * self._derivative
        saturated_same_sign = abs(unsat) >= self.output_limit and unsat * error > 0
        if dt_s > 0 and not saturated_same_sign and abs(error) <= self.integration_band:
            self.integral += error * dt_s
            self.integral = max(-self.integral_limit, min(self.integral_limit, self.integral))
        out = self.kp * error + self.ki * self.integral + self.kd * self._derivative
        return max(-self.output_limit, min(self.output_limit, out))
