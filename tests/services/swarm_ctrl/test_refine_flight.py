"""The brain's refinement flight: onto the circle radially, spread along it in order, then the
orbit; no member's path crosses the circle's inner disc (it would fly over the source)."""

from __future__ import annotations

import math

import pytest

from services.swarm_ctrl.refine_flight import ON_ORBIT_M, RefineFlight
from shared.swarm.refine import RefineTarget

TARGET = RefineTarget(26.0, 38.0, 3.5)


def _segment_distance(p: tuple[float, float], a: tuple[float, float], b: tuple[float, float]):
    """Distance from p to the segment a-b (a vehicle flying straight from a to b)."""
    ax, ay = b[0] - a[0], b[1] - a[1]
    length2 = ax * ax + ay * ay
    u = (
        0.0
        if length2 == 0
        else max(0.0, min(1.0, ((p[0] - a[0]) * ax + (p[1] - a[1]) * ay) / length2))
    )
    return math.hypot(a[0] + u * ax - p[0], a[1] + u * ay - p[1])


def _fly(flight: RefineFlight, positions: dict, t_s: float, dt_s: float, steps: int):
    """Perfect vehicles that fly straight to their slot each step; the closest any path came
    to the target, and the phases seen."""
    closest, phases, cmd = math.inf, [], None
    for _ in range(steps):
        cmd = flight.step(t_s, positions)
        phases.append(flight.phase)
        for s in cmd.slots:
            a = positions[s.uas_id]
            closest = min(closest, _segment_distance((TARGET.east_m, TARGET.north_m), a,
                                                     (s.east_m, s.north_m)))  # fmt: skip
            positions[s.uas_id] = (s.east_m, s.north_m)
        t_s += dt_s
    return cmd, closest, phases, t_s


def _angles(cmd) -> list[float]:
    return sorted(
        math.atan2(s.north_m - TARGET.north_m, s.east_m - TARGET.east_m) % (2 * math.pi)
        for s in cmd.slots
    )


def test_members_on_the_far_side_never_fly_over_the_target() -> None:
    # a formation 2 m across, 10 m south-west of the target: OrbitFlight alone would send two
    # of them across the circle
    positions = {"u0": (18.0, 31.0), "u1": (20.0, 31.0), "u2": (19.0, 32.7)}
    flight = RefineFlight(TARGET, speed_mps=1.2)
    first = flight.step(0.0, positions)
    assert flight.phase == "approach" and first.spin_rate_radps == 0.0
    for s in first.slots:  # each on its own bearing, on the circle
        e, n = positions[s.uas_id]
        assert math.hypot(s.east_m - TARGET.east_m, s.north_m - TARGET.north_m) == pytest.approx(
            3.5
        )
        assert math.atan2(s.north_m - 38.0, s.east_m - 26.0) == pytest.approx(
            math.atan2(n - 38.0, e - 26.0)
        )
    cmd, closest, phases, _ = _fly(flight, positions, 0.1, 0.1, 200)
    assert closest >= 3.5 * math.cos(0.1)  # only along the circle (chords of ≤ 0.2 rad)
    assert phases[-1] == "orbit" and "spread" in phases
    gaps = [b - a for a, b in zip(_angles(cmd), [*_angles(cmd)[1:], _angles(cmd)[0] + 2 * math.pi],
                                  strict=True)]  # fmt: skip
    assert gaps == pytest.approx([2 * math.pi / 3] * 3, abs=0.25)
    assert cmd.spin_rate_radps == pytest.approx(1.2 / 3.5)


def test_the_spread_keeps_the_members_order_and_moves_at_the_orbit_speed() -> None:
    positions = {"u0": (29.5, 38.0), "u1": (29.4, 38.8), "u2": (29.2, 39.5)}  # on the circle
    flight = RefineFlight(TARGET, speed_mps=1.2)
    flight.step(0.0, positions)
    assert flight.phase == "spread"
    before = {u: math.atan2(n - 38.0, e - 26.0) for u, (e, n) in positions.items()}
    cmd = flight.step(1.0, positions)  # the members have not moved: carrots lead by 0.34 rad
    after = {s.uas_id: math.atan2(s.north_m - 38.0, s.east_m - 26.0) for s in cmd.slots}
    moved = {u: math.remainder(after[u] - before[u], 2 * math.pi) for u in positions}
    assert moved["u0"] == 0.0  # the first keeps its bearing
    assert moved["u1"] == pytest.approx(1.2 / 3.5) and moved["u2"] == pytest.approx(1.2 / 3.5)
    flight.step(2.0, positions)  # lead 0.34 < 0.5 rad: one more step, to 0.69
    cmd = flight.step(3.0, positions)  # still not moving: the carrots wait
    held = {s.uas_id: math.atan2(s.north_m - 38.0, s.east_m - 26.0) for s in cmd.slots}
    assert held["u1"] == pytest.approx(after["u1"] + 1.2 / 3.5)
    cmd, _, phases, _ = _fly(flight, positions, 2.1, 0.1, 150)
    order = sorted(
        positions,
        key=lambda u: math.atan2(positions[u][1] - 38.0, positions[u][0] - 26.0) % (2 * math.pi),
    )
    assert phases[-1] == "orbit"
    assert order in (["u0", "u1", "u2"], ["u1", "u2", "u0"], ["u2", "u0", "u1"])  # cyclic order


def test_a_held_back_member_does_not_stop_the_orbit_for_ever() -> None:
    flight = RefineFlight(TARGET, speed_mps=1.2, phase_max_s=5.0)
    stuck = {"u0": (0.0, 0.0), "u1": (29.5, 38.0)}
    flight.step(0.0, stuck)
    flight.step(4.9, stuck)
    assert flight.phase == "approach"
    flight.step(5.0, stuck)
    assert flight.phase == "spread"
    flight.step(10.0, stuck)
    assert flight.phase == "orbit"


def test_arrival_needs_every_member_near_the_circle() -> None:
    flight = RefineFlight(TARGET, speed_mps=1.2)
    near = {"u0": (26.0 + 3.5 + ON_ORBIT_M * 0.9, 38.0), "u1": (26.0, 38.0 + 3.5 + 2 * ON_ORBIT_M)}
    flight.step(0.0, near)
    assert flight.phase == "approach"
    near["u1"] = (26.0, 38.0 + 3.5)
    flight.step(0.1, near)
    assert flight.phase == "spread"
