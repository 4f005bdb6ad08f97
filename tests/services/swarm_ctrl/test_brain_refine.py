"""The brain in mission mode `refine`: an even, turning orbit about the ground's target, over
the flying members only, published as an ordinary formation command the agents fly."""

from __future__ import annotations

import math
import time

import msgspec
import pytest

from services.swarm_ctrl.brain import Brain
from services.swarm_ctrl.setpoints import SetpointPlanner
from shared.messages import FusedMeasurement, Geofence, Mission, Recall
from shared.swarm.refine_leg import ORBIT_SPEED_FRACTION

FENCE = Geofence(min_east_m=-100, min_north_m=-100, max_east_m=100, max_north_m=100)
TARGET = (26.0, 38.0, 3.5)


def _mission(mode: str = "refine", **changes: object) -> Mission:
    e, n, r = TARGET
    data: dict[str, object] = dict(
        t_ns=time.time_ns(), seq=1, fleet_id="f", mission_id="m1", mode=mode,
        datum_lat_deg=36.0, datum_lon_deg=-115.0, datum_alt_m=700.0, altitude_m=10.0,
        contour_cps=400.0, max_speed_mps=2.0, geofence=FENCE, refine_east_m=e,
        refine_north_m=n, refine_radius_m=r, refine_channel="gross",
    )  # fmt: skip
    data.update(changes)
    return Mission(**data)  # type: ignore[arg-type]


def _fused(uas: str, east: float, north: float) -> FusedMeasurement:
    return FusedMeasurement(
        t_ns=time.time_ns(), seq=1, uas_id=uas, sensor_id="czt-X", batch_seq=1,
        duration_ns=100_000_000, live_time_s=0.1, gross_counts=50, gross_rate_cps=500.0,
        lat_deg=36.0, lon_deg=-115.0, alt_m=710.0, east_m=east, north_m=north, up_m=10.0,
        pos_unc_m=0.02, fix="rtk_fixed",
    )  # fmt: skip


def _brain(positions: dict[str, tuple[float, float]]) -> Brain:
    brain = Brain(runtime=None, fleet="f", brain_id="b")  # type: ignore[arg-type]  # no mesh
    brain.apply_mission(_mission("contour"))
    for uas, (e, n) in positions.items():
        brain.members.add(uas)
        brain.on_fused(_fused(uas, e, n))
    return brain


POSITIONS = {"uas0": (40.0, 38.0), "uas1": (26.0, 50.0), "uas2": (10.0, 38.0)}


def _settle(brain: Brain, seconds: float = 30.0, dt_s: float = 0.1):
    """Perfect vehicles at their slot each tick, on the brain's own clock, until `seconds`."""
    orbit = None
    for k in range(round(seconds / dt_s)):
        brain.now_s = lambda t=k * dt_s: t  # type: ignore[method-assign]
        orbit = brain.refine_tick()
        assert orbit is not None
        for slot in orbit.slots:
            brain.on_fused(_fused(slot.uas_id, slot.east_m, slot.north_m))
    return orbit


def test_refine_orbits_the_target_evenly_at_a_safe_speed() -> None:
    brain = _brain(POSITIONS)
    brain.apply_mission(_mission())
    orbit = _settle(brain)
    assert orbit is not None and brain.orbit is not None and brain.orbit.phase == "orbit"
    command = brain.refine_command(orbit, seq=1, t_ns=time.time_ns())
    state = brain.refine_state(orbit, seq=1, t_ns=command.t_ns)
    e, n, r = TARGET
    assert command.mode == "refine" == state.mode
    assert (command.center_east_m, command.center_north_m, command.radius_m) == (e, n, r)
    speed = ORBIT_SPEED_FRACTION * 2.0
    assert command.spin_rate_radps == pytest.approx(speed / r)
    assert state.spin_rate_radps == command.spin_rate_radps and state.t_avg_cps == 500.0
    assert sorted(s.uas_id for s in command.slots) == sorted(POSITIONS)
    angles = sorted(math.atan2(s.north_m - n, s.east_m - e) % (2 * math.pi) for s in command.slots)
    for s in command.slots:
        assert math.hypot(s.east_m - e, s.north_m - n) == pytest.approx(r)
    gaps = [b - a for a, b in zip(angles, [*angles[1:], angles[0] + 2 * math.pi], strict=True)]
    assert gaps == pytest.approx([2 * math.pi / 3] * 3, abs=0.2)


