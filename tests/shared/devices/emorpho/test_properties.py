"""Property tests: no byte sequence crashes the decoders, and counts always add up."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from shared.devices.emorpho import protocol as p
from shared.devices.emorpho.listmode import BUFFER_BYTES, BUFFER_WORDS, MAX_EVENTS, decode_buffers

_buffer = st.binary(min_size=BUFFER_BYTES, max_size=BUFFER_BYTES)


@settings(max_examples=60, deadline=None)
@given(st.lists(_buffer, min_size=1, max_size=4), st.lists(st.integers(0, 0x8FFF), max_size=4))
def test_any_buffers_decode_with_consistent_counts(buffers: list, tails: list) -> None:
    arr = np.frombuffer(b"".join(buffers), dtype="<u2").reshape(-1, BUFFER_WORDS).copy()
    for i, t in enumerate(tails[: len(buffers)]):
        arr[i, -1] = t  # bias towards plausible tails so events get decoded too
    ev = decode_buffers(arr.tobytes())
    c = ev.counts
    tail = arr[:, -1]
    good = ((tail & 0x0FFF) <= MAX_EVENTS) & ((tail >> 15) == 0)
    assert c.buffers == len(buffers)
    assert c.bad_count_buffers + c.unsupported_mode_buffers == int((~good).sum())
    assert c.triggers == int((tail[good] & 0x0FFF).sum())
    assert c.events == len(ev) == c.triggers - c.zero_energy_events - c.short_sum_gt_energy_events
    assert np.all(ev.energy > 0) and np.all(ev.short_sum <= ev.energy)
    assert len(arr.tobytes()) == len(buffers) * BUFFER_BYTES


@settings(max_examples=60, deadline=None)
@given(
    # without a checksum, noise holding a sync word could start a frame and swallow
    # what follows: the decoder's promise is resynchronisation on headers that are wrong
    st.binary(max_size=64).filter(lambda b: b"\xa5\x5a" not in b),
    st.lists(st.integers(1, 9), min_size=1, max_size=20),
)
def test_request_decoder_survives_noise_and_any_chunking(noise: bytes, cuts: list) -> None:
    good = p.encode_write(p.Address.MA_ACTIONS, 0, [8, 0, 4, 0]) + p.encode_read(2, 0, 16)
    stream = noise + good
    dec = p.RequestDecoder()
    out: list = []
    i = 0
    for cut in cuts * 20:
        out += dec.feed(stream[i : i + cut])
        i += cut
        if i >= len(stream):
            break
    out += dec.feed(stream[i:])
    reqs = [o for o in out if isinstance(o, p.Request)]
    assert reqs == [
        p.Request(p.CmdType.FPGA_WRITE, p.Address.MA_ACTIONS, 0, 4, (8, 0, 4, 0)),
        p.Request(p.CmdType.FPGA_READ, p.Address.MA_RESULTS, 0, 16, ()),
    ]
