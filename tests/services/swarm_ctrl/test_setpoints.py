"""The agent's pure setpoint logic: slot advance, geofence, hold, gate, frames."""

from __future__ import annotations

import math

import pytest

from services.swarm_ctrl.setpoints import FrameMap, SetpointPlanner, advance_slot
from shared.geo import Datum
from shared.messages import Geofence, Slot, SwarmCommand
from tests.nav_helpers import DATUM

FENCE = Geofence(min_east_m=-100, min_north_m=-100, max_east_m=100, max_north_m=100, max_up_m=60)
T = 10**18


def cmd(seq: int = 1, t_ns: int = T, **kw) -> SwarmCommand:
    base = dict(
        brain_id="brain",
        mode="seek",
        center_east_m=10.0,
        center_north_m=20.0,
        altitude_m=15.0,
        vel_east_mps=1.0,
        vel_north_mps=0.0,
        heading_rad=0.0,
        radius_m=2.0,
        spin_phase_rad=0.0,
        spin_rate_radps=0.2,
        slots=[Slot(uas_id="uas1", index=0, east_m=12.0, north_m=20.0)],
    )
    base.update(kw)
    return SwarmCommand(t_ns=t_ns, seq=seq, **base)


def planner(**kw) -> SetpointPlanner:
    return SetpointPlanner("uas1", FENCE, max_speed_mps=5.0, **kw)


def test_slot_is_advanced_by_centre_velocity_and_spin() -> None:
    sp = advance_slot(cmd(), "uas1", T + 500_000_000)
    a = 0.2 * 0.5
    assert sp.east_m == pytest.approx(10.5 + 2 * math.cos(a))
    assert sp.north_m == pytest.approx(20.0 + 2 * math.sin(a))
    assert sp.up_m == 15.0
    # feed-forward = centre velocity + ω × r
    assert sp.vel_east_mps == pytest.approx(1.0 - 0.2 * 2 * math.sin(a))
    assert sp.vel_north_mps == pytest.approx(0.2 * 2 * math.cos(a))
    # the feed-forward is the derivative of the advanced position
    sp2 = advance_slot(cmd(), "uas1", T + 501_000_000)
    assert (sp2.east_m - sp.east_m) / 1e-3 == pytest.approx(sp.vel_east_mps, rel=1e-3)


def test_follow_then_hold_after_one_second_without_commands() -> None:
    p = planner()
    assert p.offer(cmd(), T) is None
    assert p.setpoint(T + 100_000_000, (0, 0, 0)).reason == "follow"
    held = p.setpoint(T + 1_100_000_000, (3.0, 4.0, 14.0))
    assert (
        held.hold
        and held.reason == "stale"
        and (held.east_m, held.north_m, held.up_m) == (3, 4, 14)
    )
    # the hold point is latched where the hold began, not chased
    again = p.setpoint(T + 1_200_000_000, (3.5, 4.5, 14.0))
    assert (again.east_m, again.north_m) == (3.0, 4.0) and again.vel_east_mps == 0.0
    assert p.offer(cmd(seq=2, t_ns=T + 1_300_000_000), T + 1_300_000_000) is None
    assert p.setpoint(T + 1_300_000_000, (3.5, 4.5, 14.0)).reason == "follow"


def test_no_command_at_all_holds_where_it_is() -> None:
    sp = planner().setpoint(T, (1.0, 2.0, 5.0))
    assert sp.hold and sp.reason == "no_command" and (sp.east_m, sp.north_m, sp.up_m) == (1, 2, 5)


def test_geofence_clamps_position_and_outward_velocity() -> None:
    p = planner()
    far = cmd(center_east_m=99.0, slots=[Slot(uas_id="uas1", index=0, east_m=101.0, north_m=20.0)])
    assert p.offer(far, T) is None
    sp = p.setpoint(T + 100_000_000, (0, 0, 0))
    assert sp.clamped and sp.east_m == 100.0 and sp.vel_east_mps == 0.0
    assert sp.vel_north_mps != 0.0  # tangential component kept
    low = planner(min_up_m=2.0)
    low.offer(cmd(altitude_m=0.5), T)
    assert low.setpoint(T, (0, 0, 0)).up_m == 2.0


