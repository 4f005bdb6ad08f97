"""The fast in-process simulator: field → sensors → controller → vehicles, no mesh, no clock.

Why in-process: the controller is pure, so the simulator calls exactly the code the brain runs,
thousands of times faster than real time. Each step of dt: members count at their positions
(sensor model), every 1/control_rate the controller gets one reading per member and returns
slots, and the double integrators track the slots (position + velocity feed-forward,
extrapolated between ticks as the agent does).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from services.sim.dynamics import DoubleIntegrator
from services.sim.sensor import PoissonSensor, RadiusJitterSensor
from shared.radiation_field import Field
from shared.scenario import Scenario, check_cost
from shared.swarm.config import ControllerConfig
from shared.swarm.controller import SwarmController
from shared.swarm.types import MemberReading, SwarmDecision
from shared.tracks import Track


@dataclass
class SimResult(Track):
    """True trajectories (NaN after a member is lost) and the controller's log."""

    decisions: list[SwarmDecision] = field(default_factory=list)
    wall_s: float = 0.0


def start_positions(n: int, center_m: tuple[float, float], radius_m: float) -> np.ndarray:
    """Members evenly on the formation circle, member 0 due east."""
    k = np.arange(n)
    a = 2 * math.pi * k / n
    return np.column_stack([center_m[0] + radius_m * np.cos(a), center_m[1] + radius_m * np.sin(a)])


def run(scenario: Scenario, field_model: Field, config: ControllerConfig) -> SimResult:
    """Simulate the scenario; deterministic for a given seed."""
    check_cost(scenario)  # before allocating: a programmatic scenario skips load_scenario
    wall0 = time.perf_counter()
    sw = scenario.swarm
    rng = np.random.default_rng(scenario.seed)
    dt = scenario.dt_s
    n_steps = round(scenario.duration_s / dt)
    every = max(1, round(1.0 / (sw.control_rate_hz * dt)))
    n = sw.n_uas
    ids = [f"uas{k}" for k in range(n)]
    vehicles = DoubleIntegrator(
        start_positions(n, sw.start_center_m, sw.radius_m), sw.max_speed_mps, sw.max_accel_mps2
    )
    if scenario.sensor.model == "poisson":
        sensor: PoissonSensor | RadiusJitterSensor = PoissonSensor(
            n, scenario.sensor.window_s, dt, rng
        )
    else:
        sensor = RadiusJitterSensor(scenario.sensor.window_s, scenario.sensor.jitter_m, rng)
    controller = SwarmController(config)
    members = np.full((n_steps + 1, n, 2), np.nan)
    members[0] = vehicles.positions_m
    slot_pos = vehicles.positions_m.copy()
    slot_vel = np.zeros_like(slot_pos)
    t_tick = 0.0
    alive = np.ones(n, dtype=bool)
    all_alive = True
    decisions: list[SwarmDecision] = []
    index = {u: k for k, u in enumerate(ids)}
    for i in range(n_steps):
        t = i * dt
        if all_alive and sw.lose_uas_at_s is not None and t >= sw.lose_uas_at_s and n > 1:
            alive[-1] = False
            all_alive = False
        if i > 0 and i % every == 0:
            window = sensor.read(field_model, t)
            readings = [
                MemberReading(
                    uas_id=ids[k],
                    east_m=float(window.positions_m[k, 0]),
                    north_m=float(window.positions_m[k, 1]),
                    rate_cps=float(window.rate_cps[k]),
                    counts=float(window.counts[k]),
                    live_time_s=float(window.live_time_s),
                )
                for k in range(n)
                if alive[k]
            ]
            decision = controller.step(t, readings)
            decisions.append(decision)
            for s in decision.slots:
                k = index[s.uas_id]
                slot_pos[k] = (s.east_m, s.north_m)
                slot_vel[k] = (s.vel_east_mps, s.vel_north_mps)
            t_tick = t
        sensor.step(field_model, t, vehicles.positions_m)
        vehicles.step(slot_pos + slot_vel * (t - t_tick), slot_vel, dt)
        members[i + 1] = vehicles.positions_m
        if not all_alive:
            members[i + 1, ~alive] = np.nan
    t_s = np.arange(n_steps + 1) * dt
    return SimResult(t_s, members, ids, decisions, time.perf_counter() - wall0)
