"""Where each nuclide's net photopeak counts peak, from a fleet run's `mission.mcap`.

    python tools/nuclide_peaks.py OUT_DIR [--scenario FILE] [--cell-m 4] [--json]

Reads the recorded CZT fused measurements (net counts per ROI) and peak reports of a
`radswarm demo` run, and prints per ROI the cell (default 4 m squares) with the highest net rate
(total net counts / total live time of the windows in it, cells with ≥ 5 windows), its
±1σ, and — with `--scenario` — the distance from that cell's centre to each true source.
Also prints which nuclides the drones' onboard identification reported, and by whom.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections import defaultdict
from pathlib import Path

from mcap.reader import make_reader

MIN_WINDOWS = 5
"""A cell counts with at least this many count windows (0.5 s at 10 Hz)."""


def read_run(mcap_path: Path) -> tuple[list[dict], dict[str, set[str]]]:
    """CZT fused measurements (as dicts) and {nuclide: drones that identified it}."""
    fused: list[dict] = []
    found: dict[str, set[str]] = defaultdict(set)
    with mcap_path.open("rb") as handle:
        for _, channel, message in make_reader(handle).iter_messages():
            topic = channel.topic
            if topic.endswith("/fused"):
                data = json.loads(message.data)
                if str(data.get("sensor_id", "")).startswith("czt"):
                    fused.append(data)
            elif topic.endswith("/peaks") and "/czt-" in topic:
                data = json.loads(message.data)
                for nuclide in data.get("nuclides", []):
                    found[nuclide["name"]].add(data["uas_id"])
    return fused, found


def roi_peaks(fused: list[dict], cell_m: float) -> dict[str, dict]:
    """Per ROI name: the cell of highest net rate, with its σ and the cell count."""
    cells: dict[str, dict[tuple[int, int], list[float]]] = defaultdict(
        lambda: defaultdict(lambda: [0.0, 0.0, 0.0, 0])
    )
    for m in fused:
        if m.get("fix") not in ("rtk_fixed", "rtk_float") or m.get("stale"):
            continue
        key = (math.floor(m["east_m"] / cell_m), math.floor(m["north_m"] / cell_m))
        for roi in m.get("rois", []):
            acc = cells[roi["name"]][key]
            acc[0] += roi.get("net_counts", 0.0)
            acc[1] += roi.get("net_var", 0.0)
            acc[2] += m["live_time_s"]
            acc[3] += 1
    out = {}
    for name, by_cell in cells.items():
        usable = {k: v for k, v in by_cell.items() if v[3] >= MIN_WINDOWS and v[2] > 0}
        if not usable:
            continue
        best = max(usable, key=lambda k: usable[k][0] / usable[k][2])
        net, var, live, _ = usable[best]
        out[name] = {
            "east_m": (best[0] + 0.5) * cell_m,
            "north_m": (best[1] + 0.5) * cell_m,
            "net_rate_cps": net / live,
            "net_rate_sigma_cps": math.sqrt(var) / live,
            "cells": len(usable),
            "_cells": usable,
        }
    return out


def rate_near(peak: dict, point: tuple[float, float], cell_m: float) -> float | None:
    """The ROI's net rate in the usable cell whose centre is nearest `point`."""
    cells = peak["_cells"]
    if not cells:
        return None

    def distance(k: tuple[int, int]) -> float:
        return math.hypot((k[0] + 0.5) * cell_m - point[0], (k[1] + 0.5) * cell_m - point[1])

    key = min(cells, key=distance)
    net, _, live, _ = cells[key]
    return round(net / live, 1)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("out_dir", type=Path)
    parser.add_argument("--scenario", type=Path)
    parser.add_argument("--cell-m", type=float, default=4.0)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    path = args.out_dir / "mission.mcap"
    if not path.is_file():
        print(f"nuclide_peaks: no {path}", file=sys.stderr)
        return 2
    if not args.cell_m > 0:
        print("nuclide_peaks: --cell-m must be > 0", file=sys.stderr)
        return 2
    fused, found = read_run(path)
    peaks = roi_peaks(fused, args.cell_m)
    sources = []
    if args.scenario is not None:
        sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
        from shared.scenario import ScenarioError, load_scenario

        try:
            scenario, _ = load_scenario(args.scenario)
        except ScenarioError as error:
            print(f"nuclide_peaks: {error}", file=sys.stderr)
            return 2
        sources = [(s.nuclide, s.position_m) for s in scenario.field.sources]
    for peak in peaks.values():
        peak["distance_to_sources_m"] = {
            f"{nuc}@{pos[0]:g},{pos[1]:g}": round(
                math.hypot(peak["east_m"] - pos[0], peak["north_m"] - pos[1]), 2
            )
            for nuc, pos in sources
        }
        peak["net_rate_at_sources_cps"] = {
            f"{nuc}@{pos[0]:g},{pos[1]:g}": rate_near(peak, pos, args.cell_m)
            for nuc, pos in sources
        }
        del peak["_cells"]
    result = {
        "fused_czt": len(fused),
        "identified": {k: sorted(v) for k, v in sorted(found.items())},
        "roi_peaks": peaks,
    }
    if args.json:
        print(json.dumps(result, indent=2))
        return 0
    print(f"{len(fused)} CZT fused measurements; identified: {result['identified']}")
    for name, p in sorted(peaks.items()):
        print(
            f"{name:>10}: net peak {p['net_rate_cps']:8.1f} ± {p['net_rate_sigma_cps']:.1f} cps at "
            f"({p['east_m']:.1f}, {p['north_m']:.1f}) m over {p['cells']} cells; "
            f"to sources {p['distance_to_sources_m']}; rate at sources "
            f"{p['net_rate_at_sources_cps']}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
