"""Shared builders for the CLYC tests: hand-made buffers and cached generated captures."""

from __future__ import annotations

import functools

import numpy as np

from services.sim.emulators.emorpho.capture import CaptureTruth, generate_capture
from services.sim.emulators.emorpho.model import ClycModel
from shared.devices.emorpho.listmode import BUFFER_WORDS, MAX_EVENTS, TAIL_INDEX


def buffer_words(events: list[tuple[int, int, int]], tail: int | None = None) -> np.ndarray:
    """One buffer as 1024 uint16 words; `tail` overrides the count/mode word."""
    w = np.zeros(BUFFER_WORDS, dtype="<u2")
    for k, (e, s, t) in enumerate(events):
        w[3 * k : 3 * k + 3] = (e, s, t)
    w[TAIL_INDEX] = len(events) if tail is None else tail
    return w


def as_bytes(*buffers: np.ndarray) -> bytes:
    return b"".join(b.tobytes() for b in buffers)


@functools.cache
def capture(
    fom: float = 2.3,
    kev_per_bin: float = 1.25,
    gamma_cps: float = 20000.0,
    neutron_cps: float = 1000.0,
    duration_s: float = 3.0,
    seed: int = 1,
) -> tuple[bytes, CaptureTruth]:
    """A generated capture (cached: several tests share the same data)."""
    model = ClycModel(fom=fom, kev_per_bin=kev_per_bin)
    return generate_capture(model, duration_s, gamma_cps, neutron_cps, seed=seed)


__all__ = ["MAX_EVENTS", "as_bytes", "buffer_words", "capture"]
