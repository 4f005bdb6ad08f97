"""When a drone must leave the formation for its battery: the reserve decision. Pure.

The agent asks `ReserveWatch.update(fraction, reserve, now_ns)` at each battery report (the
autopilot's SYS_STATUS/BATTERY_STATUS, about 1 Hz). A drone returns once the remaining fraction
has stayed below the mission's reserve for `hold_ns`: a battery's voltage (and so a gauge's
estimate) sags under a climb or a gust and recovers, and one low sample must not send a drone
home. An unknown fraction (the autopilot does not report one, -1) never triggers a return.
"""

from __future__ import annotations

from dataclasses import dataclass

DEFAULT_HOLD_NS = 3_000_000_000


def below_reserve(fraction: float, reserve: float) -> bool:
    """A known remaining fraction under the reserve."""
    return 0.0 <= fraction < reserve


@dataclass
class ReserveWatch:
    hold_ns: int = DEFAULT_HOLD_NS
    _below_since_ns: int | None = None

    def update(self, fraction: float, reserve: float, now_ns: int) -> bool:
        """True once `fraction` has been below `reserve` for `hold_ns` without a break."""
        if not below_reserve(fraction, reserve):
            self._below_since_ns = None
            return False
        if self._below_since_ns is None:
            self._below_since_ns = now_ns
        return now_ns - self._below_since_ns >= self.hold_ns


def reserve_reason(fraction: float, reserve: float) -> str:
    """What the operator reads: why this drone went home."""
    return f"battery {fraction * 100:.0f} % below the mission's reserve {reserve * 100:.0f} %"
