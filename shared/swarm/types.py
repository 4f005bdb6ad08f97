"""Inputs and outputs of the pure swarm controller (no I/O: the brain maps them to the wire)."""

from __future__ import annotations

from typing import Literal

import msgspec

Mode = Literal["seek", "contour", "hold"]


class MemberReading(msgspec.Struct, frozen=True):
    """One member's latest fused measurement, in local ENU metres.

    `counts` over `live_time_s` is the measurement; `rate_cps` is used only when live time is 0
    (a sensor that reports rates). `usable=False` keeps the member in formation but out of the
    estimate (no RTK fix, sensor unplugged, stale data).
    """

    uas_id: str
    east_m: float
    north_m: float
    rate_cps: float
    counts: float
    live_time_s: float
    usable: bool = True


class Slot(msgspec.Struct, frozen=True):
    """Where a member should be now, and how fast that point moves (velocity feed-forward)."""

    uas_id: str
    east_m: float
    north_m: float
    vel_east_mps: float
    vel_north_mps: float


class SwarmDecision(msgspec.Struct, frozen=True):
    """Everything the controller decided in one tick; angles in rad from +x (east), ccw."""

    t_s: float
    mode: Mode
    phase: str  # seek: climb, home, found; contour: approach, track; hold: no_data, hold
    center_east_m: float
    center_north_m: float
    vel_east_mps: float
    vel_north_mps: float
    heading_rad: float
    radius_m: float
    spin_phase_rad: float
    spin_rate_radps: float
    slots: tuple[Slot, ...]
    t_avg_cps: float
    gradient_east_cps_per_m: float
    gradient_north_cps_per_m: float
    theta_h_rad: float
    e_s: float
    r_c: float
    n_usable: int
    estimator: str
    curvature_per_m: float | None = None
    source_east_m: float | None = None
    source_north_m: float | None = None
