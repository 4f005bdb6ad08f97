"""Vectorised decoding of eMorpho list-mode buffers (mode 0), no I/O.

A buffer is 1024 little-endian uint16 words (Bridgeport's fpga_list_mode).
Word 1023 is the tail: bit 15 = mode, bits 0–11 = number of events (≤ 340).
In mode 0, event k occupies words 3k, 3k+1, 3k+2 = (energy, short_sum, time):
energy = 16 × MCA bin, short_sum on the same scale, time in ADC clocks
(25 ns at 40 MHz) modulo 2¹⁶.

Decoding works on many buffers at once through an (n, 1024) view of the bytes,
because per-event Python costs ~1 µs and the target is ≥ 10 M events/s.

Corrupt input never raises: a buffer whose tail word is impossible (count > 340)
or whose mode this decoder does not handle (mode 1 carries no short sum, so no
PSD) is skipped whole; an event with zero energy or short_sum > energy is
skipped alone. Every skip is counted in `DecodeCounts`.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields

import numpy as np

BUFFER_WORDS = 1024
BUFFER_BYTES = 2 * BUFFER_WORDS
MAX_EVENTS = 340
EVENT_WORDS = 3
TAIL_INDEX = BUFFER_WORDS - 1
COUNT_MASK = 0x0FFF
MODE_BIT = 15
ENERGY_PER_BIN = 16
"""Energy words carry 4 extra bits: MCA bin = energy // 16."""
MCA_BINS = 4096


@dataclass(slots=True)
class DecodeCounts:
    """What a decode saw and skipped; add them up across chunks with `+=`."""

    buffers: int = 0
    events: int = 0
    triggers: int = 0
    """Events announced by the tail words of good buffers (valid + corrupt)."""
    bad_count_buffers: int = 0
    unsupported_mode_buffers: int = 0
    truncated_buffers: int = 0
    zero_energy_events: int = 0
    short_sum_gt_energy_events: int = 0

    def __iadd__(self, other: DecodeCounts) -> DecodeCounts:
        for f in fields(self):
            setattr(self, f.name, getattr(self, f.name) + getattr(other, f.name))
        return self

    @property
    def errors(self) -> int:
        """Corrupt buffers and events skipped, all kinds together."""
        return (
            self.bad_count_buffers
            + self.unsupported_mode_buffers
            + self.truncated_buffers
            + self.zero_energy_events
            + self.short_sum_gt_energy_events
        )

    def error_dict(self) -> dict[str, int]:
        """The error counters by kind, for reports."""
        return {
            "bad_count_buffers": self.bad_count_buffers,
            "unsupported_mode_buffers": self.unsupported_mode_buffers,
            "truncated_buffers": self.truncated_buffers,
            "zero_energy_events": self.zero_energy_events,
            "short_sum_gt_energy_events": self.short_sum_gt_energy_events,
        }


@dataclass(slots=True)
class DecodedEvents:
    """Valid events in arrival order: raw energy, short-sum and time words."""

    energy: np.ndarray
    short_sum: np.ndarray
    time_raw: np.ndarray
    counts: DecodeCounts = field(default_factory=DecodeCounts)

    def __len__(self) -> int:
        return int(self.energy.size)


def as_buffer_words(data: bytes | bytearray | memoryview | np.ndarray) -> np.ndarray:
    """View whole buffers of `data` as an (n, 1024) uint16 array without copying.

    Raises ValueError when `data` is not a whole number of buffers; callers that
    read files split off a trailing partial buffer first (and count it).
    """
    if isinstance(data, np.ndarray):
        words = data
        if words.dtype != np.dtype("<u2"):
            raise ValueError(f"buffer array dtype {words.dtype}, expected little-endian uint16")
        if words.ndim == 1:
            if words.size % BUFFER_WORDS:
                raise ValueError(f"{words.size} words is not a whole number of buffers")
            words = words.reshape(-1, BUFFER_WORDS)
        if words.ndim != 2 or words.shape[1] != BUFFER_WORDS:
            raise ValueError(f"buffer array shape {words.shape}, expected (n, {BUFFER_WORDS})")
        return words
    if len(data) % BUFFER_BYTES:
        raise ValueError(f"{len(data)} bytes is not a whole number of {BUFFER_BYTES}-byte buffers")
    return np.frombuffer(data, dtype="<u2").reshape(-1, BUFFER_WORDS)


