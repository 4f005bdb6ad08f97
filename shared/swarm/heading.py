"""Bulk heading of the swarm (seed Eqs. 3–4): ψ = θ_H − π/2 + φ, φ = atan(R_c / R).

Far below the contour (R_c ≫ R) φ → +π/2 and the swarm climbs the gradient (source seeking);
above it φ → −π/2 and it descends; on it φ ≈ 0 and it moves along the level curve.
`direction = +1` moves counter-clockwise round a maximum (the gradient turned by −π/2, the
seed's choice: the maximum stays on the left); `-1` moves clockwise.
"""

from __future__ import annotations

import math


def control_angle(r_c: float, r_const_m: float) -> float:
    """φ = atan(R_c / R) in (−π/2, π/2)."""
    return math.atan2(r_c, r_const_m)


def heading(theta_h_rad: float, phi_rad: float, direction: int = 1) -> float:
    """ψ = θ_H − π/2 + φ (direction +1) or θ_H + π/2 − φ (direction −1), wrapped to (−π, π]."""
    if direction not in (1, -1):
        raise ValueError(f"direction must be +1 or -1, got {direction}")
    psi = theta_h_rad - direction * (math.pi / 2 - phi_rad)
    return wrap_angle(psi)


def wrap_angle(angle_rad: float) -> float:
    """Wrap to (−π, π]."""
    return math.atan2(math.sin(angle_rad), math.cos(angle_rad))
