"""A synthetic mission for the product tests: a known 1/R² field sampled along a spiral.

Three drones fly the same spiral (120° apart) about a point source at SOURCE_M; the CZT of
each reports Poisson counts of S/(r² + h²) + background every 0.1 s, fused at the drone's
position. Deterministic (seeded).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from services.ground_station.recording import Recording
from shared.geo import Datum
from shared.messages import (
    FusedMeasurement,
    Geofence,
    Mission,
    NavFix,
    NuclideId,
    Peak,
    PeakReport,
    PsdSummary,
    RoiCounts,
    Spectrum,
)

DATUM = (36.0, -115.0, 700.0)
SOURCE_M = (25.0, 25.0)
STRENGTH_CPS_1M = 2.0e5
BACKGROUND_CPS = 2.0
HEIGHT_M = 1.0
LEVEL_CPS = 500.0
T0_NS = 1_700_000_000_000_000_000
WINDOW_NS = 100_000_000
N_CHANNELS = 64


def true_radius_m(level_cps: float = LEVEL_CPS) -> float:
    """Horizontal radius where the field equals the level."""
    return math.sqrt(STRENGTH_CPS_1M / (level_cps - BACKGROUND_CPS) - HEIGHT_M**2)


def true_rate(east: np.ndarray, north: np.ndarray) -> np.ndarray:
    r2 = (east - SOURCE_M[0]) ** 2 + (north - SOURCE_M[1]) ** 2
    return STRENGTH_CPS_1M / (r2 + HEIGHT_M**2) + BACKGROUND_CPS


def mission(roi: str = "gross", contour_cps: float = LEVEL_CPS) -> Mission:
    return Mission(
        t_ns=T0_NS,
        seq=0,
        fleet_id="test",
        mission_id="spiral-1",
        mode="contour" if contour_cps > 0 else "seek",
        datum_lat_deg=DATUM[0],
        datum_lon_deg=DATUM[1],
        datum_alt_m=DATUM[2],
        altitude_m=10.0,
        contour_cps=contour_cps,
        roi=roi,
        geofence=Geofence(min_east_m=-100, min_north_m=-100, max_east_m=150, max_north_m=150),
    )


def spiral_recording(
    *,
    duration_s: float = 150.0,
    n_uas: int = 3,
    turns: float = 6.0,
    r_min_m: float = 4.0,
    r_max_m: float = 36.0,
    seed: int = 1,
    roi: str = "gross",
    clyc: bool = True,
    spectra: bool = True,
    rate: Callable[[np.ndarray, np.ndarray], np.ndarray] = true_rate,
) -> Recording:
    """The recording of a spiral survey (fixes at 10 Hz, CZT fused at 10 Hz, optional CLYC).

    `rate(east_m, north_m)` is the field (cps); the default is `true_rate`.
    """
    rng = np.random.default_rng(seed)
    datum = Datum(*DATUM)
    rec = Recording()
    rec.add(mission(roi=roi))
    n = int(duration_s / (WINDOW_NS / 1e9))
    u = np.linspace(0.0, 1.0, n)
    for k in range(n_uas):
        uas = f"uas{k}"
        theta = 2 * math.pi * (turns * u + k / n_uas)
        radius = r_min_m + (r_max_m - r_min_m) * u
        east = SOURCE_M[0] + radius * np.cos(theta)
        north = SOURCE_M[1] + radius * np.sin(theta)
        lat, lon, alt = datum.from_enu(np.column_stack([east, north, np.full(n, 10.0)]))
        lam = rate(east, north)
        counts = rng.poisson(lam * 0.1)
        for i in range(n):
            t_ns = T0_NS + i * WINDOW_NS
            common = dict(
                lat_deg=float(lat[i]),
                lon_deg=float(lon[i]),
                alt_m=float(alt[i]),
                east_m=float(east[i]),
                north_m=float(north[i]),
                up_m=10.0,
            )
            rec.add(
                NavFix(
                    t_ns=t_ns,
                    seq=i,
                    uas_id=uas,
                    fix="rtk_fixed",
                    h_acc_m=0.02,
                    v_acc_m=0.03,
                    **common,
                )
            )
            c = int(counts[i])
            rois = [
                RoiCounts(
                    name="cs137_662", lo_keV=640, hi_keV=684, counts=c // 2, rate_cps=(c // 2) / 0.1
                )
            ]
            rec.add(
                FusedMeasurement(
                    t_ns=t_ns + WINDOW_NS // 2,
                    seq=2 * i if clyc else i,
                    uas_id=uas,
                    sensor_id="czt-A1",
                    batch_seq=i,
                    duration_ns=WINDOW_NS,
                    live_time_s=0.1,
                    gross_counts=c,
                    gross_rate_cps=c / 0.1,
                    rois=rois,
                    pos_unc_m=0.02,
                    fix="rtk_fixed",
                    **common,
                )
            )
            if clyc:
                nc = int(rng.poisson(lam[i] * 1e-3 * 0.1))
                rec.add(
                    FusedMeasurement(
                        t_ns=t_ns + WINDOW_NS // 2,
                        seq=2 * i + 1,
                        uas_id=uas,
                        sensor_id="clyc-B2",
                        batch_seq=i,
                        duration_ns=WINDOW_NS,
                        live_time_s=0.1,
                        gross_counts=c // 10,
                        gross_rate_cps=c,
                        neutron_counts=nc,
                        neutron_rate_cps=nc / 0.1,
                        pos_unc_m=0.02,
                        fix="rtk_fixed",
                        **common,
                    )
                )
        if spectra:
            _add_spectra(rec, uas, n, rng, clyc)
    return rec


def czt_period(uas: str, start_ns: int, seconds: float, counts: list[int], seq: int) -> Spectrum:
    return Spectrum(
        t_ns=start_ns,
        seq=seq,
        uas_id=uas,
        sensor_id="czt-A1",
        real_time_s=seconds,
        live_time_s=seconds * 0.99,
        counts=counts,
        energy_cal_keV=[0.0, 3.0],
        fwhm_model_keV=[4.0, 0.01, 0.0],
    )


def _add_spectra(rec: Recording, uas: str, n: int, rng: np.random.Generator, clyc: bool) -> None:
    period_ns = 10 * 1_000_000_000
    periods = int(n * WINDOW_NS // period_ns)
    for p in range(periods):
        counts = rng.poisson(20, N_CHANNELS).tolist()
        rec.add(czt_period(uas, T0_NS + p * period_ns, 10.0, counts, p))
    rec.add(
        PeakReport(
            t_ns=T0_NS,
            seq=0,
            uas_id=uas,
            sensor_id="czt-A1",
            live_time_s=30.0,
            real_time_s=30.3,
            peaks=[
                Peak(
                    energy_keV=661.7,
                    fwhm_keV=9.5,
                    net_area=1234.0,
                    net_area_unc=40.0,
                    significance=30.0,
                )
            ],
            nuclides=[
                NuclideId(name="Cs-137", confidence=0.97, lines_keV=[661.66], category="industrial")
            ],
        )
    )
    if clyc:
        for p in range(periods):  # cumulative since the plug: same start, growing
            rec.add(
                Spectrum(
                    t_ns=T0_NS,
                    seq=p,
                    uas_id=uas,
                    sensor_id="clyc-B2",
                    real_time_s=10.0 * (p + 1),
                    live_time_s=9.5 * (p + 1),
                    counts=[p + 1] * N_CHANNELS,
                    energy_cal_keV=[0.0, 2.0],
                )
            )
        rec.add(
            PsdSummary(
                t_ns=T0_NS,
                seq=0,
                uas_id=uas,
                sensor_id="clyc-B2",
                events=10_000,
                gammas=9_900,
                neutrons=100,
                fom=1.8,
                fom_unc=0.05,
                psd_boundary=0.2,
                neutron_fraction=0.01,
            )
        )