@pytest.mark.parametrize(
    ("command", "now", "reason"),
    [
        (cmd(t_ns=T), T + 1_500_000_000, "stale"),
        (cmd(t_ns=T, valid_for_s=0.2), T + 300_000_000, "stale"),
        (cmd(t_ns=T + 10**9), T, "future"),
        (cmd(vel_east_mps=6.0), T, "impossible"),
        (cmd(spin_rate_radps=3.0), T, "impossible"),  # 2 m × 3 rad/s + 1 m/s > 5 m/s
        (cmd(altitude_m=80.0), T, "impossible"),
        (cmd(slots=[Slot(uas_id="uas2", index=0, east_m=0.0, north_m=0.0)]), T, "no_slot"),
        (cmd(mission_id="other"), T, "wrong_mission"),
    ],
)
def test_bad_commands_are_rejected_with_a_counted_reason(command, now, reason) -> None:
    p = planner(mission_id="m1")
    assert p.offer(command, now) == reason
    assert p.counters[f"rejected_{reason}"] == 1 and p.latest is None


def test_replays_are_rejected() -> None:
    p = planner()
    assert p.offer(cmd(seq=5), T) is None
    assert p.offer(cmd(seq=5), T) == "replay"
    assert p.offer(cmd(seq=4, t_ns=T + 1), T + 1) == "replay"
    # another brain with an older command is not a failover
    assert p.offer(cmd(seq=100, t_ns=T - 1, brain_id="brain2"), T) == "replay"
    assert p.offer(cmd(seq=1, t_ns=T + 10, brain_id="brain2"), T + 10) is None
    assert p.counters["rejected_replay"] == 3


def test_abort_returns_the_action() -> None:
    p = planner(on_abort="rtl")
    assert p.offer(cmd(mode="abort", slots=[]), T) is None
    sp = p.setpoint(T, (1.0, 1.0, 10.0))
    assert sp.abort == "rtl"


def test_frame_map_is_exact_between_datum_and_a_distant_origin() -> None:
    """An EKF origin 800 m from the datum: the tangent planes differ by 0.007°."""
    lat, lon, alt = DATUM.from_enu([600.0, 530.0, 3.0])
    fm = FrameMap(DATUM, Datum(float(lat), float(lon), float(alt)))
    n, e, d = fm.fleet_to_ned((600.0, 530.0, 3.0))
    assert (n, e, d) == (
        pytest.approx(0, abs=1e-6),
        pytest.approx(0, abs=1e-6),
        pytest.approx(0, abs=1e-6),
    )
    p = (650.0, 480.0, 20.0)
    assert fm.ned_to_fleet(fm.fleet_to_ned(p)) == pytest.approx(p, abs=1e-6)
    n, e, d = fm.fleet_to_ned(p)
    # naive translation would be off by ~distance × angle ≈ 800 m × 1.3e-4 rad
    assert abs(n - (480.0 - 530.0)) < 0.05 and abs(e - 50.0) < 0.05 and abs(-d - 17.0) < 0.05
    vn, ve, vd = fm.vel_fleet_to_ned((1.0, 0.0, 0.0))
    assert math.hypot(vn, ve, vd) == pytest.approx(1.0) and ve == pytest.approx(1.0, abs=1e-3)
    fm2 = FrameMap.from_offset(DATUM, (600.0, 530.0, 3.0))
    assert fm2.fleet_to_ned(p) == pytest.approx(fm.fleet_to_ned(p), abs=1e-6)


def test_before_the_first_command_hold_at_the_takeoff_altitude() -> None:
    p = planner()
    p.default_up_m = 12.0
    sp = p.setpoint(T, (1.0, 2.0, 0.2))  # just armed on the ground (PX4 takes off this way)
    assert (sp.east_m, sp.north_m, sp.up_m, sp.reason) == (1.0, 2.0, 12.0, "no_command")
    p.offer(cmd(), T)
    stale = p.setpoint(T + 2_000_000_000, (5.0, 5.0, 14.0))
    assert stale.up_m == 14.0  # once commanded, a stale hold is where it is


def test_new_flight_forgets_the_abort_but_keeps_replay_protection() -> None:
    p = planner()
    assert p.offer(cmd(seq=5, mode="abort", slots=[]), T) is None
    assert p.setpoint(T, (0.0, 0.0, 5.0)).abort == "land"
    p.new_flight()
    p.default_up_m = 8.0
    sp = p.setpoint(T, (1.0, 2.0, 0.5))
    assert sp.abort is None and sp.hold and (sp.east_m, sp.north_m, sp.up_m) == (1.0, 2.0, 8.0)
    assert p.offer(cmd(seq=5), T) == "replay"
    assert p.offer(cmd(seq=6), T) is None
