"""Decoding eMorpho mode-0 list-mode buffers, and skipping every kind of corruption."""

from __future__ import annotations

import numpy as np
import pytest

from shared.devices.emorpho.listmode import (
    BUFFER_BYTES,
    as_buffer_words,
    decode_buffers,
    encode_buffer,
)
from tests.clyc_helpers import MAX_EVENTS, as_bytes, buffer_words


def test_parse_known_buffer() -> None:
    raw = as_bytes(buffer_words([(16 * 100, 1200, 5), (16 * 2560, 14000, 65535), (7, 0, 9)]))
    ev = decode_buffers(raw)
    assert ev.energy.tolist() == [1600, 40960, 7]
    assert ev.short_sum.tolist() == [1200, 14000, 0]
    assert ev.time_raw.tolist() == [5, 65535, 9]
    assert ev.counts.buffers == 1
    assert ev.counts.events == 3
    assert ev.counts.errors == 0


def test_words_after_count_are_ignored() -> None:
    w = buffer_words([(100, 50, 1)])
    w[3:6] = (999, 1, 2)  # stale data beyond the announced count
    ev = decode_buffers(as_bytes(w))
    assert ev.energy.tolist() == [100]


def test_full_buffers_fast_path_matches_general_path() -> None:
    rng = np.random.default_rng(3)
    e = rng.integers(1, 65535, 3 * MAX_EVENTS).astype(np.uint16)
    s = (e * rng.random(e.size)).astype(np.uint16)
    t = rng.integers(0, 65536, e.size).astype(np.uint16)
    full = b"".join(
        encode_buffer(e[i : i + MAX_EVENTS], s[i : i + MAX_EVENTS], t[i : i + MAX_EVENTS])
        for i in range(0, e.size, MAX_EVENTS)
    )
    fast = decode_buffers(full)
    slow = decode_buffers(full + encode_buffer(e[:1], s[:1], t[:1]))  # one partial forces masks
    assert np.array_equal(fast.energy, e)
    assert np.array_equal(fast.short_sum, s)
    assert np.array_equal(fast.time_raw, t)
    assert np.array_equal(slow.energy[:-1], e)
    assert slow.counts.events == e.size + 1


@pytest.mark.parametrize("count", [341, 0x0FFF])
def test_bad_count_word_skips_buffer_and_counts_it(count: int) -> None:
    good = buffer_words([(100, 10, 1)])
    bad = buffer_words([(200, 20, 2)], tail=count)
    ev = decode_buffers(as_bytes(good, bad, good))
    assert ev.energy.tolist() == [100, 100]
    assert ev.counts.bad_count_buffers == 1
    assert ev.counts.errors == 1


def test_mode_1_buffer_is_skipped_and_counted() -> None:
    ev = decode_buffers(as_bytes(buffer_words([(100, 10, 1)], tail=(1 << 15) | 1)))
    assert len(ev) == 0
    assert ev.counts.unsupported_mode_buffers == 1


def test_bad_events_inside_good_buffer_are_skipped_alone() -> None:
    raw = as_bytes(buffer_words([(100, 10, 1), (0, 0, 2), (50, 51, 3), (70, 70, 4)]))
    ev = decode_buffers(raw)
    assert ev.energy.tolist() == [100, 70]  # short_sum == energy (R = 0) is legal
    assert ev.time_raw.tolist() == [1, 4]
    assert ev.counts.zero_energy_events == 1
    assert ev.counts.short_sum_gt_energy_events == 1
    assert ev.counts.triggers == 4
    assert ev.counts.errors == 2


def test_truncated_input_is_refused_not_misparsed() -> None:
    raw = as_bytes(buffer_words([(100, 10, 1)]))
    with pytest.raises(ValueError, match="whole number"):
        as_buffer_words(raw[:-1])
    with pytest.raises(ValueError, match="whole number"):
        decode_buffers(raw + raw[:100])


def test_empty_and_garbage_never_raise() -> None:
    assert len(decode_buffers(b"")) == 0
    rng = np.random.default_rng(0)
    junk = rng.integers(0, 256, 64 * BUFFER_BYTES, dtype=np.uint8).tobytes()
    ev = decode_buffers(junk)
    c = ev.counts
    tails = [
        int.from_bytes(junk[i - 2 : i], "little")
        for i in range(BUFFER_BYTES, len(junk) + 1, BUFFER_BYTES)
    ]
    assert c.buffers == 64
    assert c.bad_count_buffers == sum((t & 0x0FFF) > MAX_EVENTS for t in tails)
    assert c.unsupported_mode_buffers == sum((t & 0x0FFF) <= MAX_EVENTS and t >> 15 for t in tails)
    assert c.triggers == c.events + c.zero_energy_events + c.short_sum_gt_energy_events
    assert np.all(ev.short_sum <= ev.energy) and np.all(ev.energy > 0)


def test_encode_refuses_too_many_events() -> None:
    z = np.zeros(MAX_EVENTS + 1, dtype=np.uint16)
    with pytest.raises(ValueError, match="do not fit"):
        encode_buffer(z, z, z)
