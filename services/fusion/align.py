"""Time alignment of count batches with navigation fixes: pure, no I/O, no clock.

A count batch covers [t_ns, t_ns + duration_ns) of one sensor. Its geotag is the UAS position at
the window's mid-time, interpolated linearly in local ENU between the two fixes that bracket it.
At 20 Hz RTK a fix is 50 ms away at most, so linear interpolation errs by a·Δt²/8 ≈ 0.6 mm at
2 m/s² — far below the RTK noise. What dominates is the clock: the batch is stamped by the
companion computer, the fix by the GPS, and 10 ms of offset is 1 cm at 1 m/s (docs/design.md §5).
So the engine maps batch times into the fleet timebase with the offset the navigation source
measured (`NavFix.clock_offset_ns`) and charges its uncertainty times the speed to `pos_unc_m`.

Never silent extrapolation: a batch newer than the newest fix waits (`pending`) until a later fix
arrives or `flush(now)` declares it stale; a stale measurement holds the nearest fix's position
and says why in `flags` (the swarm does not steer on it, the map may still plot it).
"""

from __future__ import annotations

import bisect
import math
from typing import Literal

import msgspec

from shared.geo import Datum
from shared.messages import CountBatch, FixQuality, FusedMeasurement, NavFix

FIX_RANK: dict[str, int] = {
    "none": 0,
    "2d": 1,
    "3d": 2,
    "dgps": 3,
    "rtk_float": 4,
    "rtk_fixed": 5,
}
"""Fix qualities from worst to best: an interpolated position is as good as its worse end."""


