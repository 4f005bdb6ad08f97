"""Swarm command → this UAS's setpoint: pure (command, id, time and position in; setpoint out).

The brain publishes a `SwarmCommand` at 10 Hz holding each member's slot at the command's time
`t_ns`. Between commands the agent advances its slot itself: the centre moves with the centre
velocity and the slot turns about it with the spin rate, so the setpoint stays smooth and the
velocity feed-forward is exact for the formation's motion:

    c(t) = c0 + v·dt,   r(t) = R(ω·dt)·(s0 − c0),   p = c(t) + r(t),   ṗ = v + ω × r(t)

Then it is clamped to the mission `Geofence` (velocity components that push outwards are
zeroed). Without a fresh command for `hold_after_ns` (1 s) the UAS holds: the setpoint is the
position where the hold began, zero velocity. Commands are gated first: for another mission,
stale, from the future, replayed, physically impossible (a non-finite number, speed
beyond the vehicle's limit, altitude above the fence) or without a slot for us are rejected
with a counted reason (replay: `seq` not increasing for a brain, or the command not newer than
the planner's floor; a `seq` ahead of the command's own clock in ms, which no brain issues, is
rejected rather than adopted, so one forged command cannot lock the real brain out; forging a
command needs a brain's key, `shared.signing`, docs/security.md). Every clamped setpoint is
counted (`clamped`, in the agent's health) and the start of each clamping episode is logged as
a warning.

Frames (see docs/navigation.md): everything here is fleet ENU about the mission datum, `up`
above the datum. The autopilot flies local NED about its EKF origin; `FrameMap` converts.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

from shared.geo import Datum, RigidEnuMap
from shared.messages import AbortAction, Geofence, SwarmCommand

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Setpoint:
    """A position + velocity feed-forward target in fleet ENU."""

    east_m: float
    north_m: float
    up_m: float
    vel_east_mps: float = 0.0
    vel_north_mps: float = 0.0
    vel_up_mps: float = 0.0
    hold: bool = False
    """True when holding position (no fresh command)."""
    abort: AbortAction | None = None
    """Set when the mission is aborted: land or return, no more setpoints."""
    reason: str = "follow"
    clamped: bool = False


REJECT_REASONS = (
    "stale",
    "future",
    "replay",
    "impossible",
    "no_slot",
    "wrong_mission",
    "seq_ahead",
)
MAX_BRAINS = 64
"""Brains whose last seq is remembered; the least recently heard one is forgotten beyond."""
NS_PER_SEQ = 1_000_000
"""A brain's seq never exceeds its clock in ms (`services/swarm_ctrl/brain.py`)."""


