"""The emulated eMorpho's register file and list-mode engine, driven by a fake clock."""

from __future__ import annotations

import numpy as np
import pytest

from services.sim.emulators.emorpho.capture import ListModePacker, pack_full_buffers
from services.sim.emulators.emorpho.device import EmulatedEmorpho
from services.sim.emulators.emorpho.model import ClycModel, EventSource
from shared.devices.emorpho import protocol as p
from shared.devices.emorpho.listmode import BUFFER_BYTES, MAX_EVENTS, decode_buffers

S = 1_000_000_000


def _call(dev: EmulatedEmorpho, raw: bytes, now_ns: int) -> tuple[p.ReplyHeader, bytes]:
    (req,) = p.RequestDecoder().feed(raw)
    reply = dev.handle(req, now_ns)
    return p.decode_reply_header(reply[: p.HEADER_BYTES]), reply[p.HEADER_BYTES :]


def _start(dev: EmulatedEmorpho, now_ns: int) -> None:
    ar = [p.AR0_CLEAR_LIST_MODE | p.AR0_CLEAR_STATISTICS, 0, p.AR2_LM_RUN, 0]
    head, _ = _call(dev, p.encode_write(p.Address.MA_ACTIONS, 0, ar), now_ns)
    assert head.status == p.Status.OK


def _drain(dev: EmulatedEmorpho, now_ns: int) -> list[bytes]:
    out = []
    while True:
        head, body = _call(dev, p.encode_read(p.Address.MA_RESULTS, p.RR_STATUS, 1), now_ns)
        if not int.from_bytes(body, "little") & p.RR2_LM_DONE:
            return out
        head, body = _call(dev, p.encode_read(p.Address.MA_LISTMODE, 0, 1024), now_ns)
        assert head.count == 1024
        out.append(body)


def test_rates_set_at_run_time_shape_the_stream() -> None:
    dev = EmulatedEmorpho(seed=3)
    dev.set_rates(5000.0, 500.0)
    _start(dev, 0)
    first = _drain(dev, 2 * S)
    dev.set_rates(0.0, 0.0)
    quiet = _drain(dev, 3 * S)
    dev.set_rates(20000.0, 0.0)
    busy = _drain(dev, 4 * S)
    n_first = len(decode_buffers(b"".join(first)))
    n_quiet = len(decode_buffers(b"".join(quiet)))
    n_busy = len(decode_buffers(b"".join(busy)))
    assert n_first == pytest.approx(2 * 5500 / (1 + 5500 * 3e-6), rel=0.05)
    assert n_quiet <= MAX_EVENTS  # at most the partial buffer left from before
    assert n_busy == pytest.approx(20000 / (1 + 20000 * 3e-6), rel=0.05)


def test_partial_buffer_closes_after_max_age() -> None:
    dev = EmulatedEmorpho(seed=1, max_buffer_age_ns=200_000_000)
    dev.set_rates(100.0, 0.0)
    _start(dev, 0)
    bufs = _drain(dev, S)
    assert bufs, "slow rates must still deliver buffers"
    assert all(len(decode_buffers(b)) < MAX_EVENTS for b in bufs)


def test_registers_statistics_and_errors() -> None:
    dev = EmulatedEmorpho(serial="SN-42")
    head, body = _call(dev, p.encode_read(p.Address.MA_INFO, 0, 16), 0)
    words = tuple(int.from_bytes(body[i : i + 2], "little") for i in range(0, 32, 2))
    assert p.words_to_serial(words) == "SN-42"
    assert p.words_to_u32(words, p.INFO_GAIN_WORD // 2) == 1_250_000
    ctrl = list(range(16))
    head, _ = _call(dev, p.encode_write(p.Address.MA_CONTROLS, 0, ctrl), 0)
    assert head.status == p.Status.OK
    head, body = _call(dev, p.encode_read(p.Address.MA_CONTROLS, 0, 16), 0)
    assert body == np.arange(16, dtype="<u2").tobytes()
    head, _ = _call(dev, p.encode_write(p.Address.MA_RESULTS, 0, [1]), 0)
    assert head.status == p.Status.READ_ONLY
    head, _ = _call(dev, p.encode_read(p.Address.MA_CONTROLS, 10, 10), 0)
    assert head.status == p.Status.BAD_RANGE
    head, _ = _call(dev, p.encode_read(0x33, 0, 1), 0)
    assert head.status == p.Status.BAD_ADDRESS
    assert dev.errors == 3


def test_statistics_count_running_time_and_events() -> None:
    dev = EmulatedEmorpho(seed=2)
    dev.set_rates(3000.0, 0.0)
    _start(dev, 10 * S)
    bufs = _drain(dev, 12 * S)
    _, body = _call(dev, p.encode_read(p.Address.MA_STATISTICS, 0, 32), 12 * S)
    words = tuple(int.from_bytes(body[i : i + 2], "little") for i in range(0, 64, 2))
    unit_s = 65536 * 25e-9
    assert p.words_to_u32(words, 0) * unit_s == pytest.approx(2.0, abs=unit_s)
    assert p.words_to_u32(words, 1) >= len(decode_buffers(b"".join(bufs)))


def test_event_source_dead_time_and_clock() -> None:
    model = ClycModel(dead_time_ns=3000)
    src = EventSource(model, np.random.default_rng(0))
    ev = src.advance(0.5e9, 50000.0, 5000.0)
    gaps = np.diff(ev.t_ns)
    assert gaps.min() >= 3000
    assert len(ev) == pytest.approx(0.5 * 55000 / (1 + 55000 * 3e-6), rel=0.03)
    assert np.array_equal(ev.time_raw, (np.floor(ev.t_ns / 25).astype(np.int64) & 0xFFFF))
    assert ev.is_neutron.mean() == pytest.approx(5000 / 55000, abs=0.01)
    assert np.all(ev.short_sum <= ev.energy) and np.all(ev.energy > 0)


def test_packer_emits_whole_buffers_and_flushes_rest() -> None:
    packer = ListModePacker()
    e = np.arange(1, 801, dtype=np.uint16)
    out = packer.add(e, e // 2, e)
    assert len(out) == 2 * BUFFER_BYTES and packer.pending == 800 - 2 * MAX_EVENTS
    rest = packer.flush()
    assert len(rest) == BUFFER_BYTES and packer.pending == 0
    assert decode_buffers(out + rest).energy.tolist() == e.tolist()
    with pytest.raises(ValueError):
        pack_full_buffers(e[:10], e[:10], e[:10])
