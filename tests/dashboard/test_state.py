"""DashboardState: what the operator sees, from messages and tokens, with time as an argument."""

from __future__ import annotations

import math

import msgspec
import pytest

from services.ground_station.dashboard.estimate import estimate_contour
from services.ground_station.dashboard.state import (
    HEAT_CELL_M,
    LINK_LOST_AFTER_S,
    SENSOR_STALE_AFTER_S,
    SPECTRUM_BINS_MAX,
    TRAIL_POINTS,
    DashboardState,
    rebin_spectrum,
)
from shared import keys
from tests.dashboard import fixtures as fx
from tests.dashboard.fixtures import FLEET, T0_NS, S

CZT, CLYC = "czt-GR1A-0001", "clyc-EMO-0001"


def fed() -> DashboardState:
    state = DashboardState(FLEET)
    state.on_message(keys.mission(FLEET), fx.mission(), T0_NS)
    for uas in ("uas0", "uas1"):
        state.on_liveliness(keys.uas_alive(FLEET, uas), True, T0_NS)
        state.on_liveliness(keys.sensor_token(FLEET, uas, CZT), True, T0_NS)
        state.on_liveliness(keys.sensor_token(FLEET, uas, CLYC), True, T0_NS)
        state.on_message(*fx.fix(uas, 1.0, 2.0), T0_NS)
        state.on_message(*fx.counts(uas, CZT, 300.0), T0_NS)
        state.on_message(*fx.counts(uas, CLYC, 900.0, neutron_cps=0.5), T0_NS)
    return state


def uas(snapshot: dict, uas_id: str) -> dict:
    return next(u for u in snapshot["uas"] if u["id"] == uas_id)


def kinds(entry: dict) -> list[str]:
    return [a["kind"] for a in entry["alarms"]]


