"""The refiner: which source to orbit next, how far out, and an orbit that keeps its members
evenly spaced and turning."""

from __future__ import annotations

import math

import pytest

from shared.swarm.refine import (
    OrbitFlight,
    RefineCandidate,
    RefineTarget,
    choose_target,
    orbit_radius_m,
)


def cand(e: float, n: float, major: float, open_: bool = False, s: float = 6e4) -> RefineCandidate:
    return RefineCandidate(e, n, s, major, open_)


def test_the_widest_ellipse_is_chosen() -> None:
    target = choose_target([cand(0, 0, 0.3), cand(10, 0, 0.9), cand(20, 0, 0.5)])
    assert target is not None and (target.east_m, target.north_m) == (10, 0)


def test_an_open_region_ranks_above_any_closed_one() -> None:
    target = choose_target([cand(0, 0, 5.0), cand(10, 0, 0.2, open_=True)])
    assert target is not None and target.east_m == 10


def test_visits_share_the_time_between_sources() -> None:
    cands = [cand(0, 0, 0.9), cand(10, 0, 0.6)]
    assert choose_target(cands, visited=[(0.5, 0.0)]).east_m == 10  # type: ignore[union-attr]
    assert choose_target(cands, visited=[(0.5, 0.0), (10, 0.4)]).east_m == 0  # type: ignore[union-attr]


def test_settled_estimates_need_no_flight() -> None:
    assert choose_target([cand(0, 0, 0.05), cand(9, 9, 0.08)]) is None
    assert choose_target([]) is None
    assert choose_target([cand(math.nan, 0, 3.0)]) is None


def test_orbit_radius_gives_the_orbit_rate_within_bounds() -> None:
    r = orbit_radius_m(6e4, orbit_cps=5000.0)
    assert 6e4 / r**2 == pytest.approx(5000.0)
    assert orbit_radius_m(10.0) == 2.0
    assert orbit_radius_m(1e12) == 15.0
    assert orbit_radius_m(math.nan) == 15.0
    with pytest.raises(ValueError):
        orbit_radius_m(1e4, orbit_cps=0.0)


def test_orbit_spaces_members_evenly_and_turns_at_the_speed() -> None:
    target = RefineTarget(5.0, -3.0, 4.0)
    flight = OrbitFlight(target, speed_mps=1.2)
    pos = {"a": (20.0, -3.0), "b": (5.0, 10.0), "c": (-10.0, -3.0)}
    first = flight.step(0.0, pos)
    later = flight.step(2.0, pos)
    for cmd in (first, later):
        angles = sorted(
            math.atan2(s.north_m - target.north_m, s.east_m - target.east_m) % (2 * math.pi)
            for s in cmd.slots
        )
        gaps = [b - a for a, b in zip(angles, [*angles[1:], angles[0] + 2 * math.pi], strict=True)]
        assert gaps == pytest.approx([2 * math.pi / 3] * 3)
        for s in cmd.slots:
            assert math.hypot(s.east_m - 5.0, s.north_m + 3.0) == pytest.approx(4.0)
            assert math.hypot(s.vel_east_mps, s.vel_north_mps) == pytest.approx(1.2)
    assert later.spin_phase_rad - first.spin_phase_rad == pytest.approx(2.0 * 1.2 / 4.0)
    # the first member (by bearing) starts on its own bearing: due east of the target
    a_slot = next(s for s in first.slots if s.uas_id == "a")
    assert (a_slot.east_m, a_slot.north_m) == pytest.approx((9.0, -3.0))


def test_a_lost_member_respaces_after_the_first_remaining_one() -> None:
    flight = OrbitFlight(RefineTarget(0.0, 0.0, 3.0), speed_mps=1.0)
    pos = {"a": (3.0, 0.0), "b": (-1.5, 2.6), "c": (-1.5, -2.6)}
    flight.step(0.0, pos)
    before = flight.step(1.0, pos).slots  # in orbit order: c (bearing -120°), a, b
    assert [s.uas_id for s in before] == ["c", "a", "b"]
    del pos["c"]
    after = flight.step(1.0, pos).slots
    assert [s.uas_id for s in after] == ["a", "b"]
    assert (after[0].east_m, after[0].north_m) == pytest.approx(
        (before[1].east_m, before[1].north_m)
    )
    gap = math.atan2(after[1].north_m, after[1].east_m) - math.atan2(
        after[0].north_m, after[0].east_m
    )
    assert gap % (2 * math.pi) == pytest.approx(math.pi)
    pos["d"] = (0.0, 9.0)  # a joiner goes after the others
    joined = flight.step(1.0, pos).slots
    assert [s.uas_id for s in joined] == ["a", "b", "d"]
    assert (joined[0].east_m, joined[0].north_m) == pytest.approx(
        (after[0].east_m, after[0].north_m)
    )


def test_bad_orbits_are_refused() -> None:
    with pytest.raises(ValueError):
        OrbitFlight(RefineTarget(0, 0, 3.0), speed_mps=0.0)
    with pytest.raises(ValueError):
        OrbitFlight(RefineTarget(0, 0, 0.0), speed_mps=1.0)
