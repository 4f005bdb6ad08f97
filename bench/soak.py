"""Soak benchmark: does any process of the laptop fleet grow its memory over a long mission?

Runs `radswarm demo --drones N --duration S --no-live --http off` as a child and samples the
resident memory (RSS, /proc) of every service every `--period` seconds. The fleet runs in real
time (the world's autopilots and detectors are clocked by the wall clock), so mission time
cannot be sped up: a long mission is measured as a shorter real run whose steady part (after
`--warmup` seconds of start-up, before the shutdown) gets a least-squares line per process;
its slope, in MB per hour, is what the process would add over a long survey.

Anchor, in the same run: an idle Python process holding a Zenoh client session, sampled the
same way for the whole run — the slope a process shows without doing anything (allocator
noise on this machine); `ratio_to_bound` is each slope over the bound.

    python bench/soak.py [--json] [--drones 10] [--duration 1800] [--warmup 60] [--bound 20]

Every sample is written to `OUT/soak_series.json` (t_s, rss_mb per process). Exit code 1
(and `"ok": false`) when any process's slope is above `--bound` MB/h (20 by
default) or the demo itself failed.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from fleet import REPO, descendants, rss_mb, service_name

ANCHOR_CODE = (
    "import zenoh, sys\n"
    "c = zenoh.Config(); c.insert_json5('mode', '\"peer\"')\n"
    "c.insert_json5('scouting/multicast/enabled', 'false')\n"
    "s = zenoh.open(c); print('ready', flush=True); sys.stdin.read(); s.close()\n"
)


def slope_mb_per_h(samples: list[tuple[float, float]]) -> float | None:
    """Least-squares slope of (t_s, rss_mb) samples, in MB per hour (None: too few)."""
    if len(samples) < 3:
        return None
    t = np.array([s[0] for s in samples]) / 3600.0
    y = np.array([s[1] for s in samples])
    if float(np.ptp(t)) <= 0.0:
        return None
    return float(np.polyfit(t, y, 1)[0])


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--drones", type=int, default=10)
    parser.add_argument("--duration", type=float, default=1800.0, help="mission seconds")
    parser.add_argument("--warmup", type=float, default=60.0, help="seconds left out of the fit")
    parser.add_argument("--period", type=float, default=2.0, help="seconds between samples")
    parser.add_argument("--bound", type=float, default=20.0, help="MB/h allowed per process")
    parser.add_argument("--out", type=Path, help="the demo's output directory (default: temp)")
    args = parser.parse_args()
    out = args.out or Path(tempfile.mkdtemp(prefix="soak-"))

    anchor = subprocess.Popen(
        [sys.executable, "-c", ANCHOR_CODE], stdin=subprocess.PIPE, stdout=subprocess.PIPE
    )
    assert anchor.stdout is not None and anchor.stdin is not None
    anchor.stdout.readline()
    out.mkdir(parents=True, exist_ok=True)
    console = out / "soak_demo.log"
    with console.open("w") as sink:
        demo = subprocess.Popen(
            [sys.executable, "-m", "services", "demo", "--drones", str(args.drones),
             "--duration", str(args.duration), "--out", str(out), "--no-live", "--http", "off"],
            cwd=REPO, stdout=sink, stderr=subprocess.STDOUT, text=True,
        )  # fmt: skip
    t0 = time.monotonic()
    series: dict[str, list[tuple[float, float]]] = {}
    anchor_series: list[tuple[float, float]] = []
    # the mission only: sampling stops when the demo starts stopping the fleet (the station's
    # products, read back from the recording, are a one-off at the end, not a slope)
    while demo.poll() is None and "stopping the fleet" not in console.read_text():
        now = time.monotonic() - t0
        for pid in descendants(demo.pid):
            # named at every sample: a child caught between fork and exec still has the
            # demo's command line
            name = service_name(pid)
            if name is None or name == "demo":
                continue
            value = rss_mb(pid)
            if value is not None:
                series.setdefault(f"{name}", []).append((now, value))
        value = rss_mb(anchor.pid)
        if value is not None:
            anchor_series.append((now, value))
        time.sleep(args.period)
    demo.wait()
    stdout = console.read_text()
    anchor.stdin.close()
    anchor.wait()
    series_path = out / "soak_series.json"  # every sample, to look at the curves
    series_path.write_text(json.dumps({"anchor": anchor_series, **series}))

    def steady(samples: list[tuple[float, float]]) -> list[tuple[float, float]]:
        first = samples[0][0] if samples else 0.0
        return [s for s in samples if s[0] - first >= args.warmup]

    processes = {}
    for name, samples in sorted(series.items()):
        fit = steady(samples)
        slope = slope_mb_per_h(fit)
        processes[name] = {
            "samples": len(fit),
            "span_s": round(fit[-1][0] - fit[0][0], 1) if fit else 0.0,
            "rss_first_mb": round(fit[0][1], 1) if fit else None,
            "rss_last_mb": round(fit[-1][1], 1) if fit else None,
            "slope_mb_per_h": None if slope is None else round(slope, 2),
            "ratio_to_bound": None if slope is None else round(slope / args.bound, 3),
            "ok": slope is not None and slope <= args.bound,
        }
    anchor_slope = slope_mb_per_h(steady(anchor_series))
    worst = max(
        (p for p in processes.values() if p["slope_mb_per_h"] is not None),
        key=lambda p: p["slope_mb_per_h"],
        default=None,
    )
    worst_name = next((n for n, p in processes.items() if p is worst), None)
    ok = demo.returncode == 0 and bool(processes) and all(p["ok"] for p in processes.values())
    result = {
        "benchmark": "soak",
        "command": " ".join(sys.argv),
        "drones": args.drones,
        "mission_s": args.duration,
        "warmup_s": args.warmup,
        "bound_mb_per_h": args.bound,
        "anchor": {
            "what": "idle Python process with a Zenoh client session, same run",
            "rss_mb": round(anchor_series[-1][1], 1) if anchor_series else None,
            "slope_mb_per_h": None if anchor_slope is None else round(anchor_slope, 2),
        },
        "worst": {"process": worst_name, **(worst or {})},
        "processes": processes,
        "demo_exit": demo.returncode,
        "demo_tail": stdout.strip().splitlines()[-3:],
        "out": str(out),
        "series": str(series_path),
        "ok": ok,
    }
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        for name, p in processes.items():
            print(f"{name:28} {p['slope_mb_per_h']!s:>8} MB/h  {p['rss_last_mb']} MB")
        print(f"anchor {result['anchor']}, ok {ok}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
