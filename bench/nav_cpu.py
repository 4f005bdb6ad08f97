"""Steady-state CPU of the navigation services (fusion, agent) in a running `radswarm demo`.

    python bench/nav_cpu.py [--json] [--drones 3] [--warmup 35] [--window-s 20] [--windows 3]

Runs `radswarm demo` as a child and, after `--warmup` seconds (start-up, takeoff, the first
contour), measures every fusion and agent process's user + system CPU from `/proc/PID/stat`
over `--windows` consecutive windows of `--window-s` seconds: cores = CPU seconds / wall
seconds. Anchor, measured over the same windows: a bare Python process running a 20 Hz asyncio
ticker on uvloop (the event-loop floor every service pays); `ratio_to_anchor` says how many of
those floors a service costs. The median is over every window and every drone; the load average
(1 min) is printed per window, because other benchmarks on the machine starve every process
(less CPU per wall second then means work skipped, not saved).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from fleet import cpu_s, descendants, service_name

REPO = Path(__file__).resolve().parents[1]
SERVICES = ("fusion", "agent")
ANCHOR_CODE = (
    "import asyncio, sys, uvloop\n"
    "async def main():\n"
    "    while True:\n"
    "        await asyncio.sleep(0.05)\n"
    "uvloop.run(main())\n"
)


def _services(demo_pid: int) -> dict[int, str]:
    """PID → `fusion@uasN` / `agent@uasN` of the demo's navigation processes."""
    out = {}
    for pid in descendants(demo_pid):
        name = service_name(pid)
        if name is not None and name.split("@")[0] in SERVICES:
            out[pid] = name
    return out


def measure(args: argparse.Namespace) -> dict:
    out_dir = Path(tempfile.mkdtemp(prefix="radswarm-bench-nav-"))
    duration = args.warmup + args.windows * args.window_s + 10.0
    argv = [sys.executable, "-m", "services", "demo", "--out", str(out_dir), "--no-live"]
    argv += ["--http", "127.0.0.1:0", "--drones", str(args.drones), "--duration", str(duration)]
    log = (out_dir / "demo.log").open("wb")
    demo = subprocess.Popen(argv, cwd=REPO, stdout=log, stderr=subprocess.STDOUT)
    anchor = subprocess.Popen([sys.executable, "-c", ANCHOR_CODE])
    windows: list[dict] = []
    try:
        time.sleep(args.warmup)
        for _ in range(args.windows):
            if demo.poll() is not None:
                break
            pids = _services(demo.pid)
            pids[anchor.pid] = "anchor"
            t0 = time.monotonic()
            before = {pid: cpu_s(pid) for pid in pids}
            time.sleep(args.window_s)
            wall = time.monotonic() - t0
            cores = {}
            for pid, name in pids.items():
                now, then = cpu_s(pid), before[pid]
                if now is not None and then is not None:
                    cores[name] = (now - then) / wall
            windows.append({"wall_s": wall, "load_1min": os.getloadavg()[0], "cores": cores})
    finally:
        anchor.terminate()
        anchor.wait()
        demo.wait()
        log.close()
    by_service: dict[str, list[float]] = {}
    for w in windows:
        for name, value in w["cores"].items():
            by_service.setdefault(name.split("@")[0], []).append(value)
    anchor_cores = statistics.median(by_service.pop("anchor", [float("nan")]))
    medians = {name: statistics.median(values) for name, values in sorted(by_service.items())}
    return {
        "drones": args.drones,
        "windows": windows,
        "cores_median": medians,
        "anchor_20hz_ticker_cores": anchor_cores,
        "ratio_to_anchor": {name: v / anchor_cores for name, v in medians.items()},
        "load_1min": [w["load_1min"] for w in windows],
        "demo_exit_code": demo.returncode,
        "out": str(out_dir),
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="one JSON line")
    parser.add_argument("--drones", type=int, default=3)
    parser.add_argument("--warmup", type=float, default=35.0, help="seconds before measuring")
    parser.add_argument("--window-s", type=float, default=20.0)
    parser.add_argument("--windows", type=int, default=3)
    args = parser.parse_args()
    if args.warmup < 0 or args.window_s <= 0 or args.windows < 1 or args.drones < 1:
        parser.error("--warmup >= 0, --window-s > 0, --windows >= 1, --drones >= 1")
    result = measure(args)
    print(json.dumps(result) if args.json else json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
