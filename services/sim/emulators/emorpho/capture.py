"""Pure capture generation: events from the CLYC model packed into raw list-mode buffers.

A capture is what `--record` writes and `radswarm psd analyze` reads: 2048-byte
mode-0 buffers, concatenated, nothing else. Used by tests, the benchmark,
`radswarm psd generate`, and (buffer by buffer) the pty emulator.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from services.sim.emulators.emorpho.model import ClycModel, Events, EventSource
from shared.devices.emorpho.listmode import (
    BUFFER_WORDS,
    EVENT_WORDS,
    MAX_EVENTS,
    TAIL_INDEX,
    encode_buffer,
)


def pack_full_buffers(energy: np.ndarray, short_sum: np.ndarray, time_raw: np.ndarray) -> bytes:
    """Pack a multiple of 340 events into full buffers (vectorised)."""
    n = energy.size
    if n % MAX_EVENTS:
        raise ValueError(f"{n} events is not a multiple of {MAX_EVENTS}")
    n_buf = n // MAX_EVENTS
    words = np.zeros((n_buf, BUFFER_WORDS), dtype="<u2")
    ev = words[:, : MAX_EVENTS * EVENT_WORDS].reshape(n_buf, MAX_EVENTS, EVENT_WORDS)
    ev[:, :, 0] = energy.reshape(n_buf, MAX_EVENTS)
    ev[:, :, 1] = short_sum.reshape(n_buf, MAX_EVENTS)
    ev[:, :, 2] = time_raw.reshape(n_buf, MAX_EVENTS)
    words[:, TAIL_INDEX] = MAX_EVENTS
    return words.tobytes()


class ListModePacker:
    """Accumulates events and emits whole buffers; `flush` closes a partial one."""

    def __init__(self) -> None:
        empty = np.empty(0, dtype=np.uint16)
        self._pending = (empty, empty, empty)

    @property
    def pending(self) -> int:
        return int(self._pending[0].size)

    def add(self, energy: np.ndarray, short_sum: np.ndarray, time_raw: np.ndarray) -> bytes:
        """Queue events; return the bytes of every buffer they complete."""
        e, s, t = (
            np.concatenate([p, x])
            for p, x in zip(self._pending, (energy, short_sum, time_raw), strict=True)
        )
        n_full = (e.size // MAX_EVENTS) * MAX_EVENTS
        self._pending = (e[n_full:], s[n_full:], t[n_full:])
        return pack_full_buffers(e[:n_full], s[:n_full], t[:n_full]) if n_full else b""

    def flush(self) -> bytes:
        """Close the partial buffer (if any) and return it."""
        if not self.pending:
            return b""
        e, s, t = self._pending
        empty = np.empty(0, dtype=np.uint16)
        self._pending = (empty, empty, empty)
        return encode_buffer(e, s, t)


@dataclass(frozen=True, slots=True)
class CaptureTruth:
    """What the generator put in, for tests and benchmarks to compare against."""

    events: int
    gammas: int
    neutrons: int
    duration_s: float
    buffers: int


def generate_capture(
    model: ClycModel,
    duration_s: float,
    gamma_cps: float,
    neutron_cps: float,
    seed: int = 0,
    slice_s: float = 1.0,
) -> tuple[bytes, CaptureTruth]:
    """Raw capture bytes for `duration_s` of acquisition, plus the truth.

    Generated slice by slice so memory stays bounded by one slice of events.
    """
    if not duration_s > 0:
        raise ValueError(f"duration_s must be > 0, got {duration_s}")
    rng = np.random.default_rng(seed)
    source = EventSource(model, rng)
    packer = ListModePacker()
    parts: list[bytes] = []
    n_ev = n_n = 0
    t_end_ns = duration_s * 1e9
    t = 0.0
    while t < t_end_ns:
        t = min(t + slice_s * 1e9, t_end_ns)
        ev: Events = source.advance(t, gamma_cps, neutron_cps)
        n_ev += len(ev)
        n_n += int(ev.is_neutron.sum())
        parts.append(packer.add(ev.energy, ev.short_sum, ev.time_raw))
    parts.append(packer.flush())
    data = b"".join(parts)
    truth = CaptureTruth(n_ev, n_ev - n_n, n_n, duration_s, len(data) // (2 * BUFFER_WORDS))
    return data, truth
