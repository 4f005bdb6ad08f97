"""Do a mission's counts lag their positions? Read it off the recording (and the world's truth).

    python tools/track_lag.py OUT [--near E,N] [--radius-m 15]

Counts that lag their geotags shift a source along the track, the other way for the other
direction, so a strong source flown over both ways fits as two. Two measures:

- `directions`: the gross channel's source near `--near` fitted (one source, plane of flight)
  on the windows flown eastbound and westbound separately, within `--radius-m`; half the
  difference of the east coordinates divided by the speed is the lag;
- `truth` (when OUT/run/truth.csv, the emulated world's log, is there): per drone, the fused
  position minus the world's true position at the window's mid-time, as time along the track
  (`position_lag_ms`), and the time shift of the world's logged rate that best matches the
  counted gross rate (`counts_lag_ms`, in 10 ms steps, positive: counts late).

Prints JSON.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from services.ground_station.recording import Recording
from services.ground_station.replay import TRACK_TYPES, recording_from_files
from services.ground_station.sources import usable
from shared.localization import Channel, EstimatorConfig, Measurements, estimate_sources
from shared.localization.air import mu_per_m
from shared.mapping.rate_map import is_sensor_kind

MIN_SPEED_MPS = 0.5
SHIFTS_MS = range(-300, 301, 10)


def _czt(recording: Recording, uas_id: str) -> list[Any]:
    return [
        m
        for m in sorted(recording.fused[uas_id].values(), key=lambda m: m.t_ns)
        if is_sensor_kind(m.sensor_id, "czt") and usable(m)
    ]


def directions(recording: Recording, near: tuple[float, float], radius_m: float) -> dict:
    """The near source fitted on eastbound and on westbound windows."""
    cols: list[list[float]] = [[], [], [], [], []]  # east, north, live, counts, east speed
    for uas_id in recording.fused:
        ms = _czt(recording, uas_id)
        if len(ms) < 3:
            continue
        t_s = np.array([m.t_ns for m in ms], dtype=float) / 1e9
        east = np.array([m.east_m for m in ms])
        speed = np.gradient(east, t_s)
        for m, v in zip(ms, speed, strict=True):
            for col, value in zip(
                cols, (m.east_m, m.north_m, m.live_time_s, m.gross_counts, v), strict=True
            ):
                col.append(float(value))
    e, n, live, counts, v = (np.array(c) for c in cols)
    close = np.hypot(e - near[0], n - near[1]) < radius_m
    out: dict[str, Any] = {}
    for name, way in (("eastbound", v > MIN_SPEED_MPS), ("westbound", v < -MIN_SPEED_MPS)):
        k = close & way
        est = estimate_sources(
            Measurements.from_arrays(e[k], n[k], live[k], counts[k]),
            Channel(mu_per_m(661.657)),
            EstimatorConfig(k_max=1, profile_check=False),
        )
        src = est.sources[0] if est.sources else None
        out[name] = {
            "windows": int(k.sum()),
            "speed_mps": float(np.median(np.abs(v[k]))) if k.any() else None,
            "east_m": src.east_m if src else None,
            "north_m": src.north_m if src else None,
        }
    a, b = out["eastbound"], out["westbound"]
    if a["east_m"] is not None and b["east_m"] is not None and a["speed_mps"]:
        out["lag_ms"] = 1000.0 * (a["east_m"] - b["east_m"]) / 2.0 / a["speed_mps"]
    return out


def truth(recording: Recording, truth_csv: Path) -> dict[str, dict[str, float]]:
    """Per drone: fused position and counted rate against the world's truth log."""
    table = np.genfromtxt(truth_csv, delimiter=",", names=True)
    t_ns = table["t_ns"].astype(float)
    out = {}
    for uas_id in recording.fused:
        if f"{uas_id}_x_m" not in table.dtype.names:
            continue
        ms = _czt(recording, uas_id)
        mid = np.array([m.t_ns + 0.5e9 * m.live_time_s for m in ms])
        inside = (mid > t_ns[0]) & (mid < t_ns[-1])
        true_e = np.interp(mid, t_ns, table[f"{uas_id}_x_m"])
        speed = np.gradient(true_e, mid / 1e9)
        moving = inside & (np.abs(speed) > 1.5)
        if moving.sum() < 10:
            continue
        fused_e = np.array([m.east_m for m in ms])
        rate = np.array([m.gross_counts / m.live_time_s for m in ms])
        cps = table[f"{uas_id}_cps"]

        out[uas_id] = {
            "position_lag_ms": float(
                -1000.0 * np.median((fused_e - true_e)[moving] / speed[moving])
            ),
            "counts_lag_ms": float(
                min(SHIFTS_MS, key=lambda s: _misfit(s, mid[inside], rate[inside], t_ns, cps))
            ),
        }
    return out


def _misfit(
    shift_ms: int, mid_ns: np.ndarray, rate: np.ndarray, t_ns: np.ndarray, cps: np.ndarray
) -> float:
    """χ² of the counted rates against the truth's rate `shift_ms` earlier."""
    model = np.maximum(np.interp(mid_ns - shift_ms * 1e6, t_ns, cps), 1.0)
    return float(np.sum((rate - model) ** 2 / model))


def main() -> int:
    parser = argparse.ArgumentParser(description=(__doc__ or "").split("\n")[0])
    parser.add_argument("out", type=Path, help="the mission's output directory")
    parser.add_argument("--near", default="20,30", help="E,N of a strong source (m)")
    parser.add_argument("--radius-m", type=float, default=15.0)
    args = parser.parse_args()
    near_e, near_n = (float(x) for x in args.near.split(","))
    recording, _ = recording_from_files([args.out / "mission.mcap"], None, TRACK_TYPES)  # type: ignore[arg-type]
    result: dict[str, Any] = {"directions": directions(recording, (near_e, near_n), args.radius_m)}
    truth_csv = args.out / "run" / "truth.csv"
    if truth_csv.exists():
        result["truth"] = truth(recording, truth_csv)
    print(json.dumps(result, indent=1, default=lambda x: None if not math.isfinite(x) else x))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
