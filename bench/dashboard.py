"""Dashboard benchmark: the cost of the live view for a 10-drone fleet, in the station's loop.

A `DashboardState` is filled as after several minutes of a 10-drone mission: full trails,
4096-channel spectra, peaks and PSD for 20 sensors, a few thousand heat-map cells. Measured:

- feed: µs per `on_message` over one second's message mix of the fleet (20 Hz fixes, 10 Hz
  count batches and fused measurements per sensor), against the anchor `Recording.add` of the
  same messages (what the station already does with every one of them);
- push: ms to build and encode the snapshot the WebSocket sends, against the anchor stdlib
  `json.dumps` of the same snapshot; and the share of one core it takes at 5 Hz;
- with `--browser` (needs /usr/bin/chromium and playwright): the page served by a real
  `DashboardServer` with that state, in headless Chromium: ms to update the table and texts,
  to redraw all 20 spectra, to redraw the map, against the anchor `JSON.parse` of the snapshot
  in the same page; and the share of the 200 ms between pushes an update takes.

    python bench/dashboard.py [--json] [--repeat N] [--browser]
"""

from __future__ import annotations

import argparse
import asyncio
import json
import statistics
import sys
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import msgspec

from services.ground_station.dashboard.server import DashboardServer
from services.ground_station.dashboard.state import DashboardState
from services.ground_station.recording import Recording
from shared import keys
from tests.dashboard import fixtures as fx

N_DRONES = 10
T0, S = fx.T0_NS, fx.S


def second_of_messages(t_s: int) -> list[tuple[str, object]]:
    """One second of the fleet's streams that the dashboard sees."""
    out: list[tuple[str, object]] = []
    for k in range(N_DRONES):
        uas = f"uas{k}"
        for i in range(20):
            angle = (t_s * 20 + i) * 0.01 + k
            out.append(fx.fix(uas, 20 * (1 + angle % 3), 20 * (angle % 2), seq=t_s * 20 + i))
        for i in range(10):
            for sensor in (f"czt-GR1A-{k:04d}", f"clyc-EMO-{k:04d}"):
                out.append(fx.counts(uas, sensor, 300.0 + i))
                out.append(fx.fused(uas, sensor, k + i * 0.7, t_s * 0.3, 30 + i, t_s * 10 + i))
    return out


def filled_state(seconds: int) -> DashboardState:
    state = DashboardState(fx.FLEET)
    state.on_message(keys.mission(fx.FLEET), fx.mission(), T0)
    for k in range(N_DRONES):
        uas = f"uas{k}"
        state.on_liveliness(keys.uas_alive(fx.FLEET, uas), True, T0)
        for sensor in (f"czt-GR1A-{k:04d}", f"clyc-EMO-{k:04d}"):
            state.on_liveliness(keys.sensor_token(fx.FLEET, uas, sensor), True, T0)
            state.on_message(*fx.spectrum(uas, sensor), T0)
            state.on_message(*fx.peaks(uas, sensor), T0)
            state.on_message(*fx.psd(uas, sensor), T0)
    for t_s in range(seconds):
        for key, message in second_of_messages(t_s):
            state.on_message(key, message, T0 + t_s * S)  # type: ignore[arg-type]
    for key, message in fx.swarm():
        state.on_message(key, message, T0)
    return state


def median_s(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


BROWSER_JS = """(n) => {
  const saved = JSON.stringify(state);
  const median = (fn) => {
    const ts = [];
    for (let i = 0; i < n; i++) {
      const t = performance.now();
      fn();
      ts.push(performance.now() - t);
    }
    ts.sort((a, b) => a - b);
    return ts[ts.length >> 1];
  };
  const parse = median(() => JSON.parse(saved));
  const spectra = median(() => { spectrumDrawn.clear(); render(); });
  const table = median(() => render());
  const map = median(() => drawMap());
  return {anchor_json_parse_ms: parse, update_ms: table, spectra_redraw_ms: spectra,
          map_redraw_ms: map, update_and_map_share_of_200ms: (table + map) / 200,
          ratio_update_and_map_to_parse: (table + map) / parse};
}"""


def browser_timings(state: DashboardState, repeat: int) -> dict[str, float]:
    """The page's own costs for this state, in headless Debian Chromium."""
    from playwright.sync_api import sync_playwright

    ready, holder = threading.Event(), {}

    async def serve() -> None:
        server = DashboardServer(state, Path("."), "127.0.0.1", 0, clock_ns=lambda: T0)
        holder["url"] = await server.start()
        ready.set()
        await asyncio.Event().wait()

    threading.Thread(target=lambda: asyncio.run(serve()), daemon=True).start()
    ready.wait(30)
    args = ["--no-sandbox", "--disable-gpu", "--disable-background-networking",
            "--disable-component-update", "--disable-sync"]  # fmt: skip
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path="/usr/bin/chromium", args=args)
        page = browser.new_page(viewport={"width": 1600, "height": 1100})
        page.goto(holder["url"])
        page.wait_for_function("state !== null", timeout=60_000)
        timings = page.evaluate(BROWSER_JS, repeat)
        browser.close()
    return timings


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--repeat", type=int, default=25)
    parser.add_argument("--seconds", type=int, default=180, help="mission seconds to pre-fill")
    parser.add_argument("--browser", action="store_true", help="also time the page in Chromium")
    args = parser.parse_args()

    state = filled_state(args.seconds)
    server = DashboardServer(state, Path("."), "127.0.0.1", 0, clock_ns=lambda: T0)
    batch = second_of_messages(args.seconds)

    def feed() -> None:
        for key, message in batch:
            state.on_message(key, message, T0)  # type: ignore[arg-type]

    def record() -> None:
        recording = Recording()
        for _, message in batch:
            recording.add(message)  # type: ignore[arg-type]

    feed_s, record_s = median_s(feed, args.repeat), median_s(record, args.repeat)
    push_s = median_s(lambda: server._encode(T0), args.repeat)
    snapshot = state.snapshot(T0)
    stdlib_s = median_s(lambda: json.dumps(state.snapshot(T0)), args.repeat)
    result = {
        "drones": N_DRONES,
        "messages_per_s": len(batch),
        "feed_us_per_message": feed_s / len(batch) * 1e6,
        "anchor_recording_add_us_per_message": record_s / len(batch) * 1e6,
        "feed_ratio": feed_s / record_s,
        "push_ms": push_s * 1e3,
        "anchor_stdlib_json_push_ms": stdlib_s * 1e3,
        "push_ratio": push_s / stdlib_s,
        "snapshot_bytes": len(msgspec.json.encode(snapshot)),
        "core_share_at_5hz": push_s * 5 + feed_s,
        "heat_cells": len(snapshot["heat_map"]["cells"]),
        "median_of": args.repeat,
    }
    if args.browser:
        result["browser"] = browser_timings(state, args.repeat)
    if args.json:
        print(json.dumps(result))
    else:
        browser = result.pop("browser", {})
        for name, value in {**result, **browser}.items():
            print(f"{name:40s} {value:.4g}" if isinstance(value, float) else f"{name:40s} {value}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