def tail_words_plausible(words: np.ndarray) -> np.ndarray:
    """Per buffer: does the tail word announce a mode-0 buffer with 1–340 events?

    Used to tell captures from other files; a run of zero bytes (count 0) does not
    look like recorded list mode, since the driver records only filled buffers.
    """
    tail = words[:, TAIL_INDEX]
    count = tail & COUNT_MASK
    return (count >= 1) & (count <= MAX_EVENTS) & ((tail >> MODE_BIT) == 0)


def decode_buffers(data: bytes | bytearray | memoryview | np.ndarray) -> DecodedEvents:
    """Decode whole list-mode buffers into valid events plus skip counts."""
    words = as_buffer_words(data)
    counts = DecodeCounts(buffers=int(words.shape[0]))
    if words.shape[0] == 0:
        empty = np.empty(0, dtype=np.uint16)
        return DecodedEvents(empty, empty.copy(), empty.copy(), counts)
    tail = words[:, TAIL_INDEX]
    n_ev = tail & COUNT_MASK
    mode = tail >> MODE_BIT
    bad_count = n_ev > MAX_EVENTS
    unsupported = ~bad_count & (mode != 0)
    counts.bad_count_buffers = int(np.count_nonzero(bad_count))
    counts.unsupported_mode_buffers = int(np.count_nonzero(unsupported))
    good = ~(bad_count | unsupported)
    body = words[:, : MAX_EVENTS * EVENT_WORDS]
    if good.all() and bool((n_ev == MAX_EVENTS).all()):
        # Fast path (the common case at any useful rate): every buffer full.
        ev = body.reshape(-1, EVENT_WORDS)
    else:
        g_body = body[good].reshape(-1, MAX_EVENTS, EVENT_WORDS)
        present = np.arange(MAX_EVENTS, dtype=np.uint16) < n_ev[good][:, None]
        ev = g_body[present]
    energy = ev[:, 0]
    short_sum = ev[:, 1]
    time_raw = ev[:, 2]
    counts.triggers = int(energy.size)
    zero = energy == 0
    over = short_sum > energy
    n_zero = int(np.count_nonzero(zero))
    n_over = int(np.count_nonzero(over & ~zero))
    if n_zero or n_over:
        keep = ~(zero | over)
        energy, short_sum, time_raw = energy[keep], short_sum[keep], time_raw[keep]
    counts.zero_energy_events = n_zero
    counts.short_sum_gt_energy_events = n_over
    counts.events = int(energy.size)
    return DecodedEvents(energy, short_sum, time_raw, counts)


def encode_buffer(
    energy: np.ndarray, short_sum: np.ndarray, time_raw: np.ndarray, mode: int = 0
) -> bytes:
    """Pack ≤ 340 events into one 2048-byte mode-0 buffer (emulator and tests)."""
    n = int(np.asarray(energy).size)
    if n > MAX_EVENTS:
        raise ValueError(f"{n} events do not fit in one buffer (max {MAX_EVENTS})")
    words = np.zeros(BUFFER_WORDS, dtype="<u2")
    ev = words[: MAX_EVENTS * EVENT_WORDS].reshape(MAX_EVENTS, EVENT_WORDS)
    ev[:n, 0] = energy
    ev[:n, 1] = short_sum
    ev[:n, 2] = time_raw
    words[TAIL_INDEX] = (int(mode) << MODE_BIT) | n
    return words.tobytes()
