"""Tracks and measurement tables from the recording (pure).

`track.csv` has the columns of `radswarm sim run` (`t_s,center_x_m,center_y_m,uas0_x_m,…`), so
the same tools score a mesh run and a simulated one: each drone's recorded fixes are resampled
onto one 20 Hz time base by linear interpolation in local ENU (a drone without a fix bracketing
a time is NaN there, as a lost member is in the simulator), and the centre is the mean of the
drones present.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from services.ground_station.recording import Recording
from shared.tracks import Track

TRACK_DT_S = 0.05
MAX_FIX_GAP_S = 1.0
"""Do not interpolate across a longer gap in a drone's fixes (its link or GPS was out)."""


def track_from_fixes(recording: Recording) -> tuple[Track, int]:
    """The recorded tracks as a `Track` (t = 0 at the first fix) and that epoch in ns."""
    ids = sorted(u for u, fixes in recording.fixes.items() if fixes)
    if not ids:
        raise ValueError("no navigation fixes were recorded")
    series = {}
    for uas in ids:
        fixes = sorted(recording.fixes[uas], key=lambda f: f.t_ns)
        t = np.array([f.t_ns for f in fixes], dtype=np.int64)
        keep = np.concatenate([[True], np.diff(t) > 0])
        xy = np.array([(f.east_m, f.north_m) for f in fixes])[keep]
        series[uas] = (t[keep], xy)
    t0 = min(s[0][0] for s in series.values())
    t1 = max(s[0][-1] for s in series.values())
    grid_ns = np.arange(t0, t1 + 1, int(TRACK_DT_S * 1e9), dtype=np.int64)
    members = np.full((len(grid_ns), len(ids), 2), np.nan)
    for k, uas in enumerate(ids):
        t, xy = series[uas]
        for axis in (0, 1):
            members[:, k, axis] = np.interp(grid_ns, t, xy[:, axis], left=np.nan, right=np.nan)
        idx = np.searchsorted(t, grid_ns)
        inside = (idx > 0) & (idx < len(t))
        gap = np.zeros(len(grid_ns), dtype=bool)
        gap[inside] = (t[idx[inside]] - t[idx[inside] - 1]) > MAX_FIX_GAP_S * 1e9
        members[gap, k, :] = np.nan
    t_s = (grid_ns - t0) / 1e9
    return Track(t_s=t_s, members_m=members, ids=ids), int(t0)


MEASUREMENT_COLUMNS = [
    "t_ns", "t_iso", "uas_id", "sensor_id", "seq", "lat_deg", "lon_deg", "alt_m", "east_m",
    "north_m", "up_m", "pos_unc_m", "fix", "stale", "flags", "live_time_s", "gross_counts",
    "gross_rate_cps", "neutron_counts", "neutron_rate_cps", "rois",
]  # fmt: skip


def write_measurements(path: Path, recording: Recording) -> int:
    """`measurements.csv`: one row per fused measurement; returns the row count."""
    import time

    rows = recording.sorted_fused()
    with path.open("w", newline="", encoding="utf-8") as handle:
        writer = csv.writer(handle)
        writer.writerow(MEASUREMENT_COLUMNS)
        for m in rows:
            seconds, ns = divmod(m.t_ns, 1_000_000_000)
            iso = time.strftime("%Y-%m-%dT%H:%M:%S", time.gmtime(seconds)) + f".{ns // 1000:06d}Z"
            rois = ";".join(f"{r.name}={r.rate_cps:.3f}" for r in m.rois)
            writer.writerow(
                [
                    m.t_ns, iso, m.uas_id, m.sensor_id, m.seq, f"{m.lat_deg:.9f}",
                    f"{m.lon_deg:.9f}", f"{m.alt_m:.3f}", f"{m.east_m:.3f}", f"{m.north_m:.3f}",
                    f"{m.up_m:.3f}", f"{m.pos_unc_m:.3f}", m.fix, int(m.stale), "|".join(m.flags),
                    f"{m.live_time_s:.6f}", m.gross_counts, f"{m.gross_rate_cps:.3f}",
                    m.neutron_counts, f"{m.neutron_rate_cps:.4f}", rois,
                ]
            )  # fmt: skip
    return len(rows)
