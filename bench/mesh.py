"""Mesh benchmark: raw zenoh-python against radswarm's typed pub/sub, in one run.

Two processes talk through a Python router (this process): first raw zenoh-python (bytes in
callbacks) as the anchor, then radswarm's typed path as services use it (msgspec encode; the
payload queued by the Zenoh callback, decoded and validated by the subscriber's async iterator
on the service's uvloop event loop). Measures throughput (messages received per second by the
sink) and ping-pong round trip time, with a 266-byte CountBatch as the message. Raw and typed
runs alternate (throughput run by run, round trips ping by ping) so both see the same load.

    python bench/mesh.py [--json] [--messages N] [--pings N] [--repeats N]
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import statistics
import subprocess
import sys
import threading
import time
from pathlib import Path

import msgspec
import zenoh

from shared.mesh.codec import encode
from shared.mesh.profiles import client_config, router_locators, test_router_config
from shared.mesh.runtime import ServiceIdentity, ServiceRuntime, run_event_loop
from shared.messages import CountBatch

REPO = Path(__file__).resolve().parents[1]
DATA_KEY = "bench/data"
PING_KEY = "bench/ping/{kind}"
PONG_KEY = "bench/pong/{kind}"
END_SEQ = 2**62


def sample_message(seq: int) -> CountBatch:
    return CountBatch(
        t_ns=time.time_ns(),
        seq=seq,
        uas_id="uas1",
        sensor_id="czt-GR1A12345",
        duration_ns=100_000_000,
        live_time_s=0.0987,
        gross_counts=812,
        gross_rate_cps=8226.9,
    )


# --- child roles ---------------------------------------------------------------------------


def raw_sink(endpoint: str) -> None:
    session = zenoh.open(client_config(endpoint))
    state = {"n": 0, "first": 0.0, "last": 0.0}

    def on_sample(sample: zenoh.Sample) -> None:
        payload = sample.payload.to_bytes()
        now = time.perf_counter()
        if state["n"] == 0:
            state["first"] = now
        state["n"] += 1
        state["last"] = now
        del payload

    sub = session.declare_subscriber(DATA_KEY, on_sample)
    print("ready", flush=True)
    sys.stdin.read()  # the coordinator closes stdin once the source is done
    _report(state["n"], state["last"] - state["first"])
    sub.undeclare()
    session.close()


def _report(count: int, elapsed_s: float) -> None:
    print(json.dumps({"received": count, "elapsed_s": elapsed_s}), flush=True)


def raw_source(endpoint: str, count: int) -> None:
    session = zenoh.open(client_config(endpoint))
    # DROP, like radswarm's publishers: both paths run with the production setting.
    pub = session.declare_publisher(DATA_KEY, congestion_control=zenoh.CongestionControl.DROP)
    payload = encode(sample_message(0))
    time.sleep(0.5)
    for _ in range(count):
        pub.put(payload)
    time.sleep(0.5)
    pub.undeclare()
    session.close()


def raw_echo(endpoint: str) -> None:
    session = zenoh.open(client_config(endpoint))
    pub = session.declare_publisher(PONG_KEY.format(kind="raw"), express=True)
    sub = session.declare_subscriber(
        PING_KEY.format(kind="raw"), lambda s: pub.put(s.payload.to_bytes())
    )
    print("ready", flush=True)
    sys.stdin.read()
    sub.undeclare()
    pub.undeclare()
    session.close()


async def typed_sink(endpoint: str) -> None:
    runtime = _runtime(endpoint, "sink")
    subscription = runtime.subscribe(DATA_KEY, CountBatch, maxsize=1 << 20)
    print("ready", flush=True)
    times: list[float] = []

    async def consume() -> None:
        async for _ in subscription:
            times.append(time.perf_counter())

    consumer = asyncio.create_task(consume())
    await asyncio.to_thread(sys.stdin.read)  # closed by the coordinator once the source is done
    while subscription.pending():
        await asyncio.sleep(0.01)
    consumer.cancel()
    _report(len(times), times[-1] - times[0] if times else 0.0)
    runtime.close()


async def typed_source(endpoint: str, count: int) -> None:
    runtime = _runtime(endpoint, "source")
    publisher = runtime.publisher(DATA_KEY, CountBatch)
    await asyncio.sleep(0.5)
    template = sample_message(0)
    for _ in range(count):
        publisher.put(_with_seq(template, publisher.next_seq()))
    await asyncio.sleep(0.5)
    runtime.close()


def _with_seq(message: CountBatch, seq: int) -> CountBatch:
    return msgspec.structs.replace(message, seq=seq)


async def typed_echo(endpoint: str) -> None:
    runtime = _runtime(endpoint, "echo")
    subscription = runtime.subscribe(PING_KEY.format(kind="typed"), CountBatch)
    publisher = runtime.publisher(PONG_KEY.format(kind="typed"), CountBatch)
    print("ready", flush=True)

    async def echo() -> None:
        async for received in subscription:
            publisher.put(received.message)

    echoing = asyncio.create_task(echo())
    await asyncio.to_thread(sys.stdin.read)  # closed by the coordinator after the last ping
    echoing.cancel()
    runtime.close()


def _runtime(endpoint: str, name: str) -> ServiceRuntime:
    session = zenoh.open(client_config(endpoint))
    return ServiceRuntime(ServiceIdentity(name, "bench", "u1"), session, asyncio.get_running_loop())


# --- the coordinator -----------------------------------------------------------------------


def _spawn(*args: str) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, str(Path(__file__).resolve()), "--role", *args],
        cwd=REPO,
        env={**os.environ, "PYTHONPATH": str(REPO)},
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )


def _wait_ready(process: subprocess.Popen[str]) -> None:
    assert process.stdout is not None
    line = process.stdout.readline().strip()
    if line != "ready":
        raise RuntimeError(f"bench child failed to start: {line!r}")


def throughput(endpoint: str, kind: str, count: int) -> float:
    sink = _spawn(f"{kind}-sink", endpoint)
    _wait_ready(sink)
    source = _spawn(f"{kind}-source", endpoint, str(count))
    source.wait(timeout=120)
    assert sink.stdin is not None and sink.stdout is not None
    sink.stdin.close()
    result = json.loads(sink.stdout.readline())
    sink.wait(timeout=30)
    return result["received"] / max(result["elapsed_s"], 1e-9)


def round_trips(endpoint: str, pings: int) -> dict[str, list[float]]:
    """Ping-pong from this process to a raw and a typed echo peer, alternating ping by ping,
    so that both see the same load (on a busy machine, two runs one after the other differ by
    more than the typed path adds)."""
    kinds = ("raw", "typed")
    echoes = [_spawn(f"{kind}-echo", endpoint) for kind in kinds]
    for echo in echoes:
        _wait_ready(echo)
    session = zenoh.open(client_config(endpoint))
    arrived: list[float] = []
    event = threading.Event()

    def on_pong(sample: zenoh.Sample) -> None:
        sample.payload.to_bytes()
        arrived.append(time.perf_counter())
        event.set()

    subs = [session.declare_subscriber(PONG_KEY.format(kind=k), on_pong) for k in kinds]
    pubs = {k: session.declare_publisher(PING_KEY.format(kind=k), express=True) for k in kinds}
    time.sleep(0.5)
    rtts: dict[str, list[float]] = {kind: [] for kind in kinds}
    for seq in range(2 * (pings + 50)):
        kind = kinds[seq % 2]
        event.clear()
        start = time.perf_counter()
        pubs[kind].put(encode(sample_message(seq)))
        if event.wait(2.0) and seq >= 100:  # the first 50 of each warm up
            rtts[kind].append(arrived[-1] - start)
        time.sleep(0.0005)
    for sub in subs:
        sub.undeclare()
    for pub in pubs.values():
        pub.undeclare()
    session.close()
    for echo in echoes:
        assert echo.stdin is not None
        echo.stdin.close()
        try:
            echo.wait(timeout=5)
        except subprocess.TimeoutExpired:
            echo.kill()
            echo.wait()
    return rtts


def _percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(q * len(ordered)))]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--messages", type=int, default=100_000)
    parser.add_argument("--pings", type=int, default=2000)
    parser.add_argument("--repeats", type=int, default=3, help="throughput runs; median kept")
    parser.add_argument("--role", nargs="+", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.role:
        return _run_role(args.role)
    router = zenoh.open(test_router_config())
    endpoint = router_locators(router)[0]
    try:
        raw: list[float] = []
        typed: list[float] = []
        for _ in range(args.repeats):  # interleaved, so that both see the same load
            raw.append(throughput(endpoint, "raw", args.messages))
            typed.append(throughput(endpoint, "typed", args.messages))
        rtts = round_trips(endpoint, args.pings)
        raw_rtt, typed_rtt = rtts["raw"], rtts["typed"]
    finally:
        router.close()
    result = {
        "message_bytes": len(encode(sample_message(0))),
        "raw_msgs_per_s": statistics.median(raw),
        "typed_msgs_per_s": statistics.median(typed),
        "throughput_ratio": statistics.median(typed) / statistics.median(raw),
        "raw_rtt_p50_us": _percentile(raw_rtt, 0.5) * 1e6,
        "raw_rtt_p99_us": _percentile(raw_rtt, 0.99) * 1e6,
        "typed_rtt_p50_us": _percentile(typed_rtt, 0.5) * 1e6,
        "typed_rtt_p99_us": _percentile(typed_rtt, 0.99) * 1e6,
    }
    result["rtt_p50_added_us"] = result["typed_rtt_p50_us"] - result["raw_rtt_p50_us"]
    result["targets_met"] = result["throughput_ratio"] >= 0.5 and result["rtt_p50_added_us"] <= 150
    if args.json:
        print(json.dumps(result))
    else:
        for name, value in result.items():
            print(
                f"{name:>20}: {value:.1f}" if isinstance(value, float) else f"{name:>20}: {value}"
            )
    return 0


def _run_role(role: list[str]) -> int:
    name, endpoint, *rest = role
    if name == "raw-sink":
        raw_sink(endpoint)
    elif name == "raw-source":
        raw_source(endpoint, int(rest[0]))
    elif name == "raw-echo":
        raw_echo(endpoint)
    elif name == "typed-sink":
        run_event_loop(typed_sink(endpoint))
    elif name == "typed-source":
        run_event_loop(typed_source(endpoint, int(rest[0])))
    elif name == "typed-echo":
        run_event_loop(typed_echo(endpoint))
    else:
        raise SystemExit(f"unknown role {name}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
