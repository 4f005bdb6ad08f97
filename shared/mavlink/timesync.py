"""Autopilot time → fleet time: SYSTEM_TIME for boot ↔ UTC, TIMESYNC for companion ↔ boot.

ArduPilot stamps its messages in autopilot boot time; a fix is mapped to the fleet timebase
(GPS UTC) with SYSTEM_TIME's `time_unix_usec − time_boot_ms` (running minimum: the ms
quantisation of time_boot_ms only ever overestimates the offset). The companion clock is tied
to boot time with TIMESYNC: we send tc1=0, ts1=companion ns; the reply's tc1 is the autopilot's
ns at about the midpoint, so offset = tc1 − (ts1 + t_recv)/2 with error ≤ RTT/2, and the sample
with the smallest RTT of a window wins (NTP's minimum filter). Pure: times come in as arguments.
"""

from __future__ import annotations

from collections import deque

UNIX_US_MIN = 1_000_000_000_000_000
"""time_usec above this (2001-09) is UNIX time, below it is time since boot."""
SYSTIME_UNC_NS = 1_000_000
"""Bound on the SYSTEM_TIME offset error: the 1 ms resolution of time_boot_ms."""
CLOCK_JUMP_NS = 5_000_000
TIMESYNC_WINDOW = 16
TIME_COUNTERS = (
    "clock_jumps",
    "systime_outliers",
    "systime_no_boot",
    "autopilot_reboots",
    "timesync_replies",
    "timesync_unmatched",
)
"""What an `AutopilotClock` counts (in the counters dict it is given)."""


class TimeSync:
    """Companion ↔ autopilot-boot offset from TIMESYNC round trips (minimum-RTT filter)."""

    def __init__(self, window: int = TIMESYNC_WINDOW) -> None:
        self._outstanding: deque[int] = deque(maxlen=64)
        self._samples: deque[tuple[int, int]] = deque(maxlen=window)  # (rtt, offset)
        self.boot_minus_companion_ns: int | None = None
        self.rtt_ns: int | None = None

    def request(self, now_ns: int) -> int:
        """Remember a request sent at companion time `now_ns`; returns ts1 to send."""
        self._outstanding.append(now_ns)
        return now_ns

    def reply(self, tc1: int, ts1: int, now_ns: int) -> bool:
        """Use a reply received at `now_ns`; False when it answers no request of ours."""
        if ts1 not in self._outstanding or now_ns < ts1:
            return False
        self._outstanding.remove(ts1)
        rtt = now_ns - ts1
        self._samples.append((rtt, tc1 - (ts1 + now_ns) // 2))
        self.rtt_ns, self.boot_minus_companion_ns = min(self._samples)
        return True

    def reset(self) -> None:
        self._samples.clear()
        self._outstanding.clear()
        self.boot_minus_companion_ns = self.rtt_ns = None


class AutopilotClock:
    """The autopilot's clocks as its messages tell them: boot ↔ UTC, companion ↔ boot, reboots."""

    def __init__(self, counters: dict[str, int] | None = None) -> None:
        self.counters = counters if counters is not None else {}
        for key in TIME_COUNTERS:
            self.counters.setdefault(key, 0)
        self.timesync = TimeSync()
        self.unix_minus_boot_ns: int | None = None
        self.last_boot_ms: int | None = None
        self._boot_ms_by_type: dict[str, int] = {}
        self._systime_outliers = 0
        self._arrival: deque[int] = deque(maxlen=TIMESYNC_WINDOW)

    def note_boot_ms(self, kind: str, boot_ms: int) -> bool:
        """Note a message's boot time; True when it proves a reboot (the mapping is reset).

        A reboot is one message type's boot time going back by over 1 s. Per type, because
        autopilots (and MAVSDK's server) stamp different streams from different clocks; only a
        stream contradicting itself proves a reboot.
        """
        last = self._boot_ms_by_type.get(kind)
        rebooted = last is not None and boot_ms + 1000 < last
        if rebooted:
            self.counters["autopilot_reboots"] += 1
            self.unix_minus_boot_ns = None
            self.timesync.reset()
            self._arrival.clear()
            self._boot_ms_by_type.clear()
        self._boot_ms_by_type[kind] = boot_ms
        self.last_boot_ms = boot_ms
        return rebooted

    def system_time(self, time_unix_usec: int, time_boot_ms: int, now_ns: int) -> None:
        """A SYSTEM_TIME received at companion time `now_ns` (after `note_boot_ms`)."""
        if time_unix_usec == 0:
            return  # the autopilot has no GPS time yet
        unix_ns = time_unix_usec * 1000
        self._arrival.append(unix_ns - now_ns)
        if time_boot_ms == 0:
            self.counters["systime_no_boot"] += 1
            return  # UTC without boot time (MAVSDK's server): only the arrival estimate
        offset = unix_ns - time_boot_ms * 1_000_000
        cur = self.unix_minus_boot_ns
        if cur is not None and abs(offset - cur) > CLOCK_JUMP_NS + 1_000_000:
            # one odd sample is an outlier (a late-stamped message); three in a row a jump
            self._systime_outliers += 1
            if self._systime_outliers < 3:
                self.counters["systime_outliers"] += 1
                return
            self.counters["clock_jumps"] += 1
            self._arrival.clear()
            self._arrival.append(unix_ns - now_ns)
            cur = None
        self._systime_outliers = 0
        self.unix_minus_boot_ns = offset if cur is None else min(cur, offset)

    def timesync_message(self, tc1: int, ts1: int, now_ns: int) -> None:
        """A TIMESYNC received at companion time `now_ns`: a reply to ours is used."""
        if tc1 == 0:
            return  # the autopilot's own request; we are not its time source
        if self.timesync.reply(tc1, ts1, now_ns):
            self.counters["timesync_replies"] += 1
        else:
            self.counters["timesync_unmatched"] += 1

    def offset(self) -> tuple[int, int]:
        """(fleet − companion offset ns, its uncertainty ns; 0 = unknown).

        With TIMESYNC answers: SYSTEM_TIME's unix − boot plus TIMESYNC's boot − companion.
        From an autopilot that does not answer TIMESYNC (MAVSDK's server): SYSTEM_TIME's UTC
        minus its arrival time, maximum over the window (latency ≥ 0 only delays arrival),
        with the window's spread as uncertainty.
        """
        ts = self.timesync
        if self.unix_minus_boot_ns is not None and ts.boot_minus_companion_ns is not None:
            offset = self.unix_minus_boot_ns + ts.boot_minus_companion_ns
            return offset, (ts.rtt_ns or 0) // 2 + SYSTIME_UNC_NS
        if len(self._arrival) >= 3:
            hi, lo = max(self._arrival), min(self._arrival)
            return hi, SYSTIME_UNC_NS + (hi - lo) // 2
        return 0, 0

    def fleet_ns(self, time_usec: int, now_ns: int) -> int:
        """An autopilot timestamp (µs, boot or UNIX) in the fleet timebase, by the best mapping
        known now (the companion clock `now_ns` when there is none)."""
        if time_usec >= UNIX_US_MIN:
            return time_usec * 1000
        if self.unix_minus_boot_ns is not None:
            return time_usec * 1000 + self.unix_minus_boot_ns
        if self.timesync.boot_minus_companion_ns is not None:
            # no GPS time: the fleet timebase falls back to the companion clock
            return time_usec * 1000 - self.timesync.boot_minus_companion_ns
        return now_ns