class SetpointPlanner:
    """Gates commands and turns the latest one into setpoints; holds when none is fresh."""

    def __init__(
        self,
        uas_id: str,
        geofence: Geofence,
        *,
        max_speed_mps: float,
        hold_after_ns: int = 1_000_000_000,
        max_future_ns: int = 200_000_000,
        min_up_m: float = 1.0,
        mission_id: str = "",
        on_abort: AbortAction = "land",
    ) -> None:
        if max_speed_mps <= 0:
            raise ValueError("max_speed_mps must be positive")
        self.uas_id = uas_id
        self.geofence = geofence
        self.max_speed_mps = max_speed_mps
        self.hold_after_ns = hold_after_ns
        self.max_future_ns = max_future_ns
        self.min_up_m = min_up_m
        self.mission_id = mission_id
        self.on_abort = on_abort
        self.latest: SwarmCommand | None = None
        self.default_up_m: float | None = None
        """Height to hold at before the first command (the mission altitude after takeoff)."""
        self._last_seq: dict[str, int] = {}
        self._not_before_ns = 0
        self.last_t_ns = 0
        """`t_ns` of the newest command accepted (persisted by the agent with `last_seqs`)."""
        self._hold: tuple[float, float, float] | None = None
        self._clamping = False
        self.counters: dict[str, int] = {
            "accepted": 0,
            "clamped": 0,
            **{f"rejected_{r}": 0 for r in REJECT_REASONS},
        }

    def new_flight(self) -> None:
        """Forget the last command and hold point before a new takeoff (an abort command of the
        last flight must not land the next one); replay protection (seq per brain) is kept."""
        self.latest = None
        self._hold = None

    def restore(self, last_seqs: dict[str, int], not_before_ns: int) -> None:
        """Continue the replay gate of an earlier run: the last seq accepted per brain, and a
        floor — no command issued at or before `not_before_ns` is accepted (the agent passes
        its start time: a command from before it may have been executed by the last run)."""
        self._last_seq = dict(list(last_seqs.items())[-MAX_BRAINS:])
        self._not_before_ns = not_before_ns

    @property
    def last_seqs(self) -> dict[str, int]:
        """The last seq accepted per brain (a copy), oldest heard first."""
        return dict(self._last_seq)

    # --- gate -------------------------------------------------------------------------------

    def offer(self, cmd: SwarmCommand, now_ns: int) -> str | None:
        """Accept a command (None) or return why it is rejected (also counted)."""
        reason = self._check(cmd, now_ns)
        if reason is not None:
            self.counters[f"rejected_{reason}"] += 1
            return reason
        self._last_seq.pop(cmd.brain_id, None)  # re-insert: the dict stays oldest-heard first
        self._last_seq[cmd.brain_id] = cmd.seq
        if len(self._last_seq) > MAX_BRAINS:
            del self._last_seq[next(iter(self._last_seq))]
        self.last_t_ns = max(self.last_t_ns, cmd.t_ns)
        self.latest = cmd
        self._hold = None  # a later hold latches where the vehicle is then
        self.counters["accepted"] += 1
        return None

    def _check(self, cmd: SwarmCommand, now_ns: int) -> str | None:
        if self.mission_id and cmd.mission_id and cmd.mission_id != self.mission_id:
            return "wrong_mission"
        age = now_ns - cmd.t_ns
        if age > min(self.hold_after_ns, cmd.valid_for_s * 1e9):
            return "stale"
        if -age > self.max_future_ns:
            return "future"
        if cmd.seq > cmd.t_ns // NS_PER_SEQ:
            return "seq_ahead"
        if cmd.t_ns <= self._not_before_ns:
            return "replay"
        last = self._last_seq.get(cmd.brain_id)
        if last is not None and cmd.seq <= last:
            return "replay"
        latest = self.latest
        if latest is not None and cmd.brain_id != latest.brain_id and cmd.t_ns <= latest.t_ns:
            return "replay"  # a second brain's older command: not a failover
        if cmd.mode == "abort":
            return None
        if not _finite(cmd):
            return "impossible"
        slot = _slot(cmd, self.uas_id)
        if slot is None:
            return "no_slot"
        r = math.hypot(slot[0] - cmd.center_east_m, slot[1] - cmd.center_north_m)
        speed = math.hypot(cmd.vel_east_mps, cmd.vel_north_mps) + abs(cmd.spin_rate_radps) * r
        if speed > self.max_speed_mps or cmd.altitude_m > self.geofence.max_up_m:
            return "impossible"
        return None

    # --- setpoint ---------------------------------------------------------------------------

    def setpoint(self, now_ns: int, position_enu: tuple[float, float, float]) -> Setpoint:
        """The setpoint now, given where the UAS is (fleet ENU)."""
        cmd = self.latest
        if cmd is not None and cmd.mode == "abort":
            self._hold = None
            e, n, u = position_enu
            return Setpoint(e, n, u, abort=self.on_abort, reason="abort")
        if cmd is None or now_ns - cmd.t_ns > min(self.hold_after_ns, cmd.valid_for_s * 1e9):
            if self._hold is None:
                self._hold = tuple(position_enu)  # type: ignore[assignment]
            e, n, u = self._hold  # type: ignore[misc]
            reason = "no_command" if cmd is None else "stale"
            if cmd is None and self.default_up_m is not None:
                u = self.default_up_m
            return self._clamp(Setpoint(e, n, u, hold=True, reason=reason))
        self._hold = None
        return self._clamp(advance_slot(cmd, self.uas_id, now_ns))

    def _clamp(self, sp: Setpoint) -> Setpoint:
        f = self.geofence
        e = min(max(sp.east_m, f.min_east_m), f.max_east_m)
        n = min(max(sp.north_m, f.min_north_m), f.max_north_m)
        u = min(max(sp.up_m, self.min_up_m), f.max_up_m)
        ve, vn, vu = sp.vel_east_mps, sp.vel_north_mps, sp.vel_up_mps
        if (e, n, u) == (sp.east_m, sp.north_m, sp.up_m):
            self._clamping = False
            return sp
        self.counters["clamped"] += 1
        if not self._clamping:
            self._clamping = True
            log.warning(
                "setpoint clamped to the geofence",
                extra={"fields": {"wanted": [sp.east_m, sp.north_m, sp.up_m], "sent": [e, n, u]}},
            )
        if e != sp.east_m:
            ve = 0.0
        if n != sp.north_m:
            vn = 0.0
        if u != sp.up_m:
            vu = 0.0
        return Setpoint(e, n, u, ve, vn, vu, sp.hold, sp.abort, sp.reason, clamped=True)


