"""Run a radswarm command with a memory sampler thread: where does a service's memory go?

RSS alone cannot say whether a process grows in its Python heap or in native memory (glibc's
arenas, a library's own allocations). This runs `radswarm ARGS...` in this process and, every
`--period` seconds, appends one JSON line to OUT: RSS and anonymous memory
(`/proc/self/smaps_rollup`), glibc's `mallinfo2` (bytes in use, free in the arenas, mmapped),
the thread count, and with `--frames N` the bytes `tracemalloc` traces; every `--top-every`
samples also the allocation sites that grew most since the first snapshot.

    python tools/memtrace.py OUT.jsonl [--period 5] [--frames 8] -- sensor czt --uas u1 ...

`bench/czt_rss.py --trace OUT.jsonl` runs its service this way. tracemalloc costs CPU and
memory of its own (the RSS is then not the service's); leave `--frames 0` to sample the
allocator only.
"""

from __future__ import annotations

import argparse
import ctypes
import itertools
import json
import sys
import threading
import time
import tracemalloc
from pathlib import Path

from services.cli import main as radswarm_main

MALLINFO2_FIELDS = (
    "arena", "ordblks", "smblks", "hblks", "hblkhd", "usmblks", "fsmblks", "uordblks",
    "fordblks", "keepcost",
)  # fmt: skip


class _Mallinfo2(ctypes.Structure):
    _fields_ = [(name, ctypes.c_size_t) for name in MALLINFO2_FIELDS]


def _smaps_kb() -> dict[str, int]:
    out = {}
    for line in Path("/proc/self/smaps_rollup").read_text().splitlines():
        parts = line.split()
        if len(parts) == 3 and parts[2] == "kB":
            out[parts[0].rstrip(":")] = int(parts[1])
    return out


def _sample(t_s: float, mallinfo2) -> dict[str, object]:
    smaps = _smaps_kb()
    info = mallinfo2()
    record: dict[str, object] = {
        "t_s": round(t_s, 1),
        "rss_kb": smaps.get("Rss"),
        "anonymous_kb": smaps.get("Anonymous"),
        "malloc_in_use_kb": info.uordblks >> 10,
        "malloc_free_kb": info.fordblks >> 10,
        "malloc_arena_kb": info.arena >> 10,
        "malloc_mmapped_kb": info.hblkhd >> 10,
        "threads": threading.active_count(),
    }
    if tracemalloc.is_tracing():
        record["traced_kb"] = tracemalloc.get_traced_memory()[0] >> 10
    return record


def _sampler(out: Path, period_s: float, top_every: int) -> None:
    libc = ctypes.CDLL("libc.so.6")
    libc.mallinfo2.restype = _Mallinfo2
    first: tracemalloc.Snapshot | None = None
    t0 = time.monotonic()
    with out.open("w") as sink:
        for n in itertools.count():
            time.sleep(period_s)
            record = _sample(time.monotonic() - t0, libc.mallinfo2)
            if tracemalloc.is_tracing() and n % top_every == 0:
                snapshot = tracemalloc.take_snapshot().filter_traces(
                    [tracemalloc.Filter(False, tracemalloc.__file__)]
                )
                if first is None:
                    first = snapshot
                else:
                    record["grew_most"] = [
                        {
                            "kb": s.size_diff >> 10,
                            "blocks": s.count_diff,
                            "at": s.traceback.format(),
                        }
                        for s in snapshot.compare_to(first, "traceback")[:5]
                    ]
            sink.write(json.dumps(record) + "\n")
            sink.flush()


def main() -> int:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("out", type=Path, help="JSON lines, one per sample")
    parser.add_argument("--period", type=float, default=5.0, help="seconds between samples")
    parser.add_argument("--frames", type=int, default=0, help="tracemalloc frames (0: off)")
    parser.add_argument("--top-every", type=int, default=60, help="samples between snapshots")
    argv = sys.argv[1:]
    if "--" not in argv:
        parser.error("give the radswarm command after --")
    split = argv.index("--")
    args = parser.parse_args(argv[:split])
    command = argv[split + 1 :]
    if not command:
        parser.error("give the radswarm command after --")
    if args.period <= 0 or args.top_every < 1 or args.frames < 0:
        parser.error("--period > 0, --top-every >= 1 and --frames >= 0")
    if args.frames:
        tracemalloc.start(args.frames)
    threading.Thread(
        target=_sampler, args=(args.out, args.period, args.top_every), daemon=True
    ).start()
    return radswarm_main(command)


if __name__ == "__main__":
    sys.exit(main())
