"""Clocks as injected dependencies: logic never reads a global clock, so tests drive time.

A `Clock` gives integer ns. `SystemClock` is the companion computer's wall clock (on a drone,
disciplined to GPS by chrony/PPS when available, otherwise free-running: the navigation sources
measure its offset to the autopilot/GPS time and say so in every fix). `ManualClock` is moved by
tests; `OffsetClock` models a companion clock that is off by a fixed amount and drifts.
"""

from __future__ import annotations

import time
from typing import Protocol


class Clock(Protocol):
    """Anything that tells the time in integer ns (wall-clock epoch, or any fixed epoch)."""

    def time_ns(self) -> int: ...


class SystemClock:
    """The host's wall clock (`time.time_ns`)."""

    def time_ns(self) -> int:
        return time.time_ns()


class MonotonicClock:
    """The host's monotonic clock: for durations and boot-relative time, never for timestamps."""

    def time_ns(self) -> int:
        return time.monotonic_ns()


class ManualClock:
    """A clock that only moves when told: deterministic tests."""

    def __init__(self, t_ns: int = 0) -> None:
        self._t_ns = int(t_ns)

    def time_ns(self) -> int:
        return self._t_ns

    def set(self, t_ns: int) -> None:
        self._t_ns = int(t_ns)

    def advance(self, dt_ns: int) -> None:
        self._t_ns += int(dt_ns)


class OffsetClock:
    """`base` shifted by `offset_ns` and drifting by `drift_ppm`: a companion clock that is off."""

    def __init__(self, base: Clock, offset_ns: int, drift_ppm: float = 0.0) -> None:
        self._base = base
        self._offset_ns = int(offset_ns)
        self._drift = drift_ppm * 1e-6
        self._t0_ns = base.time_ns()

    def time_ns(self) -> int:
        t = self._base.time_ns()
        return t + self._offset_ns + round((t - self._t0_ns) * self._drift)
