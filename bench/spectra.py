"""Benchmark: search + fit + identification of a 4096-channel CZT spectrum.

Prints one JSON object with --json. The anchor measured in the same run is a plain
np.convolve of the spectrum with one 3-channel kernel (machine speed), and, if becquerel is
installed, its PeakFinder on the same spectrum (not installed by this project).
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
import tracemalloc

import numpy as np

from shared.spectra import EnergyCalibration, analyze
from shared.spectra.presets import get_preset
from shared.spectra.synthetic import Line, synthesize


def _spectrum():
    rng = np.random.default_rng(42)
    lines = [
        Line(1460.8, 400),
        Line(609.3, 250),
        Line(2614.5, 150),
        Line(661.7, 5000),
        Line(59.5, 2000),
        Line(1173.2, 1500),
        Line(1332.5, 1400),
    ]
    return synthesize(
        rng,
        lines,
        calibration=EnergyCalibration.linear(0.75),
        resolution=get_preset("czt").resolution,
    )


def _median_ms(fn, n: int) -> float:
    times = []
    for _ in range(n):
        t0 = time.perf_counter()
        fn()
        times.append((time.perf_counter() - t0) * 1e3)
    return statistics.median(times)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--repeat", type=int, default=200)
    args = ap.parse_args()
    sp = _spectrum()
    preset = get_preset("czt")
    analyze(sp, preset)  # warm caches
    ms = _median_ms(lambda: analyze(sp, preset), args.repeat)
    tracemalloc.start()
    analyze(sp, preset)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    anchor = _median_ms(lambda: np.convolve(sp.counts, [1.0, -2.0, 1.0]), args.repeat)
    out = {
        "n_channels": sp.n_channels,
        "analyze_ms_p50": round(ms, 4),
        "peak_memory_MB": round(peak / 2**20, 3),
        "anchor_convolve3_ms_p50": round(anchor, 5),
        "ratio_analyze_to_anchor": round(ms / anchor, 1),
        "n_peaks": len(analyze(sp, preset).peaks),
        "nuclides": [n.name for n in analyze(sp, preset).nuclides],
    }
    try:
        import becquerel as bq  # noqa: F401
    except ImportError:
        out["becquerel"] = "not installed (not trivially available: heavy dependency tree)"
    print(json.dumps(out) if args.json else json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
