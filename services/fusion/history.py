"""Selector parameters of the fused-history queryable: parsed and validated, pure.

The fusion service answers queries on `rs/{f}/uas/{u}/fused` from its store:

    rs/f/uas/u/fused?seq_lo=100;seq_hi=200    seq 100..199 (half-open), in seq order
    rs/f/uas/u/fused?seq_lo=100               from seq 100 on
    rs/f/uas/u/fused?seq_hi=200               the oldest stored up to seq 199
    rs/f/uas/u/fused?last                     the newest measurement (no reply when empty)
    rs/f/uas/u/fused                          the oldest stored ones

At most `MAX_REPLIES` measurements per query (the oldest of the range first): a consumer
pages by asking again from its last seq + 1. Why capped: one query must not stall the drone's
event loop or flood the radio link; 1000 rows read in ≈ 3 ms (bench/fusion.py).
Parameters starting with `_` are Zenoh's own (e.g. `_time`) and ignored; any other unknown
parameter, a non-integer or negative seq, `seq_lo > seq_hi`, or `last` combined with a range is
an error, answered with `reply_err` naming the parameter.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

MAX_REPLIES = 1000
SEQ_MAX = 2**63 - 1


class HistoryParamError(ValueError):
    """A bad selector parameter; the message names it and says what is accepted."""


@dataclass(frozen=True, slots=True)
class HistoryRequest:
    """A validated history query: `last`, or the half-open range [seq_lo, seq_hi)."""

    seq_lo: int = 0
    seq_hi: int = SEQ_MAX
    last: bool = False


def _seq(params: Mapping[str, str], name: str, default: int) -> int:
    text = params.get(name)
    if text is None:
        return default
    if not text.isdigit():
        raise HistoryParamError(f"{name}={text!r}: expected a non-negative integer seq")
    value = int(text)
    if value > SEQ_MAX:
        raise HistoryParamError(f"{name}={text}: above the largest seq 2**63-1")
    return value


def parse_history(params: Mapping[str, str]) -> HistoryRequest:
    """The request the selector parameters ask for; `HistoryParamError` when they are bad."""
    unknown = sorted(k for k in params if k not in ("seq_lo", "seq_hi", "last"))
    unknown = [k for k in unknown if not k.startswith("_")]
    if unknown:
        raise HistoryParamError(
            f"unknown selector parameter {unknown[0]!r}: use seq_lo=N;seq_hi=M (half-open) or last"
        )
    if "last" in params:
        if params["last"] not in ("", "true"):
            raise HistoryParamError(f"last={params['last']!r}: 'last' takes no value")
        if "seq_lo" in params or "seq_hi" in params:
            raise HistoryParamError("'last' cannot be combined with seq_lo/seq_hi")
        return HistoryRequest(last=True)
    lo = _seq(params, "seq_lo", 0)
    hi = _seq(params, "seq_hi", SEQ_MAX)
    if lo > hi:
        raise HistoryParamError(f"seq_lo={lo} is above seq_hi={hi}")
    return HistoryRequest(seq_lo=lo, seq_hi=hi)


def capped_range(request: HistoryRequest, last_seq: int | None) -> tuple[int, int] | None:
    """The store range [lo, hi) to read for `request`, or None when nothing can match.

    The store itself returns at most `MAX_REPLIES` rows from `lo` (it skips missing seqs), so
    the range is only bounded here for `last`.
    """
    if last_seq is None:
        return None
    if request.last:
        return last_seq, last_seq + 1
    if request.seq_lo > last_seq or request.seq_lo >= request.seq_hi:
        return None
    return request.seq_lo, request.seq_hi
