"""Shared pieces of the fuzz suite: the budget and a byte-mutation strategy.

The budget is small so the whole suite runs in CI in well under a minute; raise it for a long
local run with `RADSWARM_FUZZ_EXAMPLES=5000 pytest tests/fuzz`. Every target also runs under
pytest-timeout, so a hang fails instead of stalling CI.
"""

from __future__ import annotations

import os

from hypothesis import HealthCheck, settings
from hypothesis import strategies as st

EXAMPLES = int(os.environ.get("RADSWARM_FUZZ_EXAMPLES", "120"))
TIMEOUT_S = max(60, EXAMPLES // 10)
"""Per test: generous for the CI budget, scaled for long runs (a hang still fails)."""

fuzz_settings = settings(
    max_examples=EXAMPLES,
    deadline=None,  # no per-example timing on a shared 2-core machine; pytest-timeout guards hangs
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
    derandomize=os.environ.get("RADSWARM_FUZZ_RANDOM") is None,  # reproducible in CI
)


@st.composite
def mutated(draw: st.DrawFn, seed: bytes, max_ops: int = 6) -> bytes:
    """`seed` with a few random edits: byte flips, inserts, deletions, truncation, splices.

    Mutating a valid input reaches the deep paths of a parser that random bytes never get past.
    """
    data = bytearray(seed)
    for _ in range(draw(st.integers(1, max_ops))):
        op = draw(st.sampled_from(["flip", "set", "insert", "delete", "truncate", "splice"]))
        at = draw(st.integers(0, max(len(data) - 1, 0)))
        if op == "flip" and data:
            data[at] ^= 1 << draw(st.integers(0, 7))
        elif op == "set" and data:
            data[at] = draw(st.sampled_from([0x00, 0xFF, 0x7F, 0x80, 0x22, 0x3C, 0x2C, 0x0A]))
        elif op == "insert":
            data[at:at] = draw(st.binary(min_size=1, max_size=16))
        elif op == "delete" and data:
            del data[at : at + draw(st.integers(1, 16))]
        elif op == "truncate":
            del data[at:]
        elif op == "splice" and data:
            length = draw(st.integers(1, 32))
            data[at:at] = data[draw(st.integers(0, len(data) - 1)) :][:length]
    return bytes(data)