def _finite(cmd: SwarmCommand) -> bool:
    """Every number of the command is finite (a decoded command is range-checked already; one
    built in code is not)."""
    numbers = [
        cmd.center_east_m,
        cmd.center_north_m,
        cmd.altitude_m,
        cmd.vel_east_mps,
        cmd.vel_north_mps,
        cmd.spin_rate_radps,
        cmd.valid_for_s,
    ]
    for s in cmd.slots:
        numbers += [s.east_m, s.north_m]
    return all(math.isfinite(x) for x in numbers)


def _slot(cmd: SwarmCommand, uas_id: str) -> tuple[float, float] | None:
    for s in cmd.slots:
        if s.uas_id == uas_id:
            return s.east_m, s.north_m
    return None


def advance_slot(cmd: SwarmCommand, uas_id: str, now_ns: int) -> Setpoint:
    """The slot of `uas_id` advanced from `cmd.t_ns` to `now_ns` (unclamped)."""
    slot = _slot(cmd, uas_id)
    if slot is None:
        raise ValueError(f"swarm command seq {cmd.seq} has no slot for {uas_id}")
    dt = (now_ns - cmd.t_ns) * 1e-9
    ce = cmd.center_east_m + cmd.vel_east_mps * dt
    cn = cmd.center_north_m + cmd.vel_north_mps * dt
    a = cmd.spin_rate_radps * dt
    re, rn = slot[0] - cmd.center_east_m, slot[1] - cmd.center_north_m
    re, rn = re * math.cos(a) - rn * math.sin(a), re * math.sin(a) + rn * math.cos(a)
    w = cmd.spin_rate_radps
    return Setpoint(
        ce + re,
        cn + rn,
        cmd.altitude_m,
        cmd.vel_east_mps - w * rn,
        cmd.vel_north_mps + w * re,
        0.0,
    )


class FrameMap:
    """Fleet ENU (mission datum) ↔ the autopilot's local NED (about its EKF origin), exact.

    The two tangent planes differ by a rotation of (distance between origins)/R plus an
    offset: both directions are `RigidEnuMap`s built once (nine multiplications a point; the
    geodetic round trip per point it replaces cost ~60 µs at 20 Hz each way).
    """

    def __init__(self, fleet: Datum, origin: Datum) -> None:
        self.fleet = fleet
        self.origin = origin
        self._to_origin = RigidEnuMap(fleet, origin)
        self._to_fleet = RigidEnuMap(origin, fleet)

    def fleet_to_ned(self, enu: tuple[float, float, float]) -> tuple[float, float, float]:
        e, n, u = self._to_origin.apply(*enu)
        return n, e, -u

    def ned_to_fleet(self, ned: tuple[float, float, float]) -> tuple[float, float, float]:
        n, e, d = ned
        return self._to_fleet.apply(e, n, -d)

    def vel_fleet_to_ned(self, v_enu: tuple[float, float, float]) -> tuple[float, float, float]:
        e, n, u = self._to_origin.rotate(*v_enu)
        return n, e, -u

    @classmethod
    def from_offset(cls, fleet: Datum, origin_enu: tuple[float, float, float]) -> FrameMap:
        """The origin given by its fleet-ENU position (as measured by the agent)."""
        lat, lon, alt = fleet.from_enu(origin_enu)
        return cls(fleet, Datum(float(lat), float(lon), float(alt)))
