"""Benchmark: how long `radswarm demo` takes to start, secure (the default) and `--insecure`.

    python bench/demo_startup.py [--json] [--runs R] [--drones N]

Per run, from the moment the demo process is spawned:

* `ready_s`: until it prints "drones up" (every process started, every router up);
* `first_fused_s`: until the first fused measurement of any drone arrives at an observer on the
  ground router (secure runs observe with the demo's own read-only `view-live` certificate);
* `first_command_s`: until the first swarm command arrives there.

Then the demo is stopped with SIGINT (as Ctrl-C). Runs alternate secure and insecure so that
the machine's load drifts over both alike. The anchor is the insecure run of the same round
(the plain mesh, the demo's default before it was secure); `ratio_vs_anchor` is secure /
insecure of the medians.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import signal
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

import zenoh  # noqa: E402

from shared.mesh.profiles import client_config  # noqa: E402
from shared.mesh.secure import secure_client_config  # noqa: E402

FLEET = "demo"
TIMEOUT_S = 180.0


def _ground_endpoint(out: Path, deadline: float) -> str:
    log = out / "logs" / "router-ground.log"
    while time.monotonic() < deadline:
        if log.exists():
            for line in log.read_text().splitlines():
                record = json.loads(line)
                if record.get("msg") == "router up":
                    return str(record["listen"][0])
        time.sleep(0.02)
    raise TimeoutError("the ground router did not come up")


def one_run(secure: bool, drones: int) -> dict[str, float]:
    out = Path(tempfile.mkdtemp(prefix="radswarm-bench-startup-"))
    argv = [sys.executable, "-m", "services", "demo", "--out", str(out), "--no-live",
            "--http", "off", "--duration", "60", "--drones", str(drones)]  # fmt: skip
    if not secure:
        argv.append("--insecure")
    started = time.monotonic()
    demo = subprocess.Popen(argv, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    times: dict[str, float] = {}
    done = threading.Event()

    def read_stdout() -> None:
        assert demo.stdout is not None
        for line in demo.stdout:
            if b"drones up" in line and "ready_s" not in times:
                times["ready_s"] = time.monotonic() - started

    reader = threading.Thread(target=read_stdout, daemon=True)
    reader.start()
    deadline = started + TIMEOUT_S
    session = None
    try:
        endpoint = _ground_endpoint(out, deadline)
        if secure:
            now = dt.datetime.now(dt.UTC)
            config = secure_client_config(out / "run" / "pki", "view", "live", endpoint, now=now)
        else:
            config = client_config(endpoint)
        session = zenoh.open(config)

        def first(name: str) -> Callable[[zenoh.Sample], None]:
            def on_sample(_sample: zenoh.Sample) -> None:
                if name not in times:
                    times[name] = time.monotonic() - started
                if "first_fused_s" in times and "first_command_s" in times:
                    done.set()

            return on_sample

        subs = [
            session.declare_subscriber(f"rs/{FLEET}/uas/*/fused", first("first_fused_s")),
            session.declare_subscriber(f"rs/{FLEET}/swarm/cmd", first("first_command_s")),
        ]
        if not done.wait(max(0.0, deadline - time.monotonic())):
            raise TimeoutError(f"no fused measurement and command within {TIMEOUT_S} s")
        for sub in subs:
            sub.undeclare()
    finally:
        if session is not None:
            session.close()
        demo.send_signal(signal.SIGINT)
        try:
            demo.wait(120)
        except subprocess.TimeoutExpired:
            demo.kill()
            demo.wait()
    reader.join(5)
    return times


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--drones", type=int, default=3)
    args = parser.parse_args()
    runs: dict[str, list[dict[str, float]]] = {"secure": [], "insecure": []}
    for _ in range(args.runs):
        runs["insecure"].append(one_run(False, args.drones))
        runs["secure"].append(one_run(True, args.drones))
    metrics = ("ready_s", "first_fused_s", "first_command_s")
    medians = {
        mode: {m: statistics.median(r[m] for r in results) for m in metrics}
        for mode, results in runs.items()
    }
    result = {
        "drones": args.drones,
        "runs": args.runs,
        "anchor": "the same demo with --insecure (plain tcp, nothing signed), alternating runs",
        "median_s": medians,
        "ratio_vs_anchor": {m: medians["secure"][m] / medians["insecure"][m] for m in metrics},
        "all_runs": runs,
    }
    if args.json:
        print(json.dumps(result))
    else:
        for m in metrics:
            print(
                f"{m}: secure {medians['secure'][m]:.1f} s, insecure {medians['insecure'][m]:.1f} s"
                f" (ratio {result['ratio_vs_anchor'][m]:.2f})"
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
