"""Chaos numbers: detection and recovery time and measurements lost, per injected fault.

    python bench/chaos.py [--json] [--drones N] [--out DIR] [--no-netns]

Runs the chaos suite's faults (tests/chaos/harness.py) one after the other on one emulated
fleet (`radswarm demo` machinery: every service its own process, 4 drones, two brain
replicas), the same faults in the same order as tests/chaos/test_fleet_faults.py, then —
where root, `ip` and `nft` are available — the network-namespace variant on a 1-drone fleet.
After each fleet has stopped, `lost` counts the fused measurements the drones produced during
each fault that are not in the ground station's recording (mission*.mcap).

Output (`--json`): a JSON list, one object per fault, with at least `fault`, `detect_s`
(fault → first sign of it where it matters), `recover_s` (repair → service again) and `lost`,
plus what else the fault measured (see each function's docstring in the harness). Anchor:
`anchor_start_s`, the median of three fresh interpreters importing zenoh, numpy, scipy and
msgspec on this machine during the run (the floor of any service restart), and
`recover_per_anchor` = `recover_s / anchor_start_s` for the faults that restart a process.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from tests.chaos import harness  # noqa: E402
from tests.chaos.harness import ChaosFleet, FaultResult  # noqa: E402
from tests.chaos.netns import NetnsLink, NetnsUnavailable  # noqa: E402

RESTARTS = ("SIGKILL", "restart")


ANCHOR_IMPORTS = "import zenoh, numpy, scipy.optimize, msgspec"
"""What every service process pays before it does anything."""


def anchor_start_s() -> float:
    """Median wall time of three fresh interpreters importing `ANCHOR_IMPORTS`."""
    times = []
    for _ in range(3):
        t = time.perf_counter()
        subprocess.run(
            [sys.executable, "-c", ANCHOR_IMPORTS],
            cwd=REPO,
            capture_output=True,
            check=True,
        )
        times.append(time.perf_counter() - t)
    return statistics.median(times)


async def fleet_faults(out: Path, drones: int) -> list[FaultResult]:
    fleet = ChaosFleet(out, drones=drones)
    results: list[FaultResult] = []
    uas = fleet.uas
    try:
        await fleet.start()
        await fleet.wait_flying()

        async def run(fault) -> None:  # one fault after the swarm flies again
            await fleet.wait_flying(90)
            result = await fault
            results.append(result)
            print(json.dumps(result.as_json()), file=sys.stderr, flush=True)

        for k, (mode, outage_s) in enumerate(
            [("cut", 3.0), ("fade", 3.0), ("cut", 10.0), ("fade", 10.0)]
        ):
            await run(harness.link_outage(fleet, uas[k % len(uas)], mode, outage_s))
        await run(harness.link_flapping(fleet, uas[0]))
        await run(harness.sensor_replug(fleet, uas[1 % len(uas)], "czt"))
        await run(harness.sensor_replug(fleet, uas[2 % len(uas)], "clyc"))
        await run(harness.rtk_loss(fleet, uas[-1]))
        for service in ("sensor-czt", "sensor-clyc", "fusion", "agent"):
            await run(harness.kill_and_restart(fleet, uas[1 % len(uas)], service))
        await run(harness.router_restart(fleet, f"router-{uas[2 % len(uas)]}"))
        await run(harness.router_restart(fleet, "router-ground"))
        await run(harness.brain_failover(fleet))
        await run(harness.brains_lost(fleet))
        await run(harness.ground_station_restart(fleet))
        await run(harness.drone_lost(fleet, uas[-1]))
        await fleet.wait_flying(90)
    finally:
        await fleet.shutdown()
    harness.account_losses(out, results)
    return results


async def netns_faults(out: Path) -> list[FaultResult]:
    link = NetnsLink()
    try:
        link.up()
    except NetnsUnavailable as why:
        link.down()
        print(f"bench/chaos.py: namespace variant skipped: {why}", file=sys.stderr)
        return []
    fleet = ChaosFleet(out, drones=1, netns=link)
    results: list[FaultResult] = []
    try:
        await fleet.start()
        await fleet.wait_flying(moving=False)
        results.append(await harness.netns_loss(fleet, link, 30, 8.0))
        await fleet.wait_flying(60, moving=False)
        results.append(await harness.netns_fade(fleet, link, 3.0))
        await fleet.wait_flying(60, moving=False)
    finally:
        await fleet.shutdown()
        link.down()
    harness.account_losses(out, results)
    return results


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--json", action="store_true", help="print the JSON list only")
    parser.add_argument("--drones", type=int, default=4, help="drones in the fleet (≥ 2)")
    parser.add_argument("--out", type=Path, help="keep the fleets' logs and products here")
    parser.add_argument("--no-netns", action="store_true", help="skip the namespace variant")
    args = parser.parse_args()
    if args.drones < 2:
        parser.error("--drones must be at least 2 (one is lost on purpose)")
    out = args.out or Path(tempfile.mkdtemp(prefix="radswarm-chaos-"))
    anchor = anchor_start_s()
    results = asyncio.run(fleet_faults(out / "fleet", args.drones))
    if not args.no_netns:
        results += asyncio.run(netns_faults(out / "netns"))
    rows = []
    for r in results:
        row = r.as_json()
        row["anchor_start_s"] = round(anchor, 3)
        if r.recover_s is not None and any(word in r.fault for word in RESTARTS):
            row["recover_per_anchor"] = round(r.recover_s / anchor, 2)
        rows.append(row)
    if args.json:
        print(json.dumps(rows, indent=1))
    else:
        for row in rows:
            print(
                f"{row['fault']:<48} detect {row['detect_s']!s:>6} s  "
                f"recover {row['recover_s']!s:>6} s  lost {row['lost']}"
            )
        print(f"(anchor: a fresh interpreter's service imports take {anchor:.2f} s; logs: {out})")
    return 0 if all(r.lost == 0 for r in results) else 1


if __name__ == "__main__":
    raise SystemExit(main())
