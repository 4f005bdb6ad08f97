"""Controller configuration: one msgspec Struct, decoded strictly (unknown keys are errors)."""

from __future__ import annotations

import math
from typing import Annotated, Literal

import msgspec
from msgspec import Meta

from shared.swarm.types import Mode

Positive = Annotated[float, Meta(gt=0.0, le=1e6)]
NonNegative = Annotated[float, Meta(ge=0.0, le=1e6)]
Direction = Literal[1, -1]
Estimator = Literal["circle", "lsq", "kalman"]


class ControllerConfig(msgspec.Struct, frozen=True, forbid_unknown_fields=True, kw_only=True):
    """Tuning of `SwarmController`; every default is scale-free (see docs/swarm.md).

    Gains act on e_s = ln(T_r/T_m) / |∇ln T|, the first-order distance to the contour in
    metres, so the same gains work for any source strength and contour level.
    """

    mode: Mode = "contour"
    contour_cps: Positive | None = None
    radius_m: Positive = 2.0
    max_speed_mps: Positive = 2.0  # of a member; the centre cruises slower (spin adds ω r)
    cruise_speed_mps: Positive | None = None
    max_accel_mps2: Positive = 1.0  # of the centre command
    estimator: Estimator = "lsq"
    gradient_window_s: NonNegative = 0.5  # minimum averaging window of the gradient
    gradient_max_window_s: NonNegative = 4.0
    gradient_sigma_target_rad: Positive = 0.1  # stop growing the window at this angle σ
    level_window_s: NonNegative = 0.5
    level_max_window_s: NonNegative = 2.0
    level_sigma_target: Positive = 0.03  # of ln T
    heading_window_s: NonNegative = 0.2
    min_speed_fraction: Annotated[float, Meta(gt=0.0, le=1.0)] = 0.3
    max_turn_rate_radps: Positive = 0.1  # centre speed ≤ this × path radius of curvature
    kp: float = 1.0
    ki: float = 0.05
    kd: float = 0.5
    integral_limit_m: NonNegative = 10.0
    r_const_m: Positive = 3.0  # R of φ = atan(R_c / R)
    approach_time_s: Positive | None = None  # if set, R = this × current speed
    min_log_gradient_per_m: Positive = 0.005
    contour_direction: Direction = 1
    spin_min_radps: NonNegative = 0.05
    spin_max_radps: NonNegative = 0.3
    spin_gain_m_radps: NonNegative = 2.5
    spin_direction: Direction = 1
    spin_rate_radps: float | None = None  # fixed rate (experiments); None = adaptive
    spin_accel_radps2: Positive = 0.05
    curvature_span_s: Positive = 2.0
    geofence_min_m: tuple[float, float] | None = None
    geofence_max_m: tuple[float, float] | None = None
    geofence_margin_m: NonNegative = 0.5
    seek_home_distance_m: Positive | None = None  # default 3 r
    source_fit_window_s: Positive = 6.0
    source_fit_interval_s: Positive = 0.5
    source_fit_max_rms: Positive = 0.5
    found_tolerance_m: Positive = 0.3
    home_gain_per_s: Positive = 0.5
    kalman_measurement_floor: NonNegative = 0.02  # ln units, added to the Poisson variance

    def __post_init__(self) -> None:
        if self.mode == "contour" and self.contour_cps is None:
            raise ValueError("mode 'contour' needs contour_cps")
        if self.gradient_window_s > self.gradient_max_window_s:
            raise ValueError("gradient_window_s must not exceed gradient_max_window_s")
        if self.level_window_s > self.level_max_window_s:
            raise ValueError("level_window_s must not exceed level_max_window_s")
        if self.spin_min_radps > self.spin_max_radps:
            raise ValueError("spin_min_radps must not exceed spin_max_radps")
        if (self.geofence_min_m is None) != (self.geofence_max_m is None):
            raise ValueError("geofence needs both geofence_min_m and geofence_max_m")
        for name in ("kp", "ki", "kd"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"{name} must be finite")

    @property
    def centre_speed_mps(self) -> float:
        """Cruise speed of the centre: what the members can follow while spinning at the max."""
        if self.cruise_speed_mps is not None:
            return min(self.cruise_speed_mps, self.max_speed_mps)
        spin = (
            abs(self.spin_rate_radps) if self.spin_rate_radps is not None else self.spin_max_radps
        )
        return max(0.3 * self.max_speed_mps, self.max_speed_mps - spin * self.radius_m - 0.1)