class FusionConfig(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """How the engine aligns; every time is integer ns."""

    uas_id: str
    max_gap_ns: int = 250_000_000
    """Bracketing fixes further apart than this (5 missed fixes at 20 Hz) make a batch stale."""
    max_wait_ns: int = 500_000_000
    """A batch newer than the newest fix waits this long for a later one, then is flushed stale."""
    history: int = 1200
    """Fixes kept (60 s at 20 Hz): late batches within that span are still geotagged exactly."""
    max_pending: int = 256
    batch_clock: Literal["companion", "fleet"] = "companion"
    """'companion': batch times are the companion clock, corrected by the fix's clock offset."""
    batch_time_unc_ns: int = 1_000_000
    """1-sigma timing error of batches when the source reports no offset uncertainty."""

    def __post_init__(self) -> None:
        if self.max_gap_ns <= 0 or self.max_wait_ns < 0 or self.history < 2:
            raise ValueError("fusion config: max_gap_ns > 0, max_wait_ns >= 0, history >= 2")
        if self.max_pending < 1 or self.batch_time_unc_ns < 0:
            raise ValueError("fusion config: max_pending >= 1, batch_time_unc_ns >= 0")


class FusionEngine:
    """Feed fixes and count batches, get `FusedMeasurement`s with consecutive `seq`.

    `on_batch` returns the measurement at once when fixes bracket the batch, else keeps it
    pending; `on_fix` returns the pending batches that the new fix resolves; `flush(now_ns)`
    returns those that waited longer than `max_wait_ns` (stale). Counters are in `counters`.
    """

    def __init__(self, config: FusionConfig, datum: Datum, next_seq: int = 0) -> None:
        self.config = config
        self.datum = datum
        self.next_seq = next_seq
        self._times: list[int] = []
        self._fixes: list[NavFix] = []
        self._pending: list[tuple[int, CountBatch]] = []
        self.counters: dict[str, int] = {
            k: 0
            for k in (
                "fixes",
                "fixes_out_of_order",
                "fixes_duplicate",
                "fixes_too_old",
                "fixes_wrong_uas",
                "batches",
                "batches_wrong_uas",
                "fused",
                "stale",
                "pending_overflow",
                "dropped_no_fix",
            )
        }

    # --- inputs -----------------------------------------------------------------------------

    def on_fix(self, fix: NavFix) -> list[FusedMeasurement]:
        """Add a fix to the history; return the pending batches it now brackets."""
        if fix.uas_id != self.config.uas_id:
            self.counters["fixes_wrong_uas"] += 1
            return []
        times = self._times
        if times and fix.t_ns <= times[-1]:
            i = bisect.bisect_left(times, fix.t_ns)
            if i < len(times) and times[i] == fix.t_ns:
                self.counters["fixes_duplicate"] += 1
                return []
            if i == 0 and len(times) >= self.config.history:
                self.counters["fixes_too_old"] += 1
                return []
            self.counters["fixes_out_of_order"] += 1
            times.insert(i, fix.t_ns)
            self._fixes.insert(i, fix)
        else:
            times.append(fix.t_ns)
            self._fixes.append(fix)
        self.counters["fixes"] += 1
        if len(times) > self.config.history:
            del times[0]
            del self._fixes[0]
        return self._resolve_pending()

    def on_batch(self, batch: CountBatch) -> FusedMeasurement | None:
        """Geotag a batch now if fixes bracket its mid-time, else keep it pending (None).

        When the pending queue overflows, the oldest pending batch is returned instead,
        flushed stale (`batch_seq` says which batch a measurement belongs to).
        """
        if batch.uas_id != self.config.uas_id:
            self.counters["batches_wrong_uas"] += 1
            return None
        self.counters["batches"] += 1
        mid = self._mid_fleet_ns(batch)
        if self._times and mid <= self._times[-1]:
            return self._fuse(batch, mid)
        self._pending.append((mid, batch))
        if len(self._pending) > self.config.max_pending:
            self.counters["pending_overflow"] += 1
            mid0, b0 = self._pending.pop(0)
            overflowed = self._fuse(b0, mid0)
            if overflowed is not None:
                return overflowed
        return None

    def flush(self, now_ns: int) -> list[FusedMeasurement]:
        """Emit, stale, the pending batches older than `max_wait_ns` at `now_ns` (batch clock)."""
        now_fleet = now_ns + self._offset_ns() if self.config.batch_clock == "companion" else now_ns
        out: list[FusedMeasurement] = []
        keep: list[tuple[int, CountBatch]] = []
        for mid, batch in self._pending:
            if now_fleet - mid > self.config.max_wait_ns:
                m = self._fuse(batch, mid)
                if m is not None:
                    out.append(m)
            else:
                keep.append((mid, batch))
        self._pending = keep
        return out

    @property
    def pending(self) -> int:
        """Batches waiting for a later fix."""
        return len(self._pending)

    # --- internals --------------------------------------------------------------------------

    def _offset_ns(self) -> int:
        return self._fixes[-1].clock_offset_ns if self._fixes else 0

    def _mid_fleet_ns(self, batch: CountBatch) -> int:
        mid = batch.t_ns + batch.duration_ns // 2
        if self.config.batch_clock == "companion":
            mid += self._offset_ns()
        return mid

    def _resolve_pending(self) -> list[FusedMeasurement]:
        if not self._pending:
            return []
        newest = self._times[-1]
        out: list[FusedMeasurement] = []
        keep: list[tuple[int, CountBatch]] = []
        for mid, batch in self._pending:
            if mid <= newest:
                m = self._fuse(batch, mid)
                if m is not None:
                    out.append(m)
            else:
                keep.append((mid, batch))
        self._pending = keep
        return out

    def _time_unc_ns(self, fix: NavFix) -> int:
        if self.config.batch_clock == "companion" and fix.clock_offset_unc_ns > 0:
            return fix.clock_offset_unc_ns
        return self.config.batch_time_unc_ns

    def _fuse(self, batch: CountBatch, mid: int) -> FusedMeasurement | None:
        """Geotag at fleet time `mid`; a batch while no fix was ever seen is dropped (counted)."""
        if not self._fixes:
            self.counters["dropped_no_fix"] += 1
            return None
        times, fixes = self._times, self._fixes
        i = bisect.bisect_left(times, mid)
        flags: list[str] = []
        stale = False
        if i < len(times) and times[i] == mid:
            f0 = f1 = fixes[i]
            w = 0.0
        elif 0 < i < len(times):
            f0, f1 = fixes[i - 1], fixes[i]
            w = (mid - f0.t_ns) / (f1.t_ns - f0.t_ns)
            if f1.t_ns - f0.t_ns > self.config.max_gap_ns:
                stale = True
                flags.append("fix_gap")
        elif i == 0:
            f0 = f1 = fixes[0]
            w = 0.0
            stale = True
            flags.append("before_history")
        else:
            f0 = f1 = fixes[-1]
            w = 0.0
            stale = True
            flags.append("no_later_fix")
        # plain floats, not numpy 3-vectors: numpy's fixed cost per call was most of a fuse
        de, dn, du = f1.east_m - f0.east_m, f1.north_m - f0.north_m, f1.up_m - f0.up_m
        pos = (f0.east_m + w * de, f0.north_m + w * dn, f0.up_m + w * du)
        v0 = (f0.vel_east_mps, f0.vel_north_mps, f0.vel_up_mps)
        v1 = (f1.vel_east_mps, f1.vel_north_mps, f1.vel_up_mps)
        speed = max(math.hypot(*v0), math.hypot(*v1))
        if f1.t_ns > f0.t_ns:
            speed = max(speed, math.hypot(de, dn, du) / ((f1.t_ns - f0.t_ns) * 1e-9))
        h_acc = max(f0.h_acc_m, f1.h_acc_m)
        v_acc = max(f0.v_acc_m, f1.v_acc_m)
        t_unc_s = self._time_unc_ns(f0) * 1e-9
        unc = math.sqrt(h_acc**2 + v_acc**2 + (speed * t_unc_s) ** 2)
        if stale:
            # the position is held, not extrapolated: charge the motion it may have missed
            nearest = min(abs(mid - f0.t_ns), abs(mid - f1.t_ns))
            if "fix_gap" in flags:
                nearest = min(mid - f0.t_ns, f1.t_ns - mid)
            unc += speed * nearest * 1e-9
            flags.insert(0, "stale")
            self.counters["stale"] += 1
        quality: FixQuality = f0.fix if FIX_RANK[f0.fix] <= FIX_RANK[f1.fix] else f1.fix
        if quality == "rtk_float":
            flags.append("rtk_float")
        elif quality != "rtk_fixed":
            flags.append("no_rtk")
        if self.config.batch_clock == "companion" and f0.clock_offset_unc_ns == 0:
            flags.append("clock_unsynced")
        lat, lon, alt = self.datum.from_enu_xyz(*pos)
        m = FusedMeasurement(
            t_ns=max(mid, 0),
            seq=self.next_seq,
            uas_id=batch.uas_id,
            sensor_id=batch.sensor_id,
            batch_seq=batch.seq,
            duration_ns=batch.duration_ns,
            live_time_s=batch.live_time_s,
            gross_counts=batch.gross_counts,
            gross_rate_cps=batch.gross_rate_cps,
            rois=batch.rois,
            neutron_counts=batch.neutron_counts,
            neutron_rate_cps=batch.neutron_rate_cps,
            lat_deg=lat,
            lon_deg=lon,
            alt_m=alt,
            east_m=pos[0],
            north_m=pos[1],
            up_m=pos[2],
            pos_unc_m=unc,
            fix=quality,
            stale=stale,
            flags=flags,
        )
        self.next_seq += 1
        self.counters["fused"] += 1
        return m
