"""Raw list-mode captures: the `--record` writer and the reader `psd analyze` uses.

Format: the 2048-byte list-mode buffers exactly as read from the device,
concatenated, no header, no padding. Any tool that dumps eMorpho mode-0
buffers produces the same file, and any such file can be analysed.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from shared.devices.emorpho.listmode import BUFFER_BYTES, BUFFER_WORDS, tail_words_plausible


class ListModeRecorder:
    """Appends raw buffers to a capture file, flushing each so a crash loses ≤ 1 buffer."""

    def __init__(self, path: str | os.PathLike[str], append: bool = False) -> None:
        self.path = Path(path)
        self._file = open(self.path, "ab" if append else "wb")  # noqa: SIM115 - owned
        self.buffers = 0

    def write(self, raw: bytes) -> None:
        """Record one buffer; anything but 2048 bytes is refused (ValueError)."""
        if len(raw) != BUFFER_BYTES:
            raise ValueError(f"list-mode buffer is {len(raw)} bytes, expected {BUFFER_BYTES}")
        self._file.write(raw)
        self._file.flush()
        self.buffers += 1

    def close(self) -> None:
        self._file.close()

    def __enter__(self) -> ListModeRecorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class CaptureError(ValueError):
    """The file is not a list-mode capture (or cannot be read); says which and why."""


@dataclass(frozen=True)
class Capture:
    """A capture file mapped read-only: whole buffers plus the size of a partial tail."""

    path: Path
    words: np.ndarray
    """(n_buffers, 1024) little-endian uint16, memory-mapped."""
    trailing_bytes: int

    @property
    def n_buffers(self) -> int:
        return int(self.words.shape[0])

    def chunks(self, buffers_per_chunk: int = 4096) -> Iterator[np.ndarray]:
        """Successive (≤ buffers_per_chunk, 1024) views, in file order."""
        for i in range(0, self.n_buffers, buffers_per_chunk):
            yield self.words[i : i + buffers_per_chunk]


def open_capture(path: str | os.PathLike[str], min_valid_fraction: float = 0.5) -> Capture:
    """Map a capture; CaptureError if unreadable, empty, or not list-mode data.

    A file counts as a capture when it holds at least one whole buffer and at
    least `min_valid_fraction` of its buffers end in a plausible tail word
    (mode 0, 1–340 events). A trailing partial buffer is allowed and reported
    (`trailing_bytes`) so the caller counts it as an error.
    """
    p = Path(path)
    try:
        size = p.stat().st_size
        if not p.is_file():
            raise CaptureError(f"{p}: not a regular file")
    except OSError as exc:
        raise CaptureError(f"{p}: cannot read ({exc.strerror or exc})") from exc
    n = size // BUFFER_BYTES
    if n == 0:
        raise CaptureError(
            f"{p}: {size} bytes is less than one {BUFFER_BYTES}-byte list-mode buffer"
        )
    try:
        words = np.memmap(p, dtype="<u2", mode="r", shape=(n, BUFFER_WORDS))
    except OSError as exc:
        raise CaptureError(f"{p}: cannot map ({exc.strerror or exc})") from exc
    valid = float(np.count_nonzero(tail_words_plausible(words))) / n
    if valid < min_valid_fraction:
        raise CaptureError(
            f"{p}: only {valid:.0%} of {n} buffers end in a valid list-mode tail word "
            f"(mode 0, 1..340 events); not an eMorpho capture"
        )
    return Capture(p, words, size - n * BUFFER_BYTES)
