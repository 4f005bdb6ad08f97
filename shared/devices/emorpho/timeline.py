"""Event timeline from 16-bit list-mode clocks: rollover unwrap, duration, live time.

The eMorpho stamps mode-0 events with the ADC clock (25 ns) modulo 2¹⁶, so the
stamp rolls over every 1.6384 ms. Unwrapping assumes consecutive events are less
than one rollover apart; at a total rate λ the chance that a gap hides a
rollover is e^(−λT) (T = 1.6384 ms): 0.6 % at 3 kcps, 20 % at 1 kcps. Those hidden
rollovers are invisible event by event, but not statistically: for Poisson
arrivals the observed gaps follow an exponential folded modulo T, whose maximum
likelihood rate depends on the mean folded gap only. `TimelineUnwrapper` keeps
that mean, and `duration_clocks` adds the expected number of hidden rollovers
(n_gaps / (e^(λT) − 1)) back. The correction assumes a constant rate over the
capture; the live service can use the device's real-time counter instead.

Live time (non-paralysable model): after each recorded trigger the digitiser is
dead for τ (the pulse integration / hold-off time), so live = real − N·τ and the
incident rate is N / live. Accepted gaps are then τ + Exp(λ), so τ is taken out
of each gap before the folded-rate fit.
"""

from __future__ import annotations

import math

import numpy as np

CLOCK_NS = 25
"""One ADC clock at the eMorpho's 40 MHz sampling rate."""
ROLLOVER_CLOCKS = 1 << 16
DEFAULT_DEAD_TIME_NS = 3000
"""Default dead time per event: 120 clocks, the emulator's CLYC integration time."""


