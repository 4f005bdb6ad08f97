"""Speed of `radswarm sim run` on the 150 s, 3-UAS demo scenario against real time.

Measures (medians of --repeat runs, in this process's machine state):
- the simulation loop alone (field, sensors, controller, dynamics), in-process;
- the whole `radswarm sim run cs137_contour --out DIR` process, including Python start-up,
  imports, metrics and the plot;
- the anchor: a bare `python -c pass` start-up, measured in the same run.
`realtime_factor` = simulated seconds / loop wall time (target ≥ 500); `process_wall_s` target
≤ 2 s. Run: python bench/sim_speed.py [--json] [--repeat N]
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def _loop_wall_s() -> tuple[float, float]:
    from services.sim.runner import run
    from shared.scenario import build_field, controller_config, load_scenario

    scenario, base = load_scenario(ROOT / "services/sim/scenarios/cs137_contour.toml")
    field = build_field(scenario, base)
    result = run(scenario, field, controller_config(scenario))
    return result.wall_s, scenario.duration_s


def _process_wall_s(out: Path) -> float:
    exe = Path(sys.executable).with_name("radswarm")
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "services"]
    t0 = time.perf_counter()
    subprocess.run(
        [*cmd, "sim", "run", "cs137_contour", "--out", str(out)],
        check=True,
        capture_output=True,
        cwd=ROOT,
    )
    return time.perf_counter() - t0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    loops, procs, anchors = [], [], []
    duration = 150.0
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(args.repeat):
            wall, duration = _loop_wall_s()
            loops.append(wall)
            procs.append(_process_wall_s(Path(tmp) / f"run{k}"))
            t0 = time.perf_counter()
            subprocess.run([sys.executable, "-c", "pass"], check=True)
            anchors.append(time.perf_counter() - t0)
    loop = statistics.median(loops)
    proc = statistics.median(procs)
    anchor = statistics.median(anchors)
    out = {
        "scenario": "cs137_contour (150 s, 3 UAS, dt 0.05 s, controller 10 Hz)",
        "repeat": args.repeat,
        "loop_wall_s_median": loop,
        "realtime_factor": duration / loop,
        "process_wall_s_median": proc,
        "process_realtime_factor": duration / proc,
        "anchor_python_startup_s_median": anchor,
        "process_over_anchor": proc / anchor,
    }
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        for k, v in out.items():
            print(f"{k}: {v:.4g}" if isinstance(v, float) else f"{k}: {v}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
