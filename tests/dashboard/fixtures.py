"""Messages of a small fleet for the dashboard tests (fleet `t`, drones uas0/uas1)."""

from __future__ import annotations

from shared import keys
from shared.messages import (
    CountBatch,
    FusedMeasurement,
    Geofence,
    Mission,
    NavFix,
    NuclideId,
    Peak,
    PeakReport,
    PsdSummary,
    Spectrum,
    SwarmCommand,
    SwarmState,
)

FLEET = "t"
T0_NS = 1_700_000_000_000_000_000
S = 1_000_000_000


def mission(contour_cps: float = 500.0) -> Mission:
    return Mission(
        t_ns=T0_NS, seq=0, fleet_id=FLEET, mission_id="m1", mode="contour",
        datum_lat_deg=36.0, datum_lon_deg=-115.0, datum_alt_m=700.0, altitude_m=10.0,
        contour_cps=contour_cps, geofence=Geofence(-50.0, -50.0, 100.0, 100.0),
    )  # fmt: skip


def fix(uas: str, east: float, north: float, *, quality: str = "rtk_fixed",
        battery: float = 0.9, seq: int = 0) -> tuple[str, NavFix]:  # fmt: skip
    message = NavFix(
        t_ns=T0_NS + seq, seq=seq, uas_id=uas, lat_deg=36.0, lon_deg=-115.0, alt_m=710.0,
        east_m=east, north_m=north, up_m=10.0, fix=quality, h_acc_m=0.01, v_acc_m=0.02,
        battery_fraction=battery, battery_v=16.0, mode="GUIDED", armed=True, yaw_rad=0.5,
    )  # fmt: skip
    return keys.nav_fix(FLEET, uas), message


def counts(
    uas: str, sensor: str, rate_cps: float, neutron_cps: float = 0.0
) -> tuple[str, CountBatch]:
    message = CountBatch(
        t_ns=T0_NS, seq=0, uas_id=uas, sensor_id=sensor, duration_ns=S // 10, live_time_s=0.1,
        gross_counts=int(rate_cps / 10), gross_rate_cps=rate_cps,
        neutron_rate_cps=neutron_cps, gamma_rate_cps=rate_cps,
    )  # fmt: skip
    return keys.sensor_counts(FLEET, uas, sensor), message


def fused(uas: str, sensor: str, east: float, north: float, n_counts: int, seq: int,
          live_s: float = 0.1, dose_usv_h: float = -1.0,
          ) -> tuple[str, FusedMeasurement]:  # fmt: skip
    message = FusedMeasurement(
        t_ns=T0_NS + seq, seq=seq, uas_id=uas, sensor_id=sensor, batch_seq=seq,
        duration_ns=S // 10, live_time_s=live_s, gross_counts=n_counts,
        gross_rate_cps=n_counts / live_s, lat_deg=36.0, lon_deg=-115.0, alt_m=710.0,
        east_m=east, north_m=north, up_m=10.0, pos_unc_m=0.02, fix="rtk_fixed",
        dose_rate_usv_h=dose_usv_h,
    )  # fmt: skip
    return keys.fused(FLEET, uas), message


def spectrum(uas: str, sensor: str, n_channels: int = 4096) -> tuple[str, Spectrum]:
    message = Spectrum(
        t_ns=T0_NS, seq=0, uas_id=uas, sensor_id=sensor, real_time_s=1.0, live_time_s=0.9,
        counts=[k % 7 for k in range(n_channels)], energy_cal_keV=[0.0, 0.75],
    )  # fmt: skip
    return keys.sensor_spectrum(FLEET, uas, sensor), message


def peaks(uas: str, sensor: str) -> tuple[str, PeakReport]:
    message = PeakReport(
        t_ns=T0_NS, seq=0, uas_id=uas, sensor_id=sensor, live_time_s=10.0, real_time_s=10.0,
        peaks=[Peak(energy_keV=661.7, fwhm_keV=12.0, net_area=900.0, net_area_unc=30.0,
                    significance=30.0)],
        nuclides=[NuclideId(name="Cs-137", confidence=0.95, lines_keV=[661.7])],
    )  # fmt: skip
    return keys.sensor_peaks(FLEET, uas, sensor), message


def psd(uas: str, sensor: str) -> tuple[str, PsdSummary]:
    message = PsdSummary(
        t_ns=T0_NS, seq=0, uas_id=uas, sensor_id=sensor, events=1000, gammas=990, neutrons=10,
        fom=1.4, fom_unc=0.05, psd_boundary=0.2, neutron_fraction=0.01,
    )  # fmt: skip
    return keys.sensor_psd(FLEET, uas, sensor), message


def swarm() -> list[tuple[str, SwarmCommand | SwarmState]]:
    command = SwarmCommand(
        t_ns=T0_NS, seq=0, brain_id="brain", mode="contour", center_east_m=5.0,
        center_north_m=6.0, altitude_m=10.0, vel_east_mps=0.0, vel_north_mps=0.0,
        heading_rad=0.3, radius_m=2.0, spin_phase_rad=0.0, spin_rate_radps=0.1, slots=[],
    )  # fmt: skip
    state = SwarmState(
        t_ns=T0_NS, seq=0, brain_id="brain", mode="contour", members=["uas0", "uas1"],
        t_avg_cps=450.0, grad_east_cps_per_m=10.0, grad_north_cps_per_m=5.0, theta_h_rad=0.0,
        heading_rad=0.3, error_cps=50.0, r_c=0.0, spin_rate_radps=0.1,
    )  # fmt: skip
    return [(keys.swarm_cmd(FLEET), command), (keys.swarm_state(FLEET), state)]