class TimelineUnwrapper:
    """Turns successive chunks of raw 16-bit stamps into one monotonic clock count.

    State carries across calls (chunks, buffers, reads), so a rollover between
    the last event of one buffer and the first of the next is handled like any
    other. Absolute clocks count from the first event ever seen.
    """

    def __init__(self, dead_time_clocks: int = DEFAULT_DEAD_TIME_NS // CLOCK_NS) -> None:
        if not 0 <= dead_time_clocks < ROLLOVER_CLOCKS:
            raise ValueError(f"dead time {dead_time_clocks} clocks outside 0..{ROLLOVER_CLOCKS}")
        self.dead_time_clocks = int(dead_time_clocks)
        self._last_raw: int | None = None
        self._last_abs = 0
        self.n_gaps = 0
        self.sum_gaps = 0
        """Σ raw (folded) gaps in clocks = span of the unwrapped timeline."""
        self._sum_live_gaps = 0
        """Σ ((gap − τ) mod T): the folded post-dead-time gaps, for the rate fit."""
        self._sum_live_sq = 0.0
        """Σ (((gap − τ) mod T)/T)², for the fit's standard error."""

    def unwrap(self, time_raw: np.ndarray) -> np.ndarray:
        """Absolute clock counts (int64) for `time_raw` (uint16), continuing the timeline."""
        t = np.asarray(time_raw).astype(np.int64)
        if t.size == 0:
            return t
        first_chunk = self._last_raw is None
        prev = t[0] if first_chunk else self._last_raw
        gaps = np.diff(t, prepend=prev) & (ROLLOVER_CLOCKS - 1)
        absolute = np.cumsum(gaps)
        absolute += self._last_abs
        n = t.size - 1 if first_chunk else t.size
        total = int(absolute[-1] - self._last_abs)
        self.n_gaps += n
        self.sum_gaps += total
        if n:
            real_gaps = gaps[1:] if first_chunk else gaps
            live = (real_gaps - self.dead_time_clocks) & (ROLLOVER_CLOCKS - 1)
            self._sum_live_gaps += int(live.sum())
            q = live * (1.0 / ROLLOVER_CLOCKS)
            self._sum_live_sq += float(np.dot(q, q))
        self._last_raw = int(t[-1])
        self._last_abs = int(absolute[-1])
        return absolute

    @property
    def span_clocks(self) -> int:
        """Unwrapped first-to-last span, assuming no gap hid a rollover."""
        return self.sum_gaps

    def _mean_folded(self) -> float | None:
        return self._sum_live_gaps / self.n_gaps / ROLLOVER_CLOCKS if self.n_gaps >= 2 else None

    def rate_per_clock(self) -> float | None:
        """Folded-exponential MLE of the incident rate, or None if unidentifiable.

        With x = λT the mean folded gap m satisfies m/T = 1/x − 1/(eˣ − 1), a
        decreasing map from 1/2 (no information: uniform gaps) to 0.
        """
        m = self._mean_folded()
        if m is None or not 0.0 < m < 0.5 - 1e-9:
            return None
        if m < 1e-5:  # gaps ≪ T: e^(-λT) is 0 to double precision, 1/x ≈ m
            return 1.0 / (m * ROLLOVER_CLOCKS)
        return _solve_folded_mean(m) / ROLLOVER_CLOCKS

    def hidden_rollovers(self) -> float:
        """Expected number of rollovers no gap showed: n_gaps / (e^(λT) − 1)."""
        rate = self.rate_per_clock()
        if rate is None:
            return 0.0
        x = rate * ROLLOVER_CLOCKS
        return 0.0 if x > 700.0 else self.n_gaps / math.expm1(x)

    def duration_clocks(self) -> float:
        """Best estimate of the real time covered: span plus hidden rollovers."""
        return self.span_clocks + self.hidden_rollovers() * ROLLOVER_CLOCKS

    def duration_unc_clocks(self) -> float | None:
        """1σ of `duration_clocks` from the rate fit (delta method); None if no fit."""
        rate = self.rate_per_clock()
        m = self._mean_folded()
        if rate is None or m is None:
            return None
        x = rate * ROLLOVER_CLOCKS
        if x > 700.0:
            return 0.0
        var_q = max(self._sum_live_sq / self.n_gaps - m * m, 0.0)
        se_m = math.sqrt(var_q / self.n_gaps)
        em1 = math.expm1(x)
        dm_dx = -1.0 / (x * x) + (em1 + 1.0) / (em1 * em1)
        dd_dx = self.n_gaps * ROLLOVER_CLOCKS * (em1 + 1.0) / (em1 * em1)
        return dd_dx * se_m / abs(dm_dx)

    def ambiguous(self, max_rel_unc: float = 0.1) -> bool:
        """True when the duration is not known to `max_rel_unc` (rates ≲ 1/T).

        Without a rate fit the duration is only the lower bound `span_clocks`.
        """
        if self.n_gaps < 2:
            return False
        unc = self.duration_unc_clocks()
        return unc is None or unc > max_rel_unc * self.duration_clocks()


def _solve_folded_mean(m: float) -> float:
    """The x in [1e-9, 1e6] with `_folded_mean(x) == m`, by bisection on log x.

    Not scipy's brentq: importing scipy.optimize costs the onboard service ~14 MB resident
    (it pushed sensor-clyc over its 80 MB budget whenever a low-rate window took this path).
    `_folded_mean` is decreasing, so bisection always converges; 64 halvings of the log
    interval reach a relative width of 1e-17, finer than the float itself.
    """
    lo, hi = math.log(1e-9), math.log(1e6)
    for _ in range(64):
        mid = 0.5 * (lo + hi)
        if _folded_mean(math.exp(mid)) > m:
            lo = mid  # the mean is still too large: x is larger
        else:
            hi = mid
    return math.exp(0.5 * (lo + hi))


def _folded_mean(x: float) -> float:
    """1/x − 1/(eˣ − 1), with its series near 0 to avoid cancellation."""
    if x < 1e-4:
        return 0.5 - x / 12.0
    if x > 700.0:
        return 1.0 / x
    return 1.0 / x - 1.0 / math.expm1(x)


def live_time_s(real_time_s: float, triggers: int, dead_time_ns: float) -> float:
    """Non-paralysable live time: real time less τ per recorded trigger (≥ 0)."""
    return max(0.0, real_time_s - triggers * dead_time_ns * 1e-9)
