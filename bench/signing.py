"""Benchmark: the cost of signing and verifying a swarm command (`shared.signing`).

    python bench/signing.py [--json] [--runs R] [--n N] [--slots K]

* `sign_us`: `sign(command, key)` of a brain's `SwarmCommand` with K slots (ECDSA P-256 over
  its canonical MessagePack), what the brain adds per command (10 Hz).
* `verify_us`: `TrustStore.verify(command, payload, now)` of the encoded signed command, what
  each agent adds per command received, including the canonical re-encoding.
* Anchor, same run, same command: `decode_us`, msgspec decoding the payload into a
  `SwarmCommand` (what every agent already does per command); the ratios are sign / decode and
  verify / decode.
* `payload_bytes` unsigned and signed (the fields `signer` and `sig` on the wire).
Times are medians over R runs of N calls each, in µs per call.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import statistics
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from shared import pki  # noqa: E402
from shared.mesh.codec import Codec, encode  # noqa: E402
from shared.messages import Slot, SwarmCommand  # noqa: E402
from shared.signing import SigningKey, TrustStore, sign  # noqa: E402

RATE_HZ = 10.0


def _per_call_us(fn: Callable[[], object], n: int, runs: int) -> float:
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        times.append((time.perf_counter() - t0) / n * 1e6)
    return statistics.median(times)


def _command(slots: int) -> SwarmCommand:
    t_ns = time.time_ns()
    return SwarmCommand(
        t_ns=t_ns, seq=t_ns // 1_000_000, brain_id="brain", mission_id="m1", mode="contour",
        center_east_m=12.5, center_north_m=-3.25, altitude_m=10.0, vel_east_mps=0.4,
        vel_north_mps=-0.1, heading_rad=1.2, radius_m=2.0, spin_phase_rad=0.7,
        spin_rate_radps=0.2,
        slots=[Slot(f"uas{k}", k, east_m=12.5 + k, north_m=-3.0) for k in range(slots)],
    )  # fmt: skip


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--runs", type=int, default=7)
    parser.add_argument("--n", type=int, default=500)
    parser.add_argument("--slots", type=int, default=3)
    args = parser.parse_args()
    now = dt.datetime.now(dt.UTC)
    with tempfile.TemporaryDirectory() as tmp:
        pki.init_ca(tmp, "bench", now=now)
        pki.issue(tmp, "brain", "brain", now=now)
        key = SigningKey.load(tmp, "brain", "brain", now=now)
        trust = TrustStore.from_pki(tmp, now=now)
    command = _command(args.slots)
    signed = sign(command, key)
    payload = encode(signed)
    decode = Codec(SwarmCommand).decode
    now_ns = time.time_ns()
    assert trust.verify(decode(payload), payload, now_ns) is None
    t_sign = _per_call_us(lambda: sign(command, key), args.n, args.runs)
    t_verify = _per_call_us(lambda: trust.verify(signed, payload, now_ns), args.n, args.runs)
    t_decode = _per_call_us(lambda: decode(payload), args.n * 20, args.runs)
    result = {
        "slots": args.slots,
        "sign_us": t_sign,
        "verify_us": t_verify,
        "anchor": "msgspec decode of the same signed payload into a SwarmCommand",
        "decode_us": t_decode,
        "sign_ratio_vs_anchor": t_sign / t_decode,
        "verify_ratio_vs_anchor": t_verify / t_decode,
        "payload_bytes": {"unsigned": len(encode(command)), "signed": len(payload)},
        "cpu_fraction_at_10_hz": {
            "brain_sign": t_sign * 1e-6 * RATE_HZ,
            "agent_verify": t_verify * 1e-6 * RATE_HZ,
        },
    }
    if args.json:
        print(json.dumps(result))
    else:
        print(
            f"sign {t_sign:.0f} µs, verify {t_verify:.0f} µs per command "
            f"(anchor: decode {t_decode:.2f} µs; ratios {result['sign_ratio_vs_anchor']:.0f}, "
            f"{result['verify_ratio_vs_anchor']:.0f}); payload {len(encode(command))} → "
            f"{len(payload)} bytes; at 10 Hz {t_verify * 1e-3:.2f} ms/s per agent"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
