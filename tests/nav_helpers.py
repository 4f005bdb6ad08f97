"""Synthetic trajectories, fixes and batches for the navigation tests."""

from __future__ import annotations

import math

from shared.geo import Datum
from shared.messages import CountBatch, NavFix

DATUM = Datum(47.3977, 8.5456, 488.0)
UAS = "uas1"
T0_NS = 1_780_000_000_000_000_000


def circle_enu(t_s: float, radius_m: float = 2.0, speed_mps: float = 2.0) -> tuple:
    """Position and velocity on a circle at constant speed (centripetal accel = v²/r)."""
    w = speed_mps / radius_m
    e, n = radius_m * math.cos(w * t_s), radius_m * math.sin(w * t_s)
    ve, vn = -radius_m * w * math.sin(w * t_s), radius_m * w * math.cos(w * t_s)
    return (e, n, 10.0), (ve, vn, 0.0)


def make_fix(
    t_ns: int,
    pos: tuple,
    vel: tuple = (0.0, 0.0, 0.0),
    fix: str = "rtk_fixed",
    offset_ns: int = 0,
    offset_unc_ns: int = 100_000,
    seq: int = 0,
) -> NavFix:
    lat, lon, alt = DATUM.from_enu(pos)
    return NavFix(
        t_ns=t_ns,
        seq=seq,
        uas_id=UAS,
        lat_deg=float(lat),
        lon_deg=float(lon),
        alt_m=float(alt),
        east_m=pos[0],
        north_m=pos[1],
        up_m=pos[2],
        fix=fix,
        h_acc_m=0.01,
        v_acc_m=0.015,
        vel_east_mps=vel[0],
        vel_north_mps=vel[1],
        vel_up_mps=vel[2],
        clock_offset_ns=offset_ns,
        clock_offset_unc_ns=offset_unc_ns,
    )


def make_batch(t_ns: int, duration_ns: int = 100_000_000, seq: int = 0, uas: str = UAS):
    return CountBatch(
        t_ns=t_ns,
        seq=seq,
        uas_id=uas,
        sensor_id="czt-A1",
        duration_ns=duration_ns,
        live_time_s=duration_ns * 1e-9,
        gross_counts=42,
        gross_rate_cps=420.0,
    )