def test_snapshot_has_the_api_contract_and_encodes_as_json() -> None:
    snap = fed().snapshot(T0_NS + S // 10)
    msgspec.json.encode(snap)  # JSON-ready: no Structs, sets or tuples-as-keys left
    assert [u["id"] for u in snap["uas"]] == ["uas0", "uas1"]
    u0 = uas(snap, "uas0")
    assert {"id", "position", "link", "fix", "battery", "sensors", "rates"} <= set(u0)
    assert u0["link"] == "up" and u0["fix"] == "rtk_fixed" and u0["alarms"] == []
    assert u0["position"]["east_m"] == 1.0 and u0["position"]["north_m"] == 2.0
    assert u0["battery"]["fraction"] == 0.9
    assert [s["id"] for s in u0["sensors"]] == [CLYC, CZT]
    assert u0["rates"] == {"czt": 300.0, "clyc": 900.0}
    assert u0["sensors"][0]["rates_cps"]["neutron"] == 0.5
    assert snap["mission"]["geofence"]["max_east_m"] == 100.0
    assert snap["dose_calibration"] is False
    assert snap["security"]["secure"] is False and "INSECURE" in snap["security"]["note"]


def test_a_secure_station_shows_no_insecure_banner() -> None:
    snap = DashboardState("f1", secure=True).snapshot(T0_NS)
    assert snap["security"] == {"secure": True, "note": ""}


def test_link_is_lost_after_silence_and_back_on_a_message() -> None:
    state = fed()
    late = T0_NS + int(LINK_LOST_AFTER_S * S) + 1
    u0 = uas(state.snapshot(late), "uas0")
    assert u0["link"] == "lost" and "link_lost" in kinds(u0)
    assert u0["last_message_age_s"] == pytest.approx(LINK_LOST_AFTER_S, abs=1e-3)
    state.on_message(*fx.fix("uas0", 1.0, 2.0, seq=1), late)
    assert uas(state.snapshot(late), "uas0")["link"] == "up"


def test_a_drone_known_only_from_liveliness_has_no_link() -> None:
    state = DashboardState(FLEET)
    state.on_liveliness(keys.uas_alive(FLEET, "uas7"), True, T0_NS)
    u7 = uas(state.snapshot(T0_NS), "uas7")
    assert u7["link"] == "lost" and u7["position"] is None and u7["agent"] is True
    assert u7["alarms"][0]["text"] == "link lost: no message yet"


def test_unplugged_sensor_is_an_alarm_and_its_rate_leaves_the_rates() -> None:
    state = fed()
    state.on_liveliness(keys.sensor_token(FLEET, "uas1", CZT), False, T0_NS + S // 2)
    u1 = uas(state.snapshot(T0_NS + S // 2), "uas1")
    assert kinds(u1) == ["sensor_unplugged"]
    assert u1["alarms"][0]["text"] == f"{CZT} unplugged"
    assert [s["id"] for s in u1["sensors"]] == [CLYC]  # as the mesh's liveliness says
    assert [(s["id"], s["plugged"]) for s in u1["unplugged_sensors"]] == [(CZT, False)]
    assert u1["rates"] == {"clyc": 900.0}
    state.on_liveliness(keys.sensor_token(FLEET, "uas1", CZT), True, T0_NS + S)
    assert kinds(uas(state.snapshot(T0_NS + S), "uas1")) == []


def test_plugged_sensor_without_counts_goes_stale() -> None:
    state = fed()
    t = T0_NS + int(SENSOR_STALE_AFTER_S * S)
    for u in ("uas0", "uas1"):  # links stay up, one sensor keeps counting
        state.on_message(*fx.fix(u, 1.0, 2.0, seq=1), t)
        state.on_message(*fx.counts(u, CLYC, 900.0), t)
    u0 = uas(state.snapshot(t), "uas0")
    assert kinds(u0) == ["sensor_stale"]
    assert CZT in u0["alarms"][0]["text"]


@pytest.mark.parametrize(
    ("quality", "battery", "expected"),
    [
        ("rtk_fixed", 0.9, []),
        ("rtk_float", 0.9, []),
        ("3d", 0.9, ["rtk_lost"]),
        ("none", 0.1, ["rtk_lost", "low_battery"]),
        ("rtk_fixed", -1.0, []),  # unknown battery is not an alarm
    ],
)
def test_rtk_and_battery_alarms(quality: str, battery: float, expected: list[str]) -> None:
    state = DashboardState(FLEET)
    state.on_message(*fx.fix("uas0", 0.0, 0.0, quality=quality, battery=battery), T0_NS)
    u0 = uas(state.snapshot(T0_NS), "uas0")
    assert kinds(u0) == expected
    assert u0["battery"] is (None if battery < 0 else u0["battery"])


def test_unhealthy_service_is_an_alarm_until_it_recovers() -> None:
    from shared.messages import Health

    state = fed()

    def health(status: str) -> Health:
        return Health(t_ns=T0_NS, seq=0, service="fusion", uas_id="uas0", status=status,
                      detail="no fixes", uptime_s=1.0, loop_lag_ms=0.0)  # fmt: skip

    state.on_message(keys.health(FLEET, "uas0"), health("degraded"), T0_NS)
    assert kinds(uas(state.snapshot(T0_NS), "uas0")) == ["service_unhealthy"]
    state.on_message(keys.health(FLEET, "uas0"), health("ok"), T0_NS)
    assert kinds(uas(state.snapshot(T0_NS), "uas0")) == []


def test_heat_map_pools_the_followed_rate_per_cell() -> None:
    state = fed()
    state.on_message(*fx.fused("uas0", CZT, 3.2, 4.7, n_counts=30, seq=0), T0_NS)
    state.on_message(*fx.fused("uas1", CZT, 3.9, 4.1, n_counts=10, seq=0, live_s=0.3), T0_NS)
    state.on_message(*fx.fused("uas0", CLYC, 3.2, 4.7, n_counts=999, seq=1), T0_NS)  # not followed
    cells = state.snapshot(T0_NS)["heat_map"]["cells"]
    c = HEAT_CELL_M
    assert cells == [[3.5 * c, 4.5 * c, pytest.approx(40 / 0.4), None]]  # no dose rate
    assert len(state.followed) == 2


def test_heat_map_pools_the_dose_rate_by_live_time() -> None:
    state = fed()
    assert state.snapshot(T0_NS)["dose_calibration"] is False
    state.on_message(*fx.fused("uas0", CZT, 3.2, 4.7, n_counts=30, seq=0, dose_usv_h=2.0), T0_NS)
    state.on_message(
        *fx.fused("uas1", CZT, 3.9, 4.1, n_counts=10, seq=0, live_s=0.3, dose_usv_h=6.0), T0_NS
    )
    snap = state.snapshot(T0_NS)
    ((_, _, rate, dose),) = snap["heat_map"]["cells"]
    assert rate == pytest.approx(100.0)
    assert dose == pytest.approx((2.0 * 0.1 + 6.0 * 0.3) / 0.4)
    assert snap["dose_calibration"] is True


def test_other_fleets_and_foreign_keys_are_ignored() -> None:
    state = DashboardState(FLEET)
    _, message = fx.fix("uas0", 0.0, 0.0)
    state.on_message(keys.nav_fix("other", "uas0"), message, T0_NS)
    state.on_message("not/a/radswarm/key", message, T0_NS)
    state.on_liveliness(keys.uas_alive("other", "uas0"), True, T0_NS)
    assert state.snapshot(T0_NS)["uas"] == [] and state.ignored == 3 and state.revision == 0


def test_trail_is_spaced_and_bounded() -> None:
    state = DashboardState(FLEET)
    for k in range(4 * TRAIL_POINTS):
        state.on_message(*fx.fix("uas0", float(k), 0.0, seq=k), T0_NS + k * S // 8)
    trail = uas(state.snapshot(T0_NS), "uas0")["trail_m"]
    assert len(trail) == TRAIL_POINTS
    assert trail[-1][0] - trail[-2][0] == 2.0  # 8 fixes/s, one point per 0.25 s


def test_spectrum_rebinned_keeps_counts_and_energies() -> None:
    _, message = fx.spectrum("uas0", CZT, n_channels=4096)
    view = rebin_spectrum(message)
    assert len(view["counts"]) == SPECTRUM_BINS_MAX
    assert sum(view["counts"]) == sum(message.counts)
    assert view["bin_channels"] == 4096 // SPECTRUM_BINS_MAX and view["channels"] == 4096
    assert view["counts"][1] == sum(message.counts[8:16])
    assert view["energy_cal_keV"] == [0.0, 0.75]
    _, small = fx.spectrum("uas0", CZT, n_channels=100)
    assert rebin_spectrum(small)["counts"] == list(small.counts)


def test_peaks_nuclides_and_psd_reach_the_snapshot() -> None:
    state = fed()
    state.on_message(*fx.spectrum("uas0", CZT), T0_NS)
    state.on_message(*fx.peaks("uas0", CZT), T0_NS)
    state.on_message(*fx.psd("uas0", CLYC), T0_NS)
    sensors = {s["id"]: s for s in uas(state.snapshot(T0_NS), "uas0")["sensors"]}
    assert sensors[CZT]["nuclides"][0]["name"] == "Cs-137"
    assert sensors[CZT]["peaks"][0]["energy_keV"] == 661.7
    assert sensors[CLYC]["psd"]["fom"] == 1.4
    assert sensors[CZT]["dose_calibration"] is None


def test_swarm_centre_heading_and_revision() -> None:
    state = fed()
    before = state.revision
    for key, message in fx.swarm():
        state.on_message(key, message, T0_NS)
    swarm = state.snapshot(T0_NS)["swarm"]
    assert swarm["command"]["center_m"] == [5.0, 6.0]
    assert swarm["state"]["heading_rad"] == 0.3 and swarm["state"]["members"] == ["uas0", "uas1"]
    assert state.revision == before + 2


def test_live_contour_estimate_finds_the_true_circle() -> None:
    """Noise-free windows of a 1/R² field on a grid: the 500 cps contour is the true circle."""
    source, strength, level = (20.0, 10.0), 2.0e5, 500.0
    radius = math.sqrt(strength / level)  # ≈ 20 m
    measurements = []
    seq = 0
    for i in range(-25, 66, 2):
        for j in range(-35, 56, 2):
            r2 = (i - source[0]) ** 2 + (j - source[1]) ** 2
            counts = round(strength / max(r2, 1.0) * 10.0)  # 10 s live time
            _, m = fx.fused("uas0", CZT, float(i), float(j), counts, seq, live_s=10.0)
            measurements.append(m)
            seq += 1
    lines = estimate_contour(measurements, "gross", level)
    assert lines
    points = [p for line in lines for p in line]
    distances = [math.hypot(e - source[0], n - source[1]) for e, n in points]
    assert max(abs(d - radius) for d in distances) < 0.05 * radius
    assert estimate_contour(measurements[:5], "gross", level) == []  # too few windows
    assert estimate_contour(measurements, "gross", 0.0) == []  # seek mission: no level


def test_rates_are_live_time_weighted_over_the_last_batches() -> None:
    """A window without live time (no dead-time counters) does not pull the rate to zero."""
    state = DashboardState(FLEET)
    state.on_liveliness(keys.sensor_token(FLEET, "uas0", CLYC), True, T0_NS)
    key, good = fx.counts("uas0", CLYC, 2000.0, neutron_cps=1.0)
    state.on_message(key, good, T0_NS)
    empty = msgspec.structs.replace(good, live_time_s=0.0, gross_rate_cps=0.0, gross_counts=0)
    state.on_message(key, empty, T0_NS)
    slow = msgspec.structs.replace(good, live_time_s=0.3, gross_rate_cps=1000.0)
    state.on_message(key, slow, T0_NS)
    u0 = uas(state.snapshot(T0_NS), "uas0")
    assert u0["rates"]["clyc"] == pytest.approx((2000.0 * 0.1 + 1000.0 * 0.3) / 0.4)
    assert u0["sensors"][0]["rates_cps"]["neutron"] == pytest.approx(1.0)
    assert u0["sensors"][0]["rates_cps"]["batches"] == 3


def test_live_source_estimates_are_in_the_snapshot() -> None:
    from shared.messages import ChannelEstimate, Ellipse95, EstimatedSource, SourceEstimates

    state = fed()
    assert state.snapshot(T0_NS)["sources"] is None
    source = EstimatedSource(
        channel="Cs137", nuclide="Cs137", east_m=25.04, north_m=24.98, strength_cps_at_1m=2.0e5,
        strength_unc=1.5e3, channel_strength_cps_at_1m=4.0e4,
        ellipse_95=Ellipse95(major_m=0.3, minor_m=0.2, angle_deg=30.0), activity_MBq=8.0e4,
        reported=True,
    )  # fmt: skip
    unbounded = msgspec.structs.replace(
        source, channel="gross", nuclide=None, reported=False,
        ellipse_95=Ellipse95(major_m=None, minor_m=None, angle_deg=0.0),
    )  # fmt: skip
    estimates = SourceEstimates(
        t_ns=T0_NS, seq=3, n_measurements=900, compute_ms=120.0, sources=[source, unbounded],
        channels=[ChannelEstimate(channel="gross", status="ok", n_used=40)],
    )  # fmt: skip
    revision = state.revision
    state.on_message(keys.ground_sources(FLEET), estimates, T0_NS + S)
    assert state.revision > revision
    snap = state.snapshot(T0_NS + S)
    msgspec.json.encode(snap)
    got = snap["sources"]
    assert got["seq"] == 3 and got["n_measurements"] == 900
    first, second = got["sources"]
    assert first["nuclide"] == "Cs137" and first["reported"] and first["east_m"] == 25.04
    assert first["ellipse_95"] == {"major_m": 0.3, "minor_m": 0.2, "angle_deg": 30.0}
    assert second["ellipse_95"]["major_m"] is None and not second["reported"]
    assert got["channels"][0]["status"] == "ok"
