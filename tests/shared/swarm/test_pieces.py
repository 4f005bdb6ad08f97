"""PID, heading, spin, formation and geofence."""

import math

import numpy as np
import pytest

from shared.swarm.formation import Formation
from shared.swarm.geofence import Geofence
from shared.swarm.heading import control_angle, heading
from shared.swarm.pid import PID
from shared.swarm.spin import AdaptiveSpin, PathCurvature, circumradius_m


def test_pid_anti_windup_bounds_integral_and_recovers_at_once():
    pid = PID(kp=1.0, ki=0.5, kd=0.0, integral_limit=4.0, output_limit=10.0)
    for _ in range(1000):  # long saturation far from the set point
        out = pid.update(50.0, 0.1)
    assert out == 10.0
    assert pid.integral <= 4.0
    # conditional integration: saturated in the error's direction → integral frozen at ≤ limit
    out = pid.update(-1.0, 0.1)
    assert out < 1.5  # no windup: a sign change of the error is felt immediately


def test_pid_integration_band_keeps_integral_out_of_the_approach():
    pid = PID(kp=1.0, ki=1.0, kd=0.0, integral_limit=100.0, output_limit=1e6, integration_band=2.0)
    for _ in range(100):
        pid.update(30.0, 0.1)
    assert pid.integral == 0.0
    for _ in range(10):
        pid.update(1.0, 0.1)
    assert pid.integral == pytest.approx(1.0)
    with pytest.raises(ValueError):
        pid.update(math.nan, 0.1)


def test_heading_law():
    theta = math.radians(30)
    assert heading(theta, control_angle(1e9, 3.0)) == pytest.approx(theta, abs=1e-6)  # seek
    assert heading(theta, 0.0) == pytest.approx(
        theta - math.pi / 2
    )  # tangential, ccw round the max
    assert heading(theta, 0.0, -1) == pytest.approx(theta + math.pi / 2)
    downhill = heading(theta, control_angle(-1e9, 3.0))
    assert math.cos(downhill - theta) == pytest.approx(-1.0, abs=1e-6)


def test_spin_bounds_and_slew():
    spin = AdaptiveSpin(min_radps=0.05, max_radps=0.3, gain_m_radps=2.5, direction=-1)
    assert spin.target_radps(math.inf, seeking=False) == pytest.approx(-0.05)
    assert spin.target_radps(10.0, seeking=False) == pytest.approx(-0.25)
    assert spin.target_radps(1.0, seeking=False) == pytest.approx(-0.3)
    assert spin.target_radps(1000.0, seeking=False) == pytest.approx(-0.05)
    assert spin.target_radps(5.0, seeking=True) == pytest.approx(-0.05)
    rates = [spin.step(0.1, -0.3)[0] for _ in range(100)]
    assert all(-0.3 - 1e-12 <= r <= 0 for r in rates)
    assert np.all(np.abs(np.diff(rates)) <= 0.05 * 0.1 + 1e-12)
    fixed = AdaptiveSpin(fixed_radps=0.0)
    assert fixed.target_radps(3.0, seeking=False) == 0.0
    with pytest.raises(ValueError):
        AdaptiveSpin(min_radps=0.4, max_radps=0.3)


def test_path_curvature_of_a_circle():
    pc = PathCurvature(span_s=2.0)
    rho = math.inf
    for k in range(100):
        a = 0.1 * k * 0.1  # 1 m/s on a 10 m circle
        rho = pc.update(0.1 * k, 10 * math.cos(a), 10 * math.sin(a))
    assert rho == pytest.approx(10.0, rel=1e-3)
    assert circumradius_m((0, 0), (1, 0), (2, 0)) == math.inf


def _angles(slots, c):
    return sorted(math.atan2(s.north_m - c[1], s.east_m - c[0]) % (2 * math.pi) for s in slots)


def test_slots_even_and_respaced_when_lost_or_added():
    f = Formation()
    c = (10.0, 5.0)
    pos = {
        f"u{k}": (
            c[0] + 2 * math.cos(2 * math.pi * k / 4),
            c[1] + 2 * math.sin(2 * math.pi * k / 4),
        )
        for k in range(4)
    }
    assert f.update_members(list(pos), pos, c, 0.0)
    slots = f.slots(c, (1.0, 0.0), 2.0, 0.0, 0.2)
    gaps = np.diff(_angles(slots, c))
    assert np.allclose(gaps, math.pi / 2)
    for s in slots:  # members start on their slots
        assert math.dist((s.east_m, s.north_m), pos[s.uas_id]) < 1e-9
    assert not f.update_members(list(pos), pos, c, 0.0)
    del pos["u3"]
    assert f.update_members(list(pos), pos, c, 0.0)
    slots = f.slots(c, (0.0, 0.0), 2.0, 0.0, 0.0)
    ang = _angles(slots, c)
    assert np.allclose(np.diff(ang), 2 * math.pi / 3)
    moves = [math.dist((s.east_m, s.north_m), pos[s.uas_id]) for s in slots]
    assert max(moves) < 2.0 * 2 * math.sin(math.pi / 12) + 1e-9  # at most a 30° shift each
    pos["u9"] = (c[0], c[1] - 2.0)
    f.update_members(list(pos), pos, c, 0.0)
    slots = f.slots(c, (0.0, 0.0), 2.0, 0.0, 0.0)
    assert len(slots) == 4 and np.allclose(np.diff(_angles(slots, c)), math.pi / 2)
    # slot velocity = centre velocity + ω × r
    s = f.slots(c, (1.0, 0.0), 2.0, 0.0, 0.5)[0]
    r = (s.east_m - c[0], s.north_m - c[1])
    assert (s.vel_east_mps, s.vel_north_mps) == pytest.approx((1.0 - 0.5 * r[1], 0.5 * r[0]))


def test_geofence_clamp():
    fence = Geofence((0.0, 0.0), (50.0, 30.0))
    (x, y), (vx, vy), touched = fence.clamp((60.0, -5.0), (1.0, -1.0), radius_m=2.0, margin_m=0.5)
    assert (x, y) == (47.5, 2.5) and (vx, vy) == (0.0, 0.0) and touched
    (x, y), v, touched = fence.clamp((10.0, 10.0), (1.0, 1.0), 2.0)
    assert (x, y) == (10.0, 10.0) and v == (1.0, 1.0) and not touched
    with pytest.raises(ValueError):
        Geofence((1.0, 0.0), (0.0, 1.0))
    assert fence.contains(10.0, 10.0) and not fence.contains(60.0, 10.0)
