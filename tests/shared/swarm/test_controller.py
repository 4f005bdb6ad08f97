"""SwarmController as the brain uses it: one pure step per tick."""

import math

import msgspec
import numpy as np
import pytest

from shared.radiation_field import Field, PointSource
from shared.swarm.config import ControllerConfig
from shared.swarm.controller import SwarmController
from shared.swarm.types import MemberReading


def _readings(field, slots_or_pos, rng, window_s=0.5, t=0.0):
    out = []
    for uid, (x, y) in slots_or_pos.items():
        lam = float(field.rate_cps(x, y, t)) * window_s
        out.append(MemberReading(uid, x, y, lam / window_s, float(rng.poisson(lam)), window_s))
    return out


def _fly(ctrl, field, pos, seconds, rng, drop=None):
    """Kinematic members that sit on their slots; returns the decisions."""
    decisions = []
    for k in range(int(seconds * 10)):
        t = 0.1 * (k + 1)
        if drop and t >= drop[0]:
            pos.pop(drop[1], None)
        d = ctrl.step(t, _readings(field, pos, rng))
        for s in d.slots:
            pos[s.uas_id] = (s.east_m, s.north_m)
        decisions.append(d)
    return decisions


def _start(n=3, c=(0.0, 0.0), r=2.0):
    return {
        f"u{k}": (
            c[0] + r * math.cos(2 * math.pi * k / n),
            c[1] + r * math.sin(2 * math.pi * k / n),
        )
        for k in range(n)
    }


FIELD = Field(sources=(PointSource((30.0, 0.0), 2e5),), background_cps=2.0)


def test_config_requires_contour_level_and_rejects_unknown_keys():
    with pytest.raises(msgspec.ValidationError, match="contour_cps"):
        msgspec.convert({"mode": "contour"}, ControllerConfig)
    with pytest.raises(msgspec.ValidationError, match="gain_typo"):
        msgspec.convert({"mode": "seek", "gain_typo": 1}, ControllerConfig)


def test_decision_has_everything_the_brain_publishes():
    ctrl = SwarmController(ControllerConfig(mode="contour", contour_cps=500.0))
    rng = np.random.default_rng(0)
    d = _fly(ctrl, FIELD, _start(), 1.0, rng)[-1]
    assert d.mode == "contour" and d.n_usable == 3 and len(d.slots) == 3
    assert d.t_avg_cps > 0 and math.isfinite(d.theta_h_rad) and math.isfinite(d.e_s)
    assert abs(math.degrees(d.theta_h_rad)) < 30  # the source is due east
    assert d.gradient_east_cps_per_m > 0
    assert d.estimator == "lsq" and d.radius_m == 2.0
    assert msgspec.msgpack.decode(msgspec.msgpack.encode(d), type=type(d)) == d


def test_contour_reached_and_followed_kinematic():
    ctrl = SwarmController(ControllerConfig(mode="contour", contour_cps=500.0))
    rng = np.random.default_rng(1)
    ds = _fly(ctrl, FIELD, _start(), 120.0, rng)
    c = np.array([(d.center_east_m, d.center_north_m) for d in ds])
    rate = FIELD.rate_cps(c[:, 0], c[:, 1])
    late = rate[300:]
    assert np.all(np.abs(np.log(late / 500.0)) < 0.15)  # within ~7 % in distance
    angles = np.unwrap(np.arctan2(c[300:, 1], c[300:, 0] - 30.0))
    assert abs(angles[-1] - angles[0]) > math.pi  # it goes round, not sits still


def test_seek_finds_the_source_and_reports_it():
    ctrl = SwarmController(ControllerConfig(mode="seek"))
    rng = np.random.default_rng(2)
    ds = _fly(ctrl, FIELD, _start(), 60.0, rng)
    d = ds[-1]
    assert d.phase == "found"
    assert math.dist((d.center_east_m, d.center_north_m), (30.0, 0.0)) < 0.5
    assert math.dist((d.source_east_m, d.source_north_m), (30.0, 0.0)) < 0.5
    assert all(abs(x.spin_rate_radps) <= 0.3 + 1e-9 for x in ds)
    climbing = [x for x in ds if x.phase == "climb"]
    assert climbing and all(abs(x.spin_rate_radps) <= 0.05 + 1e-9 for x in climbing)


