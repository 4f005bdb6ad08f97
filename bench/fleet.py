"""Fleet benchmark: the whole `radswarm demo` — CPU of the process tree, RSS per service.

Runs `radswarm demo` (default scenario unless --scenario) as a child, samples every descendant's
resident memory from /proc twice a second, and takes the CPU time of the whole tree from
`getrusage(RUSAGE_CHILDREN)` once it has exited (the demo reaps its services, we reap the
demo). Anchor, in the same run: one idle Python process holding a Zenoh client session (the
floor of every service's memory) — the ratio says what a service costs above that floor.

    python bench/fleet.py [--json] [--drones N] [--duration S] [--scenario FILE]

`cpu_fraction` is CPU-seconds over wall-seconds × cores (1.0 = the whole machine busy);
`cpu_cores` is the same without dividing by the core count.

`real_time` says whether the fleet kept real time, from the mission recording (`mission.mcap`,
what the ground station received), over the steady part (after the first `--warmup` seconds,
before the last 5 s): per drone the nav-fix rate (the autopilot streams 20 Hz), the fused rate,
the delivery latency at the ground (receive time − message time: p50, p95, and its drift, the
median of the last quarter minus that of the first — a growing lag shows as a positive drift),
the swarm command rate (the controller ticks at 10 Hz), and every service's event-loop lag from
its `Health` messages (`loop_lag_ms`, the worst stall of its loop in each health period).
`--world-only` runs just the world (autopilots and device emulators, no services, in this
process, list mode started on every eMorpho, the drones holding on the default scenario's 500 cps
contour) and reports the
CPU of its thread kinds from /proc/self/task and the autopilots' tick rate, against an anchor
measured in the same run: N bare asyncio tasks ticking at 20 Hz (the autopilots' scheduling
floor).

`keeps_real_time` is true when every drone's fixes arrive at ≥ 90 % of 20 Hz, the commands at
≥ 90 % of 10 Hz, no latency drifts by more than 0.25 s and no service's p95 loop lag exceeds
100 ms.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
PAGE_KB = os.sysconf("SC_PAGE_SIZE") // 1024


def descendants(pid: int) -> list[int]:
    """All descendants of `pid`, from /proc/*/stat parent links."""
    children: dict[int, list[int]] = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            stat = Path(f"/proc/{entry}/stat").read_text()
        except OSError:
            continue
        ppid = int(stat.rsplit(")", 1)[1].split()[1])
        children.setdefault(ppid, []).append(int(entry))
    out, todo = [], [pid]
    while todo:
        for child in children.get(todo.pop(), []):
            out.append(child)
            todo.append(child)
    return out


def service_name(pid: int) -> str | None:
    """`verb[-kind]@uas` from a radswarm child's command line, None for anything else."""
    try:
        argv = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
    except OSError:
        return None
    args = [a.decode() for a in argv if a]
    if "services" not in args:
        return None
    verb_args = args[args.index("services") + 1 :]
    if not verb_args:
        return None
    name = verb_args[0]
    if name in ("sensor", "sim") and len(verb_args) > 1:
        name = f"{name}-{verb_args[1]}"
    if "--uas" in verb_args:
        name += "@" + verb_args[verb_args.index("--uas") + 1]
    elif name == "router":
        name += "-drone" if "--connect" in verb_args else "-ground"
    return name


def cpu_s(pid: int) -> float | None:
    """User + system CPU seconds a live process has used so far."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return None
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def rss_mb(pid: int) -> float | None:
    try:
        fields = Path(f"/proc/{pid}/statm").read_text().split()
    except OSError:
        return None
    return int(fields[1]) * PAGE_KB / 1024


def pss_mb(pid: int) -> float | None:
    """Proportional set size: shared pages (libraries, Zenoh's shared-memory pool) split
    between the processes that map them, so it adds up across services where RSS does not."""
    try:
        for line in Path(f"/proc/{pid}/smaps_rollup").read_text().splitlines():
            if line.startswith("Pss:"):
                return int(line.split()[1]) / 1024
    except OSError:
        return None
    return None


def anchor_rss_mb() -> float:
    """RSS of an idle Python process with a Zenoh client session (no router needed)."""
    code = (
        "import zenoh, time, sys\n"
        "c = zenoh.Config(); c.insert_json5('mode', '\"peer\"')\n"
        "c.insert_json5('scouting/multicast/enabled', 'false')\n"
        "s = zenoh.open(c); print('ready', flush=True); sys.stdin.read(); s.close()\n"
    )
    child = subprocess.Popen(
        [sys.executable, "-c", code], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True
    )
    assert child.stdout is not None and child.stdin is not None
    child.stdout.readline()
    time.sleep(0.5)
    value = rss_mb(child.pid) or 0.0
    child.stdin.close()
    child.wait()
    return value


NAV_RATE_HZ = 20.0
CMD_RATE_HZ = 10.0
RATE_FLOOR = 0.9
MAX_DRIFT_S = 0.25
MAX_LOOP_LAG_MS = 100.0


def _pct(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(q * len(ordered)))]


def _stream(stamps: list[tuple[int, int]], span_s: float) -> dict[str, float]:
    """Rate and delivery latency of one stream from (message t_ns, receive log_time) pairs."""
    latency = [(log - t) / 1e9 for t, log in stamps]
    quarter = max(1, len(latency) // 4)
    return {
        "rate_hz": len(stamps) / span_s,
        "latency_p50_s": _pct(latency, 0.5),
        "latency_p95_s": _pct(latency, 0.95),
        "latency_drift_s": statistics.median(latency[-quarter:])
        - statistics.median(latency[:quarter]),
    }


def real_time(mcap_path: Path, warmup_s: float) -> dict:
    """Whether the fleet kept real time, from what the ground station recorded (see above)."""
    from mcap.reader import make_reader

    streams: dict[str, list[tuple[int, int]]] = {}
    lags: dict[str, list[float]] = {}
    with mcap_path.open("rb") as handle:
        messages = [
            (channel.topic, message.log_time, message.data)
            for _, channel, message in make_reader(handle).iter_messages()
            if channel.topic.startswith("rs/")
        ]
    if not messages:
        return {"error": f"{mcap_path}: no mesh messages recorded"}
    t_first = min(log for _, log, _ in messages)
    t_last = max(log for _, log, _ in messages)
    lo, hi = t_first + warmup_s * 1e9, t_last - 5e9
    span_s = (hi - lo) / 1e9
    if span_s <= 0:
        return {"error": f"recording of {(t_last - t_first) / 1e9:.0f} s: shorter than warm-up"}
    for topic, log_time, data in messages:
        if not lo <= log_time < hi:
            continue
        parts = topic.split("/")
        if topic.endswith("/health"):
            body = json.loads(data)
            name = body["service"] + (f"@{body['uas_id']}" if body["uas_id"] else "")
            lags.setdefault(name, []).append(body["loop_lag_ms"])
        elif topic.endswith("/nav/fix") or topic.endswith("/fused") or topic.endswith("swarm/cmd"):
            kind = "cmd" if parts[-1] == "cmd" else f"{parts[-1]}@{parts[3]}"
            if kind.startswith("fix@"):
                kind = f"nav_fix@{parts[3]}"
            t_ns = json.loads(data)["t_ns"]
            streams.setdefault(kind, []).append((t_ns, log_time))
    by_stream = {name: _stream(v, span_s) for name, v in sorted(streams.items())}
    loop_lag = {
        name: {"p95_ms": _pct(v, 0.95), "max_ms": max(v)} for name, v in sorted(lags.items())
    }
    fixes = {n: s for n, s in by_stream.items() if n.startswith("nav_fix@")}
    worst_fix_hz = min((s["rate_hz"] for s in fixes.values()), default=0.0)
    cmd_hz = by_stream.get("cmd", {}).get("rate_hz", 0.0)
    worst_drift = max((s["latency_drift_s"] for s in by_stream.values()), default=0.0)
    worst_lag = max((v["p95_ms"] for v in loop_lag.values()), default=0.0)
    return {
        "steady_span_s": span_s,
        "keeps_real_time": worst_fix_hz >= RATE_FLOOR * NAV_RATE_HZ
        and cmd_hz >= RATE_FLOOR * CMD_RATE_HZ
        and worst_drift <= MAX_DRIFT_S
        and worst_lag <= MAX_LOOP_LAG_MS,
        "nav_fix_hz_min": worst_fix_hz,
        "nav_fix_hz_expected": NAV_RATE_HZ,
        "swarm_cmd_hz": cmd_hz,
        "swarm_cmd_hz_expected": CMD_RATE_HZ,
        "latency_drift_s_max": worst_drift,
        "latency_p95_s_max": max((s["latency_p95_s"] for s in by_stream.values()), default=0.0),
        "loop_lag_p95_ms_max": worst_lag,
        "loop_lag_p95_ms_max_service": max(loop_lag, key=lambda n: loop_lag[n]["p95_ms"])
        if loop_lag
        else None,
        "streams": by_stream,
        "loop_lag_ms": loop_lag,
    }


def _thread_cpu_s() -> dict[str, float]:
    """CPU seconds of this process's threads, summed by kind (the name before any device id)."""
    import threading

    ticks = os.sysconf("SC_CLK_TCK")
    out: dict[str, float] = {}
    for thread in threading.enumerate():
        try:
            stat = Path(f"/proc/self/task/{thread.native_id}/stat").read_text()
        except OSError:
            continue
        fields = stat.rsplit(")", 1)[1].split()
        kind = thread.name.split(" ")[0].split("-GR1")[0]
        out[kind] = out.get(kind, 0.0) + (int(fields[11]) + int(fields[12])) / ticks
    return out


async def _bare_ticks(n: int, duration_s: float) -> float:
    """Anchor: CPU cores of n asyncio tasks that only wake at 20 Hz (absolute deadlines)."""
    import asyncio

    async def tick() -> None:
        loop = asyncio.get_running_loop()
        due = loop.time()
        while True:
            due += 0.05
            await asyncio.sleep(max(0.0, due - loop.time()))

    tasks = [asyncio.create_task(tick()) for _ in range(n)]
    cpu0, t0 = time.process_time(), time.monotonic()
    await asyncio.sleep(duration_s)
    cpu, wall = time.process_time() - cpu0, time.monotonic() - t0
    for task in tasks:
        task.cancel()
    await asyncio.gather(*tasks, return_exceptions=True)
    return cpu / wall


def world_only(n_drones: int, duration_s: float) -> dict:
    """CPU of the world alone (see the module docstring), per thread kind, with its anchor."""
    import asyncio

    import numpy as np

    from services.fleet.demo import default_scenario_path
    from services.sim.world import World
    from shared.devices.emorpho import protocol
    from shared.scenario import build_field, load_scenario

    scenario, base_dir = load_scenario(default_scenario_path())
    world = World(
        scenario, build_field(scenario, base_dir), Path(tempfile.mkdtemp()), n_drones, seed=1
    )
    world.build()

    def fly() -> None:
        for drone in world.drones:
            pilot = drone.autopilot
            pilot.mode, pilot.armed = 4, True  # GUIDED, armed: as the agent leaves them
            pilot.pos_target = np.array([13.0, 13.0, -10.0])  # on the 500 cps contour
            pilot.last_setpoint_s = 1e9  # no guided timeout in this bench
            assert drone.clyc.pty is not None
            device = drone.clyc.pty.device
            device.handle(
                protocol.Request(
                    protocol.CmdType.FPGA_WRITE,
                    protocol.Address.MA_ACTIONS,
                    0,
                    4,
                    (0, 0, protocol.AR2_LM_RUN, 0),
                ),
                time.monotonic_ns(),
            )

    async def run() -> dict:
        anchor = await _bare_ticks(n_drones, 5.0)
        stop = asyncio.Event()
        task = asyncio.create_task(world.run(stop))
        await asyncio.sleep(0.5)
        fly()
        await asyncio.sleep(2.0)
        ticks0 = [d.autopilot.counters["tx_messages"] for d in world.drones]
        cpu0, t0 = _thread_cpu_s(), time.monotonic()
        await asyncio.sleep(duration_s)
        cpu1, wall = _thread_cpu_s(), time.monotonic() - t0
        sent = [
            d.autopilot.counters["tx_messages"] - k
            for d, k in zip(world.drones, ticks0, strict=True)
        ]
        stop.set()
        await task
        by_kind = {k: (v - cpu0.get(k, 0.0)) / wall for k, v in sorted(cpu1.items())}
        total = sum(by_kind.values())
        rate_hz = world.drones[0].autopilot.rate_hz
        per_second = 4 + 4 / rate_hz  # messages per tick: 4 at 20 Hz, 4 more once a second
        return {
            "mode": "world-only",
            "drones": n_drones,
            "wall_s": wall,
            "cpu_cores": total,
            "cpu_cores_per_drone": total / n_drones,
            "cpu_cores_by_thread": by_kind,
            "autopilot_tick_hz_min": min(sent) / wall / per_second,
            "autopilot_tick_hz_expected": rate_hz,
            "anchor_bare_20hz_tasks_cores": anchor,
            "ratio_to_anchor": total / anchor if anchor > 0 else None,
        }

    return asyncio.run(run())


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--drones", type=int)
    parser.add_argument("--duration", type=float)
    parser.add_argument("--scenario", type=Path)
    parser.add_argument(
        "--warmup", type=float, default=20.0, help="seconds of start-up left out of real_time"
    )
    parser.add_argument(
        "--world-only", action="store_true", help="the world alone, in this process (see above)"
    )
    args = parser.parse_args()
    if args.world_only:
        result = world_only(args.drones or 10, args.duration or 20.0)
        print(json.dumps(result) if args.json else json.dumps(result, indent=2))
        return 0
    anchor = anchor_rss_mb()
    out = Path(tempfile.mkdtemp(prefix="radswarm-bench-fleet-"))
    argv = [sys.executable, "-m", "services", "demo", "--out", str(out), "--no-live"]
    argv += ["--http", "127.0.0.1:0"]  # the dashboard on a free port: others may hold 8080
    for flag, value in (("--drones", args.drones), ("--duration", args.duration),
                        ("--scenario", args.scenario)):  # fmt: skip
        if value is not None:
            argv += [flag, str(value)]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    started = time.monotonic()
    demo = subprocess.Popen(argv, cwd=REPO, stdout=subprocess.PIPE, text=True)
    peak: dict[str, float] = {}
    pss_peak: dict[str, float] = {}
    samples: dict[str, list[float]] = {}
    cpu_by_pid: dict[int, tuple[str, float]] = {}
    seen: dict[int, tuple[float, float]] = {}
    steady_after = started + 20.0
    while demo.poll() is None:
        for pid in descendants(demo.pid):
            name, rss = service_name(pid), rss_mb(pid)
            if name is None or rss is None:
                continue
            peak[name] = max(peak.get(name, 0.0), rss)
            pss = pss_mb(pid)
            if pss is not None:
                pss_peak[name] = max(pss_peak.get(name, 0.0), pss)
            used = cpu_s(pid)
            if used is not None:
                cpu_by_pid[pid] = (name, used)
                now = time.monotonic()
                seen[pid] = (seen.get(pid, (now, now))[0], now)
            if time.monotonic() > steady_after:
                samples.setdefault(name, []).append(rss)
        time.sleep(0.5)
    wall = time.monotonic() - started
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    assert demo.stdout is not None
    log = demo.stdout.read()
    metrics_path = out / "metrics.json"
    metrics = json.loads(metrics_path.read_text()) if metrics_path.exists() else {}
    cores = os.cpu_count() or 1
    cpu_by_service: dict[str, float] = {}
    alive_s: dict[str, float] = {}
    for pid, (name, used) in cpu_by_pid.items():
        cpu_by_service[name] = cpu_by_service.get(name, 0.0) + used
        alive_s[name] = max(alive_s.get(name, 0.0), seen[pid][1] - seen[pid][0])
    onboard = {n: v for n, v in peak.items() if "@" in n or n == "router-drone"}
    result = {
        "wall_s": wall,
        "cpu_s": cpu,
        "cores": cores,
        "cpu_cores": cpu / wall,
        "cpu_fraction": cpu / (wall * cores),
        "processes": len(cpu_by_pid),
        "cpu_cores_by_service": {n: v / wall for n, v in sorted(cpu_by_service.items())},
        "cpu_cores_by_service_while_running": {
            n: v / alive_s[n] for n, v in sorted(cpu_by_service.items()) if alive_s[n] > 0
        },
        "rss_mb_peak": dict(sorted(peak.items())),
        "pss_mb_peak": dict(sorted(pss_peak.items())),
        "rss_mb_median_steady": {n: statistics.median(v) for n, v in sorted(samples.items())},
        "onboard_rss_mb_max": max(onboard.values()) if onboard else None,
        "onboard_pss_mb_max": max(
            (v for n, v in pss_peak.items() if "@" in n or n == "router-drone"), default=None
        ),
        "anchor_idle_session_rss_mb": anchor,
        "onboard_rss_ratio_to_anchor": (max(onboard.values()) / anchor) if onboard else None,
        "demo_exit_code": demo.returncode,
        "contour_rel_rmse": metrics.get("contour_rel_rmse"),
        "time_to_contour_s": metrics.get("time_to_contour_s"),
        "fused_lost": metrics.get("fused_lost"),
        "real_time": real_time(out / "mission.mcap", args.warmup)
        if (out / "mission.mcap").exists()
        else {"error": "no mission.mcap"},
        "out": str(out),
    }
    if args.json:
        print(json.dumps(result))
    else:
        print(log)
        print(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
