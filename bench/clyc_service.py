"""Benchmark: CPU cost of the CLYC service's data path per count window, on one core.

    /work/venv/bin/python bench/clyc_service.py [--json] [--runs R] [--seconds S]

Feeds a generated capture to `ClycPipeline.add_chunk` in 0.1 s chunks (decode, classify,
gamma spectrum, window close; the PSD re-estimates as the tracker decides) at two rates, and
times the sliding-window peak analysis (`shared.spectra.analyze`, CLYC preset) on 30 s of
gamma spectrum. Anchor, measured in the same run on the same chunks: `decode_buffers` alone,
the least any consumer of the bytes pays. Reported: medians over the runs, per window, and
the share of one core the service's data path takes at 10 windows/s.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time

from services.sensor_clyc.driver import Statistics
from services.sensor_clyc.pipeline import ClycPipeline, PipelineConfig
from services.sim.emulators.emorpho.capture import generate_capture
from services.sim.emulators.emorpho.model import ClycModel
from shared.devices.emorpho.listmode import BUFFER_BYTES, decode_buffers
from shared.spectra import analyze

WINDOW_S = 0.1
UNIT_S = 65536 * 25e-9


def _chunks(gamma_cps: float, neutron_cps: float, seconds: float) -> list[list[bytes]]:
    data, _ = generate_capture(ClycModel(), seconds, gamma_cps, neutron_cps, seed=3)
    buffers = [data[i : i + BUFFER_BYTES] for i in range(0, len(data), BUFFER_BYTES)]
    per = max(1, round(len(buffers) * WINDOW_S / seconds))  # accepted events, after dead time
    return [buffers[i : i + per] for i in range(0, len(buffers), per)]


def _pipeline() -> ClycPipeline:
    config = PipelineConfig(window_s=WINDOW_S, spectrum_period_s=5.0, peaks_window_s=30.0)
    return ClycPipeline(
        config,
        uas_id="u1",
        sensor_id="clyc-bench",
        device_gain_keV_per_bin=1.25,
        baseline=Statistics(0.0, 0.0, 0, 0),
        t0_ns=0,
    )


def _run_pipeline(chunks: list[list[bytes]]) -> tuple[float, ClycPipeline]:
    pl = _pipeline()
    units = 61
    t0 = time.perf_counter()
    for i, chunk in enumerate(chunks):
        pl.add_chunk(chunk, Statistics((i + 1) * units * UNIT_S, 0.0, 0, 0), i)
    return (time.perf_counter() - t0) / len(chunks), pl


def _run_anchor(chunks: list[list[bytes]]) -> float:
    joined = [b"".join(c) for c in chunks]
    t0 = time.perf_counter()
    for raw in joined:
        decode_buffers(raw)
    return (time.perf_counter() - t0) / len(chunks)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--seconds", type=float, default=30.0, help="capture length per rate")
    args = parser.parse_args(argv)
    out: dict[str, object] = {"window_s": WINDOW_S, "runs": args.runs, "rates": []}
    last: ClycPipeline | None = None
    for gamma_cps, neutron_cps in ((20_000.0, 1_000.0), (200_000.0, 10_000.0)):
        chunks = _chunks(gamma_cps, neutron_cps, args.seconds)
        per_window, anchor = [], []
        for _ in range(args.runs):
            t, last = _run_pipeline(chunks)
            per_window.append(t)
            anchor.append(_run_anchor(chunks))
        med, med_anchor = statistics.median(per_window), statistics.median(anchor)
        out["rates"].append(  # type: ignore[union-attr]
            {
                "gamma_cps": gamma_cps,
                "neutron_cps": neutron_cps,
                "windows": len(chunks),
                "pipeline_ms_per_window": round(med * 1e3, 3),
                "anchor_decode_ms_per_window": round(med_anchor * 1e3, 3),
                "ratio_to_anchor": round(med / med_anchor, 1),
                "core_share_at_10_hz": round(med / WINDOW_S, 4),
            }
        )
    assert last is not None
    spectrum = last.peaks_input()
    assert spectrum is not None
    times = []
    for _ in range(args.runs):
        t0 = time.perf_counter()
        analyze(spectrum, "clyc")
        times.append(time.perf_counter() - t0)
    out["peaks_analyze_ms"] = round(statistics.median(times) * 1e3, 2)
    if args.json:
        print(json.dumps(out))
    else:
        for r in out["rates"]:  # type: ignore[union-attr]
            print(
                f"{r['gamma_cps']:>9.0f} γ/s: {r['pipeline_ms_per_window']:.2f} ms/window "
                f"(decode alone {r['anchor_decode_ms_per_window']:.3f} ms, "
                f"×{r['ratio_to_anchor']}), {100 * r['core_share_at_10_hz']:.1f} % of a core"
            )
        print(f"peak analysis of the 30 s window: {out['peaks_analyze_ms']} ms")
    return 0


if __name__ == "__main__":
    sys.exit(main())