@pytest.mark.parametrize("estimator", ["circle", "lsq", "kalman"])
def test_lost_member_respaced_and_mission_continues(estimator):
    cfg = ControllerConfig(mode="contour", contour_cps=500.0, estimator=estimator)
    ctrl = SwarmController(cfg)
    rng = np.random.default_rng(3)
    pos = _start(4)
    ds = _fly(ctrl, FIELD, pos, 80.0, rng, drop=(30.0, "u2"))
    last = ds[-1]
    assert len(last.slots) == 3 and {s.uas_id for s in last.slots} == {"u0", "u1", "u3"}
    c = (last.center_east_m, last.center_north_m)
    ang = sorted(math.atan2(s.north_m - c[1], s.east_m - c[0]) % (2 * math.pi) for s in last.slots)
    assert np.allclose(np.diff(ang), 2 * math.pi / 3)
    assert abs(math.log(float(FIELD.rate_cps(*c)) / 500.0)) < 0.2


def test_geofence_never_left_even_with_wild_readings():
    cfg = ControllerConfig(mode="seek", geofence_min_m=(-5.0, -5.0), geofence_max_m=(12.0, 8.0))
    ctrl = SwarmController(cfg)
    rng = np.random.default_rng(4)
    pos = _start()
    for k in range(2000):
        readings = [
            MemberReading(u, x, y, 0.0, float(rng.integers(0, 10_000)), 0.5)
            for u, (x, y) in pos.items()
        ]
        d = ctrl.step(0.1 * (k + 1), readings)
        for s in d.slots:
            assert -5.0 <= s.east_m <= 12.0 and -5.0 <= s.north_m <= 8.0
            pos[s.uas_id] = (s.east_m, s.north_m)


def test_no_usable_data_holds_and_bad_readings_are_counted():
    ctrl = SwarmController(ControllerConfig(mode="contour", contour_cps=100.0))
    rng = np.random.default_rng(5)
    pos = _start()
    _fly(ctrl, FIELD, pos, 5.0, rng)
    for k in range(60):
        readings = [
            MemberReading(u, x, y, 0.0, 0.0, 0.5, usable=False) for u, (x, y) in pos.items()
        ]
        d = ctrl.step(5.1 + 0.1 * k, readings)
    assert d.phase == "no_data" and d.n_usable == 0
    assert math.hypot(d.vel_east_mps, d.vel_north_mps) < 1e-9
    d = ctrl.step(
        20.0,
        [
            MemberReading("u0", math.nan, 0.0, 1.0, 1.0, 0.5),
            MemberReading("u1", 0.0, 0.0, 1.0, -3.0, 0.5),
        ],
    )
    assert ctrl.rejected_readings == 2


def test_mode_change_keeps_velocity_continuous():
    ctrl = SwarmController(ControllerConfig(mode="seek", max_accel_mps2=1.0))
    rng = np.random.default_rng(6)
    pos = _start()
    before = _fly(ctrl, FIELD, pos, 5.0, rng)[-1]
    ctrl.set_mission("contour", 300.0)
    after = ctrl.step(before.t_s + 0.1, _readings(FIELD, pos, rng))
    dv = math.hypot(
        after.vel_east_mps - before.vel_east_mps, after.vel_north_mps - before.vel_north_mps
    )
    assert dv <= 1.0 * 0.1 + 1e-9
    with pytest.raises(ValueError):
        ctrl.set_mission("contour", None)


def test_single_member_cannot_estimate_a_gradient_and_stays():
    ctrl = SwarmController(ControllerConfig(mode="contour", contour_cps=500.0))
    rng = np.random.default_rng(7)
    ds = _fly(ctrl, FIELD, {"solo": (0.0, 0.0)}, 3.0, rng)
    assert ds[-1].phase == "no_gradient"
    assert (ds[-1].center_east_m, ds[-1].center_north_m) == pytest.approx((0.0, 0.0))


def test_two_members_still_climb_towards_the_source():
    ctrl = SwarmController(ControllerConfig(mode="seek"))
    rng = np.random.default_rng(8)
    ds = _fly(ctrl, FIELD, _start(2), 20.0, rng)
    assert ds[-1].center_east_m > 10.0  # the source is 30 m due east


def test_time_regression_is_counted_not_integrated():
    ctrl = SwarmController(ControllerConfig(mode="seek"))
    rng = np.random.default_rng(9)
    pos = _start()
    d1 = _fly(ctrl, FIELD, pos, 2.0, rng)[-1]
    d2 = ctrl.step(1.0, _readings(FIELD, pos, rng))
    assert ctrl.time_regressions == 1
    assert (d2.center_east_m, d2.center_north_m) == pytest.approx(
        (d1.center_east_m, d1.center_north_m)
    )
    with pytest.raises(ValueError, match="at least one member"):
        SwarmController(ControllerConfig(mode="seek")).step(0.0, [])
