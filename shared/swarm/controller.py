"""The swarm controller: one pure `step(t_s, readings) -> SwarmDecision` per brain tick.

Pipeline per tick (Barzilov et al. §3–4, docs/design.md §6):
1. readings → ln T_i with Poisson weights, at offsets from the readings' centroid;
2. level T_avg and gradient by the selected estimator (circle, LSQ plane, or cooperative
   Kalman with curvature), moving averages on level and gradient (not for Kalman);
3. θ_H = atan2(∇), e_s = ln(T_r/T_m)/|∇ln T| (metres), R_c = PID(e_s), φ = atan(R_c/R),
   ψ = θ_H − π/2 + φ (contour); ψ = θ_H, then homing on a fitted source (seek);
4. moving average on ψ, speed and acceleration limits, geofence, integrate the virtual centre;
5. adaptive spin from the radius of curvature of the centre's path; slots for the members.
No I/O and no clock: time comes in as `t_s`, so the brain, the fast simulator and the tests
run exactly this code.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence

from shared.swarm.config import ControllerConfig
from shared.swarm.filters import AngleMovingAverage, InformationAverage
from shared.swarm.formation import Formation
from shared.swarm.geofence import Geofence
from shared.swarm.gradient import circle_gradient, information, log_rate, plane_fit
from shared.swarm.heading import control_angle, heading
from shared.swarm.kalman import CooperativeKalman
from shared.swarm.pid import PID
from shared.swarm.spin import AdaptiveSpin, PathCurvature
from shared.swarm.types import MemberReading, Mode, SwarmDecision


class SwarmController:
    """Stateful but pure: the same readings at the same times give the same decisions."""

    def __init__(self, config: ControllerConfig):
        self.config = config
        self.mode: Mode = config.mode
        self.contour_cps = config.contour_cps
        self.phase = "start"
        self.rejected_readings = 0
        self.time_regressions = 0
        self.center_m: tuple[float, float] | None = None
        self.velocity_mps = (0.0, 0.0)
        self._t_last: float | None = None
        self._pid = PID(
            config.kp,
            config.ki,
            config.kd,
            integral_limit=config.integral_limit_m,
            # φ = atan(R_c/R) is within 1° of ±90° beyond this: more is windup, not control.
            output_limit=57.0 * config.r_const_m,
            integration_band=config.r_const_m,
        )
        self._grad_avg = InformationAverage(config.gradient_window_s, config.gradient_max_window_s)
        self._level_avg = InformationAverage(config.level_window_s, config.level_max_window_s)
        self._speed_fraction = 1.0
        self._heading_avg = AngleMovingAverage(config.heading_window_s)
        self._spin = AdaptiveSpin(
            config.spin_min_radps,
            config.spin_max_radps,
            config.spin_gain_m_radps,
            config.spin_direction,
            config.spin_accel_radps2,
            config.spin_rate_radps,
        )
        self._curvature = PathCurvature(config.curvature_span_s)
        self._formation = Formation()
        self._fence = (
            Geofence(config.geofence_min_m, config.geofence_max_m)
            if config.geofence_min_m is not None and config.geofence_max_m is not None
            else None
        )
        self._kalman = CooperativeKalman() if config.estimator == "kalman" else None
        self._centroid_prev: tuple[float, float] | None = None
        self._gradient = (0.0, 0.0)  # filtered ∇ln T
        self._level = math.nan  # filtered ln T at the centre
        self._history: deque[tuple[float, float, float, float, float]] = deque()
        self._source: tuple[float, float] | None = None
        self._t_last_fit = -math.inf
        self._e_s = 0.0
        self._r_c = 0.0
        self._theta_h = 0.0
        self._psi = 0.0
        self._t_pid: float | None = None
        self._rho = math.inf  # radius of curvature of the centre's path
        self._sigma_angle = math.inf  # σ of the filtered gradient's direction

    # --- mission ----------------------------------------------------------------------------

    def set_mission(self, mode: Mode, contour_cps: float | None = None) -> None:
        """Change mode safely: the PID and the source fit restart, velocity stays continuous."""
        if mode == "contour" and (contour_cps is None or not contour_cps > 0):
            raise ValueError("mode 'contour' needs a positive contour_cps")
        self.mode = mode
        self.contour_cps = contour_cps
        self._pid.reset()
        self._t_pid = None
        self._source = None
        self.phase = "start"

    def adopt(self, center_m: tuple[float, float], velocity_mps: tuple[float, float]) -> None:
        """Take another replica's centre and velocity (a standby brain follows the active one,
        so that on a takeover the swarm's centre continues instead of jumping)."""
        if all(math.isfinite(v) for v in (*center_m, *velocity_mps)):
            self.center_m = center_m
            self.velocity_mps = velocity_mps

    def respace(self) -> None:
        """Re-assign the slots from the members' positions at the next step (a takeover: the
        slots this replica computed in the shadow need not be where the members are)."""
        self._formation.order = ()

    # --- the tick ---------------------------------------------------------------------------

    def step(self, t_s: float, readings: Sequence[MemberReading]) -> SwarmDecision:
        """Advance to `t_s` with the latest reading of every present member.

        The first call needs at least one finite member position (it places the virtual centre
        at their mean): the brain starts ticking once a member has reported.
        """
        cfg = self.config
        if not math.isfinite(t_s):
            raise ValueError(f"t_s must be finite, got {t_s}")
        if self._t_last is not None and t_s < self._t_last:
            self.time_regressions += 1  # a tick older than the last one: treat as dt = 0
            t_s = self._t_last
        dt = 0.0 if self._t_last is None else t_s - self._t_last
        self._t_last = t_s
        present: dict[str, MemberReading] = {}
        for r in readings:
            if math.isfinite(r.east_m) and math.isfinite(r.north_m):
                present[r.uas_id] = r
            else:
                self.rejected_readings += 1
        positions = {u: (r.east_m, r.north_m) for u, r in present.items()}
        if self.center_m is None:
            if not positions:
                raise ValueError("the first step needs at least one member position")
            self.center_m = _mean(list(positions.values()))
        self._formation.update_members(
            sorted(present), positions, self.center_m, self._spin.phase_rad
        )
        usable = [r for r in present.values() if r.usable and _finite_reading(r)]
        self.rejected_readings += sum(
            1 for r in present.values() if r.usable and not _finite_reading(r)
        )
        curvature = None
        if usable:
            curvature = self._estimate(t_s, dt, usable)
            desired = self._desired_velocity(t_s, usable)
        else:
            self.phase = "no_data"
            desired = (0.0, 0.0)
        self._move(dt, desired)
        rho = self._curvature.update(t_s, *self.center_m)
        self._rho = rho
        if curvature is not None and curvature != 0.0:
            rho = 1.0 / abs(curvature)
        seeking = self.mode == "seek" and self.phase == "climb"
        spin_target = self._spin.target_radps(rho, seeking)
        if self.mode == "seek" and self.phase in ("home", "found"):
            spin_target = self._spin.direction * self._spin.max_radps
        if self.mode == "hold" or self.phase == "no_data":
            spin_target = self._spin.rate_radps
        spin_rate, spin_phase = self._spin.step(dt, spin_target)
        slots = self._formation.slots(
            self.center_m, self.velocity_mps, cfg.radius_m, spin_phase, spin_rate
        )
        t_avg = math.exp(self._level) if math.isfinite(self._level) else 0.0
        gx, gy = self._gradient
        return SwarmDecision(
            t_s=t_s,
            mode=self.mode,
            phase=self.phase,
            center_east_m=self.center_m[0],
            center_north_m=self.center_m[1],
            vel_east_mps=self.velocity_mps[0],
            vel_north_mps=self.velocity_mps[1],
            heading_rad=self._psi,
            radius_m=cfg.radius_m,
            spin_phase_rad=spin_phase,
            spin_rate_radps=spin_rate,
            slots=slots,
            t_avg_cps=t_avg,
            gradient_east_cps_per_m=t_avg * gx,
            gradient_north_cps_per_m=t_avg * gy,
            theta_h_rad=self._theta_h,
            e_s=self._e_s,
            r_c=self._r_c,
            n_usable=len(usable),
            estimator=cfg.estimator,
            curvature_per_m=curvature,
            source_east_m=None if self._source is None else self._source[0],
            source_north_m=None if self._source is None else self._source[1],
        )

    # --- estimation -------------------------------------------------------------------------

    def _estimate(self, t_s: float, dt: float, usable: list[MemberReading]) -> float | None:
        """Update level, gradient and θ_H; return the level-curve curvature (Kalman only)."""
        cfg = self.config
        logs = [log_rate(r) for r in usable]
        values = [v for v, _ in logs]
        weights = [w for _, w in logs]
        centroid = _mean([(r.east_m, r.north_m) for r in usable])
        offsets = [(r.east_m - centroid[0], r.north_m - centroid[1]) for r in usable]
        if self.mode == "seek":  # the source fit's memory
            for r, (v, w) in zip(usable, logs, strict=True):
                self._history.append((t_s, r.east_m, r.north_m, v, w))
            while self._history and self._history[0][0] < t_s - cfg.source_fit_window_s:
                self._history.popleft()
        curvature = None
        live = max(r.live_time_s for r in usable)
        # Sliding windows overlap: a tick brings only dt/window of new counts.
        overlap = min(1.0, dt / live) if dt > 0 and live > 0 else 1.0
        if self._kalman is not None:
            if self._centroid_prev is not None:
                self._kalman.predict(
                    centroid[0] - self._centroid_prev[0], centroid[1] - self._centroid_prev[1], dt
                )
            floor2 = cfg.kalman_measurement_floor**2
            self._kalman.update(values, offsets, [1.0 / (w * overlap) + floor2 for w in weights])
            self._level = self._kalman.level
            self._gradient = self._kalman.gradient
            curvature = self._kalman.curvature_per_m()
            sigma_level, sigma_angle = self._kalman.uncertainty()
        else:
            level, gx, gy = self._instant_estimate(values, offsets, weights)
            self._level, sigma_level = self._level_avg.update_scalar(
                t_s, level, overlap * sum(weights), cfg.level_sigma_target
            )
            jxx, jxy, jyy = information(offsets, weights)
            mean, sigma_angle = self._grad_avg.update_vector(
                t_s,
                (gx, gy),
                (jxx * overlap, jxy * overlap, jyy * overlap),
                cfg.gradient_sigma_target_rad,
                prior=self._gradient,
            )
            if mean is not None:
                self._gradient = mean
        self._sigma_angle = sigma_angle
        self._speed_fraction = max(
            cfg.min_speed_fraction,
            min(
                1.0,
                cfg.level_sigma_target / max(sigma_level, 1e-12),
                cfg.gradient_sigma_target_rad / max(sigma_angle, 1e-12),
            ),
        )
        self._centroid_prev = centroid
        self._theta_h = math.atan2(self._gradient[1], self._gradient[0])
        return curvature

    def _instant_estimate(
        self, values: list[float], offsets: list[tuple[float, float]], weights: list[float]
    ) -> tuple[float, float, float]:
        """This tick's (ln T at the centroid, ∇ln T) from the circle sum or the plane fit."""
        n = len(values)
        if self.config.estimator == "circle" and n >= 3:
            gx, gy = circle_gradient(values, offsets, self.config.radius_m)
            return sum(values) / n, gx, gy
        level, gx, gy, rank = plane_fit(values, offsets, weights)
        if rank == 3:
            return level, gx, gy
        if rank == 2:
            # Only the baseline component is observed: keep the previous perpendicular one.
            norm = math.hypot(gx, gy)
            if norm > 0:
                ux, uy = gx / norm, gy / norm
                px, py = self._gradient
                along_prev = px * ux + py * uy
                return level, gx + px - along_prev * ux, gy + py - along_prev * uy
        return level, *self._gradient

    # --- control ----------------------------------------------------------------------------

    def _desired_velocity(self, t_s: float, usable: list[MemberReading]) -> tuple[float, float]:
        cfg = self.config
        speed = cfg.centre_speed_mps * self._speed_fraction
        if self.mode == "contour" and math.isfinite(self._rho):
            # On a tight level curve the heading must turn fast: slow down, not cut inside.
            limit = cfg.max_turn_rate_radps * self._rho
            speed = min(speed, max(limit, cfg.min_speed_fraction * cfg.centre_speed_mps))
        g_norm = math.hypot(*self._gradient)
        if self.mode == "hold":
            self.phase = "hold"
            return (0.0, 0.0)
        if g_norm == 0.0:  # one member, or no baseline yet: no direction to go
            self.phase = "no_gradient"
            return (0.0, 0.0)
        if self.mode == "contour":
            assert self.contour_cps is not None
            e_log = math.log(self.contour_cps) - self._level
            self._e_s = e_log / max(g_norm, cfg.min_log_gradient_per_m)
            self._r_c = self._pid.update(self._e_s, self._dt_since_pid(t_s))
            r_const = cfg.r_const_m
            if cfg.approach_time_s is not None:  # R ∝ v: the same radial time constant R/v
                r_const = max(0.3, cfg.approach_time_s * speed)
            phi = control_angle(self._r_c, r_const)
            self.phase = "track" if abs(phi) < math.radians(60) else "approach"
            psi = heading(self._theta_h, phi, cfg.contour_direction)
            self._psi = self._heading_avg.update(t_s, psi)
            return (speed * math.cos(self._psi), speed * math.sin(self._psi))
        return self._seek_velocity(t_s, speed, g_norm)

    def _dt_since_pid(self, t_s: float) -> float:
        last = self._t_pid
        self._t_pid = t_s
        return 0.0 if last is None else max(0.0, t_s - last)

    def _seek_velocity(self, t_s: float, speed: float, g_norm: float) -> tuple[float, float]:
        """Climb the gradient; near the maximum, home on the fitted point source."""
        cfg = self.config
        assert self.center_m is not None
        home_distance = cfg.seek_home_distance_m or 3.0 * cfg.radius_m
        d_est = 2.0 / max(g_norm, cfg.min_log_gradient_per_m)  # point source: |∇ln T| = 2/d
        near = self.phase in ("home", "found") or (
            d_est < home_distance and self._sigma_angle < 0.5
        )
        if near and t_s - self._t_last_fit >= cfg.source_fit_interval_s:
            self._t_last_fit = t_s
            self._refit_source(d_est)
        if self._source is None:
            # Climbing, a noisy direction costs only path length, not accuracy: full speed.
            self.phase = "climb"
            self._e_s = d_est
            self._psi = self._heading_avg.update(t_s, self._theta_h)
            v = min(cfg.centre_speed_mps, cfg.home_gain_per_s * d_est)
            return (v * math.cos(self._psi), v * math.sin(self._psi))
        dx = self._source[0] - self.center_m[0]
        dy = self._source[1] - self.center_m[1]
        dist = math.hypot(dx, dy)
        self._e_s = dist
        self.phase = "found" if dist < cfg.found_tolerance_m else "home"
        if dist < 1e-9:
            return (0.0, 0.0)
        self._psi = math.atan2(dy, dx)
        v = min(speed, cfg.home_gain_per_s * dist)
        return (v * dx / dist, v * dy / dist)

    def _refit_source(self, d_est: float) -> None:
        import numpy as np

        from shared.swarm.source_fit import fit_point_source

        assert self.center_m is not None
        if len(self._history) < 8:
            return
        rows = np.array(self._history)
        spread = np.linalg.eigvalsh(np.cov(rows[:, 1:3].T))
        if spread[0] < (0.25 * self.config.radius_m) ** 2:
            return  # positions (nearly) on a line: a point source is not determined
        if self._source is not None:
            guess = self._source
        else:
            d = min(d_est, 3.0 * self.config.radius_m)
            guess = (
                self.center_m[0] + d * math.cos(self._theta_h),
                self.center_m[1] + d * math.sin(self._theta_h),
            )
        fit = fit_point_source(rows[:, 1:3], rows[:, 3], rows[:, 4], guess)
        limit = 4.0 * (self.config.seek_home_distance_m or 3.0 * self.config.radius_m)
        if (
            fit is None
            or fit[3] > self.config.source_fit_max_rms
            or math.dist((fit[0], fit[1]), self.center_m) > limit
        ):
            self._source = None
            return
        self._source = (fit[0], fit[1])

    def _move(self, dt: float, desired: tuple[float, float]) -> None:
        """Acceleration-limit the velocity, keep it inside the fence, integrate the centre."""
        cfg = self.config
        assert self.center_m is not None
        vx, vy = self.velocity_mps
        dvx, dvy = desired[0] - vx, desired[1] - vy
        dv = math.hypot(dvx, dvy)
        max_dv = cfg.max_accel_mps2 * dt
        if dv > max_dv:
            dvx, dvy = dvx * max_dv / dv, dvy * max_dv / dv
        vx, vy = vx + dvx, vy + dvy
        limit = cfg.centre_speed_mps
        v = math.hypot(vx, vy)
        if v > limit:
            vx, vy = vx * limit / v, vy * limit / v
        center = (self.center_m[0] + vx * dt, self.center_m[1] + vy * dt)
        if self._fence is not None:
            center, (vx, vy), _ = self._fence.clamp(
                center, (vx, vy), cfg.radius_m, cfg.geofence_margin_m
            )
        self.center_m = center
        self.velocity_mps = (vx, vy)


def _mean(points: Sequence[tuple[float, float]]) -> tuple[float, float]:
    n = len(points)
    return (sum(p[0] for p in points) / n, sum(p[1] for p in points) / n)


def _finite_reading(r: MemberReading) -> bool:
    if r.live_time_s > 0:
        return math.isfinite(r.counts) and math.isfinite(r.live_time_s) and r.counts >= 0
    return math.isfinite(r.rate_cps) and r.rate_cps >= 0
