"""Preflight go / no-go checks (pure: `services/swarm_ctrl/preflight.py`) and the console's view."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from services.ground_station.console.preflight import blockers, verdict_of
from services.swarm_ctrl.preflight import (
    AutopilotSeen,
    HealthSeen,
    NavSeen,
    PreflightInputs,
    SensorSeen,
    evaluate,
    overall,
)
from shared.messages import Geofence, Preflight, PreflightCheck

S = 1_000_000_000
NOW = 1_000 * S
SERVICES = ("sensor-czt", "sensor-clyc", "fusion")


def ready(**changes: object) -> PreflightInputs:
    """A drone on the ground, ready to fly: every check go."""
    base = PreflightInputs(
        now_ns=NOW,
        expected_services=SERVICES,
        services_up=frozenset(SERVICES),
        health={s: HealthSeen("ok", "", NOW - S // 2) for s in SERVICES},
        expected_sensor_kinds=("czt", "clyc"),
        sensors={
            "czt-GR1A-0001": SensorSeen("czt-GR1A-0001", True, 50, 4.99, 5.0),
            "clyc-EMO-0001": SensorSeen("clyc-EMO-0001", True, 120, 4.9, 5.0),
        },
        nav=NavSeen("rtk_fixed", 0.01, NOW - S // 20, 5.0, 5.0),
        clock_offset_ns=2_000_000,
        clock_offset_unc_ns=500_000,
        autopilot=AutopilotSeen(NOW - S // 2, "STABILIZE", False, 0.98, 16.7),
        home_enu_m=(5.0, 5.0),
        geofence=Geofence(-100.0, -100.0, 100.0, 100.0),
        battery_reserve_fraction=0.2,
        cert_days_left=300.0,
        free_disk_bytes=20_000_000_000,
        ground_rtt_s=0.004,
        ground_rtt_age_s=1.0,
    )
    return dataclasses.replace(base, **changes)


def check(inputs: PreflightInputs, name: str) -> PreflightCheck:
    return next(c for c in evaluate(inputs) if c.name == name)


def test_a_ready_drone_is_go_on_every_check() -> None:
    checks = evaluate(ready())
    assert [c.name for c in checks] == [
        "services", "sensor:czt", "sensor:clyc", "nav", "clock", "autopilot", "battery",
        "home", "certificate", "disk", "ground",
    ]  # fmt: skip
    assert {c.verdict for c in checks} == {"go"}, [c for c in checks if c.verdict != "go"]
    assert overall(checks) == "go"
    assert check(ready(), "sensor:czt").reason == "czt-GR1A-0001 10 cps"


@pytest.mark.parametrize(
    ("fix", "h_acc_m", "verdict", "reason"),
    [
        ("rtk_float", 0.3, "warn", "RTK float"),
        ("3d", 1.5, "no-go", "no RTK"),
        ("none", 100.0, "no-go", "no RTK"),
        ("rtk_fixed", 0.1, "warn", "horizontal accuracy 0.1 m"),
    ],
)
def test_nav_needs_rtk(fix: str, h_acc_m: float, verdict: str, reason: str) -> None:
    got = check(ready(nav=NavSeen(fix, h_acc_m, NOW, 0.0, 0.0)), "nav")
    assert got.verdict == verdict and reason in got.reason


def test_no_fix_or_a_stale_one_is_no_go() -> None:
    assert check(ready(nav=None), "nav").verdict == "no-go"
    stale = check(ready(nav=NavSeen("rtk_fixed", 0.01, NOW - 3 * S, 0.0, 0.0)), "nav")
    assert stale.verdict == "no-go" and "no fix for 3.0 s" in stale.reason


def test_an_unplugged_sensor_is_no_go() -> None:
    inputs = ready(sensors={"clyc-EMO-0001": ready().sensors["clyc-EMO-0001"]})
    got = check(inputs, "sensor:czt")
    assert (got.verdict, got.reason) == ("no-go", "no czt sensor plugged")
    assert overall(evaluate(inputs)) == "no-go"


@pytest.mark.parametrize(
    ("seen", "verdict", "reason"),
    [
        (SensorSeen("czt-A", False, 50, 5.0, 5.0), "no-go", "no energy calibration"),
        (SensorSeen("czt-A", None, 50, 5.0, 5.0), "warn", "calibration not known yet"),
        (SensorSeen("czt-A", True, 0, 5.0, 5.0), "no-go", "not counting (0 counts in 5.0 s)"),
        (SensorSeen("czt-A", True, 0, 0.0, 0.0), "no-go", "no count batches"),
        (SensorSeen("czt-A", True, 20_000, 3.0, 5.0), "warn", "saturating"),
    ],
)
def test_sensor_calibrated_and_counting(seen: SensorSeen, verdict: str, reason: str) -> None:
    got = check(ready(sensors={"czt-A": seen}, expected_sensor_kinds=("czt",)), "sensor:czt")
    assert got.verdict == verdict and reason in got.reason


def test_services_running_and_healthy() -> None:
    missing = check(ready(services_up=frozenset({"fusion", "sensor-czt"})), "services")
    assert missing.verdict == "no-go" and "sensor-clyc is not running" in missing.reason
    health = dict(ready().health)
    health["fusion"] = HealthSeen("degraded", "no fixes", NOW)
    assert check(ready(health=health), "services").verdict == "warn"
    health["fusion"] = HealthSeen("failed", "store", NOW)
    assert check(ready(health=health), "services").verdict == "no-go"
    health["fusion"] = HealthSeen("ok", "", NOW - 10 * S)
    stale = check(ready(health=health), "services")
    assert stale.verdict == "no-go" and "no health for 10 s" in stale.reason


def test_clock_offset_to_gnss_time() -> None:
    assert check(ready(clock_offset_unc_ns=0), "clock").verdict == "no-go"
    assert check(ready(clock_offset_unc_ns=20_000_000), "clock").verdict == "warn"
    assert check(ready(clock_offset_unc_ns=80_000_000), "clock").verdict == "no-go"
    far = check(ready(clock_offset_ns=5 * S), "clock")
    assert far.verdict == "warn" and "not disciplined" in far.reason


def test_autopilot_heartbeat_and_arming() -> None:
    assert check(ready(autopilot=AutopilotSeen(None)), "autopilot").verdict == "no-go"
    old = AutopilotSeen(NOW - 5 * S, "STABILIZE", False, 0.9, 16.0)
    assert check(ready(autopilot=old), "autopilot").verdict == "no-go"
    armed = AutopilotSeen(NOW, "GUIDED", True, 0.9, 16.0)
    assert check(ready(autopilot=armed), "autopilot").verdict == "warn"
    flying = dataclasses.replace(armed, flying=True)
    assert check(ready(autopilot=flying), "autopilot").verdict == "go"


@pytest.mark.parametrize(
    ("fraction", "verdict"), [(0.9, "go"), (0.35, "warn"), (0.15, "no-go"), (-1.0, "warn")]
)
def test_battery_against_the_reserve(fraction: float, verdict: str) -> None:
    ap = AutopilotSeen(NOW, "STABILIZE", False, fraction, 15.0)
    assert check(ready(autopilot=ap), "battery").verdict == verdict


def test_home_inside_the_geofence() -> None:
    outside = check(ready(home_enu_m=(150.0, 0.0)), "home")
    assert outside.verdict == "no-go" and "outside the geofence by 50.0 m" in outside.reason
    assert check(ready(home_enu_m=(99.0, 0.0)), "home").verdict == "warn"
    assert check(ready(home_enu_m=None), "home").verdict == "no-go"
    assert check(ready(geofence=None), "home").verdict == "no-go"


def test_certificate_disk_and_ground() -> None:
    assert check(ready(cert_days_left=None), "certificate").verdict == "warn"
    assert check(ready(cert_days_left=10.0), "certificate").verdict == "warn"
    assert check(ready(cert_days_left=-2.0), "certificate").reason == "expired"
    assert check(ready(free_disk_bytes=100_000_000), "disk").verdict == "warn"
    assert check(ready(free_disk_bytes=1_000_000), "disk").verdict == "no-go"
    assert check(ready(free_disk_bytes=None), "disk").verdict == "no-go"
    assert check(ready(ground_rtt_s=0.5), "ground").verdict == "warn"
    assert check(ready(ground_rtt_s=None, ground_rtt_age_s=None), "ground").verdict == "no-go"
    assert check(ready(ground_rtt_age_s=30.0), "ground").verdict == "no-go"


def test_overall_is_the_worst_and_nothing_is_no_go() -> None:
    go, warn = PreflightCheck("a", "go"), PreflightCheck("b", "warn", "x")
    assert overall([go, warn]) == "warn"
    assert overall([go, warn, PreflightCheck("c", "no-go", "y")]) == "no-go"
    assert overall([]) == "no-go"


def test_console_verdict_from_an_answer() -> None:
    checks = evaluate(ready(nav=NavSeen("3d", 0.4, NOW, 0.0, 0.0)))
    answer = Preflight(t_ns=NOW, seq=1, uas_id="uas1", verdict=overall(checks), checks=checks)
    verdict = verdict_of("uas1", (answer, NOW), NOW + S, 6 * S)
    assert verdict.verdict == "no-go"
    assert verdict.reasons == ("nav: no RTK (3d, ±0.4 m); horizontal accuracy 0.4 m",)
    assert len(verdict.as_dict()["checks"]) == len(checks)
    assert blockers({"uas1": verdict}) == [verdict]
    assert verdict_of("uas1", (answer, NOW), NOW + 7 * S, 6 * S).verdict == "unknown"
    assert verdict_of("uas1", None, NOW, 6 * S).verdict == "unknown"


def test_certificate_days_from_the_drones_pki(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import datetime as dt

    from services.swarm_ctrl.preflight_probe import cert_days_left
    from shared.mesh.secure import ENV_IDENTITY, ENV_PKI
    from shared.pki import init_ca, issue

    issued = dt.datetime(2026, 1, 1, tzinfo=dt.UTC)
    init_ca(tmp_path, "alpha", now=issued)
    issue(tmp_path, "drone", "uas1", now=issued, valid_days=20)
    monkeypatch.delenv(ENV_IDENTITY, raising=False)
    monkeypatch.delenv(ENV_PKI, raising=False)
    assert cert_days_left("uas1", issued) == (None, "plain mesh: no certificate")
    monkeypatch.setenv(ENV_PKI, str(tmp_path))
    days, note = cert_days_left("uas1", issued + dt.timedelta(days=5))
    assert note == "" and days == pytest.approx(15.0, abs=0.01)
    missing, why = cert_days_left("uas9", issued)
    assert missing is None and "cannot read" in why


def test_free_disk_at_the_nearest_directory_that_can_be_examined(tmp_path: Path) -> None:
    from services.swarm_ctrl.preflight_probe import free_disk

    where, free, note = free_disk(tmp_path / "not" / "yet" / "fused.sqlite")
    assert where == tmp_path and free is not None and free > 0 and note == ""