def test_the_first_command_takes_every_member_onto_the_circle_on_its_bearing() -> None:
    brain = _brain(POSITIONS)
    brain.apply_mission(_mission())
    orbit = brain.refine_tick()
    assert orbit is not None and orbit.spin_rate_radps == 0.0
    e, n, r = TARGET
    slots = {s.uas_id: (s.east_m, s.north_m) for s in orbit.slots}
    assert slots["uas0"] == pytest.approx((e + r, n))  # due east, as uas0 is
    assert slots["uas1"] == pytest.approx((e, n + r))
    assert slots["uas2"] == pytest.approx((e - r, n))


def test_the_agent_accepts_the_orbit_and_turns_its_slot() -> None:
    brain = _brain(POSITIONS)
    brain.apply_mission(_mission())
    orbit = _settle(brain)
    assert orbit is not None
    t_ns = time.time_ns()
    command = brain.refine_command(orbit, seq=t_ns // 1_000_000 - 5, t_ns=t_ns)
    planner = SetpointPlanner("uas0", FENCE, max_speed_mps=2.0, mission_id="m1")
    assert planner.offer(command, t_ns) is None
    later = planner.setpoint(t_ns + 500_000_000, (40.0, 38.0, 10.0))
    e, n, r = TARGET
    slot = next(s for s in command.slots if s.uas_id == "uas0")
    angle = math.atan2(slot.north_m - n, slot.east_m - e) + command.spin_rate_radps * 0.5
    assert (later.east_m, later.north_m) == pytest.approx(  # half a second on, on the circle
        (e + r * math.cos(angle), n + r * math.sin(angle))
    )
    speed = math.hypot(later.vel_east_mps, later.vel_north_mps)
    assert speed == pytest.approx(ORBIT_SPEED_FRACTION * 2.0)
    assert not later.hold and not later.clamped


def test_recalled_and_returning_drones_get_no_slot() -> None:
    brain = _brain(POSITIONS)
    brain.apply_mission(_mission(recalled=[Recall("uas1", "rtl")]))
    brain.returning.add("uas2")
    orbit = brain.refine_tick()
    assert orbit is not None and [s.uas_id for s in orbit.slots] == ["uas0"]


def test_a_new_target_starts_a_new_orbit_and_the_same_one_keeps_it() -> None:
    brain = _brain(POSITIONS)
    brain.apply_mission(_mission())
    first = brain.orbit
    brain.apply_mission(_mission(t_ns=time.time_ns() + 1))  # e.g. a recall's revision
    assert brain.orbit is first
    brain.apply_mission(_mission(refine_east_m=35.0, refine_north_m=28.0, refine_radius_m=4.0))
    assert brain.orbit is not first and brain.orbit is not None
    orbit = brain.refine_tick()
    assert orbit is not None and (orbit.east_m, orbit.north_m, orbit.radius_m) == (35, 28, 4)
    brain.apply_mission(_mission("contour"))
    assert brain.orbit is None


def test_a_survey_keeps_its_lanes_across_a_refinement() -> None:
    survey = dict(area_min_m=(0.0, 0.0), area_max_m=(60.0, 60.0), line_spacing_m=10.0)
    brain = _brain(POSITIONS)
    brain.apply_mission(_mission("survey", **survey))
    flight = brain.survey
    assert flight is not None
    brain.apply_mission(_mission(**survey))
    assert brain.survey is flight
    brain.apply_mission(_mission("survey", **survey))
    assert brain.survey is flight
    brain.apply_mission(msgspec.structs.replace(_mission(), mission_id="m2"))
    assert brain.survey is None
