"""CZT service memory: one `sensor czt` process streaming from one emulated GR1 for a long run.

What `bench/soak.py` measures on the whole fleet, for the CZT service alone and cheaply: a
router in this process, `python -m services sensor czt --devices DIR` as its own process, and
the world's emulated GR1-A (20 ms report tick, `--cps` of Cs-137 over the default background)
plugged into it. Every `--period` seconds the service's resident memory is read from
`/proc/PID/smaps_rollup` (`Rss`, and `Anonymous`: the heap, without library pages mapped in
late). Two least-squares lines, in MB per hour:

- `fill`: from `--warmup` to `--window-s` after the plug, while the service's longest window
  (the gain-drift tracker's 600 s of live time) fills;
- `steady`: from `--window-s` + 60 s to the end, which is what hours of flight add.

`--trace FILE` runs the service under `tools/memtrace.py` (glibc's `mallinfo2`, and with
`--trace-frames N` tracemalloc, sampled inside the service): heap or native growth.

Anchor, in the same run: an idle Python process holding a Zenoh client session on the same
router, sampled the same way (the slope of doing nothing on this machine). `ratio_to_bound`
is the steady slope over `--bound` (20 MB/h, the bound of `bench/soak.py`); `ok` (exit code
0) when it is within the bound and the service delivered its 10 Hz counts.

    python bench/czt_rss.py [--json] [--duration 1500] [--period 5] [--cps 500] [--trace F]
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import zenoh

from services.sim.emulators.gr1 import EmulatedGR1
from services.sim.gamma_response import GammaLine
from services.sim.world import GR1_TICK_S
from shared import keys
from shared.mesh.profiles import client_config, router_locators, test_router_config

REPO = Path(__file__).resolve().parents[1]
FLEET, UAS, SERIAL = "rssbench", "u1", "GR1A-0001"
ANCHOR_CODE = (
    "import sys, zenoh\n"
    "from shared.mesh.profiles import client_config\n"
    "s = zenoh.open(client_config(sys.argv[1])); print('ready', flush=True)\n"
    "sys.stdin.read(); s.close()\n"
)


def memory_mb(pid: int) -> dict[str, float] | None:
    """Rss and Anonymous of a process, MB (None once it is gone)."""
    try:
        text = Path(f"/proc/{pid}/smaps_rollup").read_text()
    except OSError:
        return None
    out = {}
    for line in text.splitlines():
        name, _, rest = line.partition(":")
        if name in ("Rss", "Anonymous"):
            out[name.lower()] = int(rest.split()[0]) / 1024
    return out


def slope_mb_per_h(samples: list[tuple[float, float]]) -> float | None:
    """Least-squares slope of (t_s, MB) samples, in MB per hour (None: fewer than 3)."""
    if len(samples) < 3:
        return None
    t = np.array([s[0] for s in samples]) / 3600.0
    return float(np.polyfit(t, np.array([s[1] for s in samples]), 1)[0])


def fits(series: list[tuple[float, dict[str, float]]], lo_s: float, hi_s: float) -> dict:
    """The slope of each memory figure over [lo_s, hi_s), MB/h."""
    part = [(t, m) for t, m in series if lo_s <= t < hi_s]
    to_s = min(hi_s, part[-1][0]) if part else lo_s
    out: dict[str, object] = {"from_s": lo_s, "to_s": round(to_s, 1)}
    for name in ("rss", "anonymous"):
        slope = slope_mb_per_h([(t, m[name]) for t, m in part])
        out[f"{name}_mb_per_h"] = None if slope is None else round(slope, 2)
    return out


def _spawn(args: list[str], log: Path, **kw) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, *args],
        cwd=REPO,
        env={**os.environ, "PYTHONPATH": str(REPO)},
        stdout=kw.pop("stdout", None) or log.open("wb"),
        stderr=subprocess.STDOUT,
        **kw,
    )


def run(args: argparse.Namespace) -> dict[str, object]:
    router_session = zenoh.open(test_router_config())
    router = router_locators(router_session)[0]
    with tempfile.TemporaryDirectory(prefix="czt-rss-") as tmp_dir:
        try:
            return _measure(args, router, Path(tmp_dir))
        finally:
            router_session.close()


def _measure(args: argparse.Namespace, router: str, tmp: Path) -> dict[str, object]:
    devices = tmp / "devices"
    devices.mkdir()
    command = ["sensor", "czt", "--uas", UAS, "--fleet", FLEET, "--router", router,
               "--log-level", "warning", "--devices", str(devices)]  # fmt: skip
    launcher = ["-m", "services"]
    if args.trace:
        launcher = [str(REPO / "tools" / "memtrace.py"), str(args.trace), "--period",
                    str(args.period), "--frames", str(args.trace_frames), "--"]  # fmt: skip
    service = _spawn([*launcher, *command], tmp / "service.log")
    anchor = _spawn(
        ["-c", ANCHOR_CODE, router], tmp / "anchor.log", stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
    )  # fmt: skip
    assert anchor.stdout is not None and anchor.stdin is not None
    anchor.stdout.readline()
    observer = zenoh.open(client_config(router))
    batches = [0]
    counts = observer.declare_subscriber(
        keys.sensor_counts(FLEET, UAS, f"czt-{SERIAL}"),
        lambda _sample: batches.__setitem__(0, batches[0] + 1),
    )
    emu = EmulatedGR1(SERIAL, device_dir=devices, socket_dir=tmp, seed=11, tick_s=GR1_TICK_S)
    emu.set_rates([GammaLine(661.657, 1.0)], source_cps=args.cps)
    series: dict[str, list[tuple[float, dict[str, float]]]] = {"service": [], "anchor": []}
    try:
        time.sleep(3.0)  # the service's start (imports, session) before the plug
        emu.plug()
        t0 = time.monotonic()
        while (now := time.monotonic() - t0) < args.duration and service.poll() is None:
            for name, proc in (("service", service), ("anchor", anchor)):
                value = memory_mb(proc.pid)
                if value is not None:
                    series[name].append((now, value))
            time.sleep(args.period)
        elapsed = time.monotonic() - t0
    finally:
        emu.unplug()
        service.send_signal(signal.SIGTERM)
        code = service.wait(timeout=15)
        anchor.stdin.close()
        anchor.wait(timeout=15)
        counts.undeclare()
        observer.close()
    if args.series:
        args.series.write_text(json.dumps(series))
    steady_from = args.window_s + 60.0
    result: dict[str, object] = {"bench": "czt_rss", "command": " ".join(sys.argv)}
    for name, samples in series.items():
        result[name] = {
            "rss_first_mb": round(samples[0][1]["rss"], 1) if samples else None,
            "rss_last_mb": round(samples[-1][1]["rss"], 1) if samples else None,
            "fill": fits(samples, args.warmup, args.window_s),
            "steady": fits(samples, steady_from, float("inf")),
        }
    steady = result["service"]["steady"]["rss_mb_per_h"]  # type: ignore[index]
    counts_hz = batches[0] / max(elapsed, 1e-9)
    result.update(
        {
            "anchor_what": "idle Python process with a Zenoh client session, same router",
            "cps": args.cps,
            "duration_s": round(elapsed, 1),
            "samples": len(series["service"]),
            "bound_mb_per_h": args.bound,
            "ratio_to_bound": None if steady is None else round(steady / args.bound, 3),
            "counts_hz": round(counts_hz, 2),
            "service_exit_code": code,
            "load_avg_1m": round(os.getloadavg()[0], 2),
        }
    )
    result["ok"] = steady is not None and steady <= args.bound and counts_hz >= 9.0 and code == 0
    return result


def main() -> int:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--duration", type=float, default=1500.0, help="seconds after plug")
    parser.add_argument("--period", type=float, default=5.0, help="seconds between samples")
    parser.add_argument("--warmup", type=float, default=60.0, help="left out of the fill fit")
    parser.add_argument(
        "--window-s", type=float, default=600.0, help="the longest window the service fills"
    )
    parser.add_argument("--cps", type=float, default=500.0, help="Cs-137 source rate (500)")
    parser.add_argument("--bound", type=float, default=20.0, help="MB/h allowed (20)")
    parser.add_argument("--series", type=Path, help="write every sample here (JSON)")
    parser.add_argument(
        "--trace", type=Path, help="run the service under tools/memtrace.py, its samples here"
    )
    parser.add_argument(
        "--trace-frames", type=int, default=0, help="tracemalloc frames with --trace (0: off)"
    )
    args = parser.parse_args()
    if args.duration < args.window_s + 120.0:
        parser.error(f"--duration must leave a steady part: at least {args.window_s + 120:.0f}")
    result = run(args)
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        for name, value in result.items():
            print(f"{name:20s} {value}")
    return 0 if result["ok"] else 1


if __name__ == "__main__":
    sys.exit(main())
