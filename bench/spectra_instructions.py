"""Benchmark: instructions per call of the spectrum analysis, counted by valgrind.

`python bench/spectra_instructions.py --json` prints one JSON object. Wall and CPU times on
a shared, loaded machine move by tens of per cent within minutes; instruction counts do
not. Each stage runs on the benchmark spectrum of `bench/spectra.py` (Cs-137 and Co-60 on
K/U/Th, 4096 CZT channels) in a fresh interpreter under `valgrind --tool=callgrind`, once
with N1 and once with N2 calls after a warm-up call; the difference of the two totals over
N2 − N1 is the count per call, free of the interpreter's start-up. Stages: `analyze` (with
the CZT preset), `identify` (on the spectrum's fitted peaks, as `analyze` calls it) and the
anchor of `bench/spectra.py` (100 small numpy operations on spectrum-sized arrays), with
the ratios to it. OPENBLAS_NUM_THREADS=1 for counts that do not depend on thread
scheduling. Needs valgrind on PATH.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

STAGES = ("analyze", "identify", "anchor")
_COLLECTED = re.compile(r"Collected\s*:\s*(\d+)")


def _stage_fn(stage: str):
    """The call to count for ``stage``, warmed up once."""
    from shared.spectra import analyze
    from shared.spectra.analysis import band_plan_for
    from shared.spectra.fit import cumulative, fit_peaks_cum
    from shared.spectra.identify import identify
    from shared.spectra.search import search_channels, search_floor
    from shared.spectra.synthetic import reference_czt_spectrum

    sp, preset = reference_czt_spectrum()
    if stage == "analyze":
        fn = lambda: analyze(sp, preset)  # noqa: E731
    elif stage == "identify":
        cal, res, counts = sp.calibration, preset.resolution, sp.counts
        plan = band_plan_for(sp.n_channels, cal, res)
        floor = search_floor(counts, plan.fwhm_ch)
        cand = search_channels(counts, plan.fwhm_ch, floor=floor, plan=plan)
        cum = cumulative(counts)
        peaks = fit_peaks_cum(counts, cum, cand, cal, min_significance=3.5, free_width=False)
        e_min = max(20.0, float(cal.energy(float(floor))))
        fn = lambda: identify(  # noqa: E731
            peaks, counts, cal, res, preset, energy_min_keV=e_min, cumulative_counts=cum
        )
    else:
        path = Path(__file__).with_name("spectra.py")
        spec = importlib.util.spec_from_file_location("bench_spectra", path)
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        fn = lambda: module._anchor_ops(sp.counts)  # noqa: E731
    fn()
    return fn


def _child(stage: str, calls: int) -> None:
    fn = _stage_fn(stage)
    for _ in range(calls):
        fn()


def _count(stage: str, calls: int) -> int:
    """Instructions of a fresh interpreter running ``calls`` calls of ``stage``."""
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
    cmd = [
        "valgrind",
        "--tool=callgrind",
        "--callgrind-out-file=/dev/null",
        sys.executable,
        __file__,
        "--child",
        stage,
        str(calls),
    ]
    done = subprocess.run(cmd, env=env, capture_output=True, text=True, check=False)
    found = _COLLECTED.findall(done.stderr)
    if done.returncode != 0 or not found:
        raise SystemExit(f"{' '.join(cmd)}: exit {done.returncode}\n{done.stderr[-2000:]}")
    return int(found[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--calls", type=int, nargs=2, default=(50, 150), metavar=("N1", "N2"))
    ap.add_argument("--child", nargs=2, metavar=("STAGE", "CALLS"), help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        stage, calls = args.child
        if stage not in STAGES:
            raise SystemExit(f"--child: unknown stage {stage!r}")
        _child(stage, int(calls))
        return
    n1, n2 = args.calls
    if not 0 <= n1 < n2:
        raise SystemExit(f"--calls: need 0 <= N1 < N2, got {n1} {n2}")
    if shutil.which("valgrind") is None:
        raise SystemExit("valgrind not found on PATH")
    per_call = {s: (_count(s, n2) - _count(s, n1)) / (n2 - n1) for s in STAGES}
    out = {f"{s}_instructions_per_call": round(v) for s, v in per_call.items()}
    out["ratio_analyze_to_anchor"] = round(per_call["analyze"] / per_call["anchor"], 2)
    out["ratio_identify_to_anchor"] = round(per_call["identify"] / per_call["anchor"], 2)
    out["calls"] = [n1, n2]
    print(json.dumps(out) if args.json else json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
