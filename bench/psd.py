"""Benchmark: CLYC list-mode decode + PSD + classification throughput on one core.

    /work/venv/bin/python bench/psd.py [--json] [--events N] [--runs R]

Measures `classify_chunk` (decode 1024-word buffers, unwrap the 16-bit clock,
compute R = tail/total, classify n/γ with a fitted model, histogram the gammas)
over chunks of 4096 buffers, and the whole two-pass `analyze` (which also builds
the PSD histogram and fits the model). Anchor, measured in the same run over the
same bytes: one plain numpy pass (sum of every uint16 word per chunk), i.e. what
merely touching the data costs. Reported numbers are medians over the runs.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time

import numpy as np

from services.sensor_clyc.analysis import analyze, classify_chunk
from services.sim.emulators.emorpho.capture import generate_capture
from services.sim.emulators.emorpho.model import ClycModel
from shared.devices.emorpho.listmode import BUFFER_WORDS, MAX_EVENTS, decode_buffers
from shared.devices.emorpho.psd import PsdHistogram, estimate
from shared.devices.emorpho.timeline import TimelineUnwrapper

TARGET_EVENTS_PER_S = 10e6
CHUNK_BUFFERS = 4096


def _capture(n_events: int) -> np.ndarray:
    """(n, 1024) buffers: ~1 M generated events, tiled up to n_events."""
    base, _ = generate_capture(ClycModel(), 45.0, 20000.0, 2000.0, seed=7)
    words = np.frombuffer(base, dtype="<u2").reshape(-1, BUFFER_WORDS)
    words = words[: words.shape[0] - 1]  # drop the partial last buffer: all full
    reps = max(1, -(-n_events // (words.shape[0] * MAX_EVENTS)))
    return np.ascontiguousarray(np.tile(words, (reps, 1)))


def _chunks(words: np.ndarray) -> list[np.ndarray]:
    return [words[i : i + CHUNK_BUFFERS] for i in range(0, words.shape[0], CHUNK_BUFFERS)]


def _time(fn, runs: int) -> float:
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--events", type=int, default=10_000_000)
    parser.add_argument("--runs", type=int, default=5)
    args = parser.parse_args(argv)

    words = _capture(args.events)
    chunks = _chunks(words)
    n_events = words.shape[0] * MAX_EVENTS
    hist = PsdHistogram()
    ev = decode_buffers(chunks[0])
    hist.add(ev.energy, ev.short_sum)
    est = estimate(hist)
    if est.boundary is None:
        print("benchmark data gave no PSD model", file=sys.stderr)
        return 1

    def ours() -> None:
        tl = TimelineUnwrapper()
        for c in chunks:
            classify_chunk(c, est, tl)

    def anchor() -> None:
        for c in chunks:
            c.sum(dtype=np.uint64)

    def full() -> None:
        analyze(lambda: chunks)

    ours()  # warm caches and allocator
    t_ours = _time(ours, args.runs)
    t_anchor = _time(anchor, args.runs)
    t_full = _time(full, max(1, args.runs // 2))
    result = {
        "events": n_events,
        "buffers": int(words.shape[0]),
        "runs": args.runs,
        "events_per_s": n_events / t_ours,
        "anchor": "numpy sum of every uint16 word, same chunks",
        "anchor_events_per_s": n_events / t_anchor,
        "ratio_time_vs_anchor": t_ours / t_anchor,
        "analyze_two_pass_events_per_s": n_events / t_full,
        "target_events_per_s": TARGET_EVENTS_PER_S,
        "meets_target": n_events / t_ours >= TARGET_EVENTS_PER_S,
        "median_s": {"classify": t_ours, "anchor": t_anchor, "analyze": t_full},
    }
    if args.json:
        print(json.dumps(result))
    else:
        print(
            f"decode+PSD+classify: {result['events_per_s'] / 1e6:.1f} M events/s "
            f"({n_events} events, median of {args.runs}); anchor (numpy word sum) "
            f"{result['anchor_events_per_s'] / 1e6:.1f} M events/s; time ratio "
            f"{result['ratio_time_vs_anchor']:.1f}x; two-pass analyze "
            f"{result['analyze_two_pass_events_per_s'] / 1e6:.1f} M events/s"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
