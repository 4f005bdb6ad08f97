"""The fast in-process simulator: field → sensors → controller → vehicles, no mesh, no clock.

Why in-process: the controller is pure, so the simulator calls exactly the code the brain runs,
thousands of times faster than real time. Each step of dt: members count at their positions
(sensor model), every 1/control_rate the controller gets one reading per member and returns
slots, and the double integrators track the slots (position + velocity feed-forward,
extrapolated between ticks as the agent does). A survey's slots come from its lane plan
instead; after the mission, `[mission] refine_s` of orbits about the least certain source
(`services.sim.refine`) come from the estimate on the counts logged so far.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from services.sim.channels import GROSS, sim_channels
from services.sim.dynamics import DoubleIntegrator
from services.sim.measurements import LogBuilder
from services.sim.refine import SimRefinement
from services.sim.result import SimResult
from services.sim.sensor import PoissonSensor, RadiusJitterSensor
from shared.radiation_field import Field
from shared.scenario import Scenario, check_cost
from shared.swarm.config import ControllerConfig
from shared.swarm.controller import SwarmController
from shared.swarm.survey import SurveyPlan, plan_lanes
from shared.swarm.types import MemberReading, SwarmDecision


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
    n_main = round(scenario.duration_s / dt)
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
    alive = np.ones(n, dtype=bool)
    absence = _LastMember(sw.lose_uas_at_s, sw.join_uas_at_s, n)
    alive[-1] = absence.present(0.0)
    survey = _survey_plan(scenario, [u for k, u in enumerate(ids) if alive[k]])
    t_covered: float | None = None
    channels = sim_channels(field_model)
    nuclide_channels = [c for c in channels if c.nuclide is not None]
    channel_rng = np.random.default_rng([scenario.seed, 1])  # gross draws stay as before
    log = LogBuilder(dt, [c.name for c in channels]) if isinstance(sensor, PoissonSensor) else None
    refine_steps = round(scenario.mission.refine_s / dt)
    n_steps = n_main + refine_steps
    refinement: SimRefinement | None = None
    refine_end = n_steps
    members = np.full((n_steps + 1, n, 2), np.nan)
    members[0] = vehicles.positions_m
    members[0, ~alive] = np.nan
    slot_pos = vehicles.positions_m.copy()
    slot_vel = np.zeros_like(slot_pos)
    t_tick = 0.0
    decisions: list[SwarmDecision] = []
    index = {u: k for k, u in enumerate(ids)}
    steps_run = n_steps
    for i in range(n_steps):
        t = i * dt
        if alive[-1] != absence.present(t):
            alive[-1] = not alive[-1]
            if survey is not None and alive[-1]:
                here = vehicles.positions_m[-1]
                survey.join(ids[-1], at_m=(float(here[0]), float(here[1])))
            elif survey is not None:
                survey.lose(ids[-1])
        if refinement is None:
            covered = survey is not None and i % every == 0 and survey.complete
            if covered:
                t_covered = t
            if covered or i >= n_main:
                if refine_steps == 0 or log is None:
                    steps_run = i
                    break
                refinement = SimRefinement(scenario, field_model, t)
                refine_end = i + refine_steps
        if refinement is not None:
            if i >= refine_end:
                steps_run = i
                break
            if i % every == 0:
                assert log is not None
                if refinement.due(t):
                    partial = SimResult(
                        np.arange(i + 1) * dt, members[: i + 1], ids, decisions, 0.0, log.build()
                    )
                    centre = members[i][alive].mean(axis=0)
                    refinement.new_leg(t, partial, (float(centre[0]), float(centre[1])))
                _orbit_slots(refinement, ids, alive, vehicles.positions_m, t, slot_pos, slot_vel)
                t_tick = t
        elif survey is not None:
            if i % every == 0:
                _survey_slots(survey, ids, alive, vehicles.positions_m, slot_pos, slot_vel)
                t_tick = t
        elif i > 0 and i % every == 0:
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
        if log is not None:
            assert isinstance(sensor, PoissonSensor)
            counts = {GROSS: sensor.last_counts}
            if nuclide_channels:
                pos = vehicles.positions_m
                rates = field_model.source_rates_cps(pos[:, 0], pos[:, 1], t)
                for c in nuclide_channels:
                    counts[c.name] = channel_rng.poisson(
                        dt * (c.weights @ rates + c.background_cps)
                    )
            log.add(vehicles.positions_m, alive, counts)
        vehicles.step(slot_pos + slot_vel * (t - t_tick), slot_vel, dt)
        members[i + 1] = vehicles.positions_m
        members[i + 1, ~alive] = np.nan
    members = members[: steps_run + 1]
    t_s = np.arange(steps_run + 1) * dt
    progress = None
    if survey is not None:
        progress = {
            "lanes_total": len(survey.lanes),
            "lanes_done": len(survey.done),
            "covered": survey.complete,
            "time_to_cover_s": t_covered,
        }
    return SimResult(
        t_s,
        members,
        ids,
        decisions,
        time.perf_counter() - wall0,
        log.build() if log is not None else None,
        progress,
        refinement.summary(float(t_s[-1])) if refinement is not None else None,
    )


@dataclass(frozen=True)
class _LastMember:
    """When the last member flies with the swarm: lost at `lose_s`, joining at `join_s`
    (from the start when it is not lost first, back after the loss when it is)."""

    lose_s: float | None
    join_s: float | None
    n: int

    def present(self, t_s: float) -> bool:
        if self.n < 2:
            return True
        lost = self.lose_s is not None and t_s >= self.lose_s
        joined = self.join_s is not None and t_s >= self.join_s
        if self.join_s is None:
            return not lost
        if self.lose_s is None:
            return joined
        return not lost or joined


def _survey_plan(scenario: Scenario, ids: list[str]) -> SurveyPlan | None:
    mi = scenario.mission
    if mi.mode != "survey":
        return None
    assert mi.area_min_m is not None and mi.area_max_m is not None
    assert mi.line_spacing_m is not None
    return SurveyPlan(plan_lanes(mi.area_min_m, mi.area_max_m, mi.line_spacing_m), ids)


def _survey_slots(
    plan: SurveyPlan,
    ids: list[str],
    alive: np.ndarray,
    positions_m: np.ndarray,
    slot_pos: np.ndarray,
    slot_vel: np.ndarray,
) -> None:
    """Each live member's slot is its waypoint (hover in place when it has none left)."""
    here = {
        ids[k]: (float(positions_m[k, 0]), float(positions_m[k, 1])) for k in np.flatnonzero(alive)
    }
    for uid, wp in plan.update(here).items():
        k = ids.index(uid)
        slot_pos[k] = here[uid] if wp is None else (wp.east_m, wp.north_m)
        slot_vel[k] = 0.0


def _orbit_slots(
    refinement: SimRefinement,
    ids: list[str],
    alive: np.ndarray,
    positions_m: np.ndarray,
    t_s: float,
    slot_pos: np.ndarray,
    slot_vel: np.ndarray,
) -> None:
    """Each live member's orbit slot (with its velocity); hold the slots once settled."""
    if refinement.flight is None:
        slot_vel[:] = 0.0
        return
    here = {
        ids[k]: (float(positions_m[k, 0]), float(positions_m[k, 1])) for k in np.flatnonzero(alive)
    }
    for slot in refinement.flight.step(t_s, here).slots:
        k = ids.index(slot.uas_id)
        slot_pos[k] = (slot.east_m, slot.north_m)
        slot_vel[k] = (slot.vel_east_mps, slot.vel_north_mps)
