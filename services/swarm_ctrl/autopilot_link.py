"""The agent's side of the autopilot link: mode, arming, takeoff, setpoint stream, abort.

ArduPilot Copter: GUIDED (custom mode 4) → arm → NAV_TAKEOFF → stream. PX4 (and MAVSDK's
server, which follows PX4 semantics): stream setpoints > 2 Hz first, then OFFBOARD (main mode
6) → arm; leaving the stream for > 0.5 s trips PX4's offboard failsafe, which is why the stream
never pauses, even while holding. Setpoints are SET_POSITION_TARGET_LOCAL_NED, frame
LOCAL_NED, type_mask 3520 (position + velocity feed-forward), at `rate_hz` (≥ 10 Hz).

Frames: swarm commands and fixes are fleet ENU about the mission datum; the autopilot flies local
NED about its EKF origin. The origin is measured on the ground before takeoff as the median of
(RTK fix in fleet ENU − LOCAL_POSITION_NED) while the vehicle is still, then frozen; `FrameMap`
converts exactly. The I/O is a `MavlinkSource` (shared with fusion when in one process; make
it with `keep_fixes=False` when nothing iterates its fixes); the decisions are in
`setpoints.py`.
"""

from __future__ import annotations

import asyncio
import logging
import statistics
from collections.abc import AsyncIterator

from pymavlink.dialects.v20 import ardupilotmega as mav2

from services.swarm_ctrl.setpoints import FrameMap, Setpoint, SetpointPlanner
from shared.clock import Clock
from shared.geo import Datum
from shared.lifecycle import running
from shared.mavlink.source import MavlinkSource
from shared.messages import AbortAction, SwarmCommand

log = logging.getLogger(__name__)

TYPE_MASK_POS_VEL = 3520
ARDUPILOT_MODES = {"STABILIZE": 0, "GUIDED": 4, "LOITER": 5, "RTL": 6, "LAND": 9}
PX4_MODES = {"POSCTL": (3, 0), "OFFBOARD": (6, 0), "HOLD": (4, 3), "RTL": (4, 5), "LAND": (4, 6)}
"""PX4 (main mode, sub mode) as DO_SET_MODE param2/param3."""


class AutopilotError(RuntimeError):
    """The autopilot refused or did not answer; the message says which command and why."""


class AutopilotLink:
    """Drives one autopilot from swarm commands."""

    def __init__(
        self,
        source: MavlinkSource,
        planner: SetpointPlanner,
        fleet_datum: Datum,
        clock: Clock,
        *,
        rate_hz: float = 20.0,
        command_timeout_s: float = 1.0,
        retries: int = 3,
    ) -> None:
        if rate_hz < 10.0:
            raise ValueError(f"setpoint rate {rate_hz} Hz: must be >= 10 Hz")
        self.source = source
        self.planner = planner
        self.fleet_datum = fleet_datum
        self.clock = clock
        self.rate_hz = rate_hz
        self.command_timeout_s = command_timeout_s
        self.retries = retries
        self.frame: FrameMap | None = None
        self._abort: AbortAction | None = None
        self.last_setpoint: Setpoint | None = None
        self.counters = {"setpoints_sent": 0, "commands_offered": 0, "nav_stale": 0}

    # --- state --------------------------------------------------------------------------------

    @property
    def flavour(self) -> str:
        """'ardupilot' or 'px4' (PX4 semantics also for MAVSDK servers and other autopilots)."""
        ap = self.source.state.autopilot
        return "ardupilot" if ap == mav2.MAV_AUTOPILOT_ARDUPILOTMEGA else "px4"

    def fleet_now_ns(self) -> int:
        """Now in the fleet timebase: companion clock + the measured offset."""
        offset, _ = self.source.decoder.clock()
        return self.clock.time_ns() + offset

    def position_enu(self) -> tuple[float, float, float] | None:
        """Where the vehicle is, fleet ENU: the EKF's local position through the frame map."""
        st = self.source.state
        if self.frame is not None and st.local_ned_m is not None:
            return self.frame.ned_to_fleet(st.local_ned_m)
        fix = self.source.decoder.last_fix
        return None if fix is None else (fix.east_m, fix.north_m, fix.up_m)

    def airborne(self, min_height_m: float = 0.5) -> bool:
        """Armed and above its EKF origin by `min_height_m`: flying, not standing."""
        st = self.source.state
        return st.armed and st.local_ned_m is not None and -st.local_ned_m[2] > min_height_m

    def offer(self, cmd: SwarmCommand) -> str | None:
        """Hand a swarm command to the planner; returns the rejection reason or None."""
        self.counters["commands_offered"] += 1
        return self.planner.offer(cmd, self.fleet_now_ns())

    def request_abort(self, action: AbortAction) -> None:
        """A mission abort from outside the swarm stream (e.g. the Mission put to `abort`)."""
        if action not in ("land", "rtl"):
            raise ValueError(f"abort action {action!r}: use 'land' or 'rtl'")
        self._abort = action

    # --- commands -----------------------------------------------------------------------------

    async def connect(self, timeout_s: float = 10.0) -> str:
        await self.source.wait_heartbeat(timeout_s)
        return self.flavour

    async def command(self, command: int, *params: float) -> int:
        """COMMAND_LONG with retries until its COMMAND_ACK; raises `AutopilotError` if refused."""
        p = [*params, *([0.0] * (7 - len(params)))]
        st = self.source.state
        for confirmation in range(self.retries):
            n_acks = len(st.acks)
            self.source.send(
                self.source.mav.command_long_encode(st.system_id or 1, 1, command, confirmation, *p)
            )
            deadline = asyncio.get_running_loop().time() + self.command_timeout_s
            while asyncio.get_running_loop().time() < deadline:
                await asyncio.sleep(0.01)
                for cmd, result in list(st.acks)[n_acks:]:
                    if cmd == command:
                        if result == mav2.MAV_RESULT_IN_PROGRESS:
                            continue
                        if result != mav2.MAV_RESULT_ACCEPTED:
                            raise AutopilotError(
                                f"command {_cmd_name(command)} refused: {_result_name(result)}"
                            )
                        return result
        raise AutopilotError(
            f"command {_cmd_name(command)}: no COMMAND_ACK after {self.retries} tries"
        )

    async def set_mode(self, name: str) -> None:
        if self.flavour == "ardupilot":
            if name not in ARDUPILOT_MODES:
                raise AutopilotError(
                    f"ArduPilot mode {name!r}: use one of {sorted(ARDUPILOT_MODES)}"
                )
            await self.command(
                mav2.MAV_CMD_DO_SET_MODE,
                mav2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                ARDUPILOT_MODES[name],
            )
        else:
            if name not in PX4_MODES:
                raise AutopilotError(f"PX4 mode {name!r}: use one of {sorted(PX4_MODES)}")
            main, sub = PX4_MODES[name]
            await self.command(
                mav2.MAV_CMD_DO_SET_MODE, mav2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, main, sub
            )

    async def arm(self) -> None:
        await self.command(mav2.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)

    async def takeoff(self, alt_above_origin_m: float) -> None:
        await self.command(mav2.MAV_CMD_NAV_TAKEOFF, *([0.0] * 6), alt_above_origin_m)

    async def land(self) -> None:
        """Land where it is: the LAND mode (ArduPilot and PX4 both accept DO_SET_MODE for it;
        MAVSDK's server answers no NAV_LAND command at all)."""
        await self.set_mode("LAND")

    async def rtl(self) -> None:
        """Return to launch and land there (RTL mode)."""
        await self.set_mode("RTL")

    async def hold_mode(self) -> str:
        """Leave the vehicle holding on its own, without us: LOITER (ArduPilot: position hold
        that an RC pilot can take over with the sticks) or HOLD (PX4); returns the mode."""
        name = "LOITER" if self.flavour == "ardupilot" else "HOLD"
        await self.set_mode(name)
        return name

    # --- frames -------------------------------------------------------------------------------

    async def establish_frame(self, samples: int = 10, timeout_s: float = 5.0) -> FrameMap:
        """Measure the EKF origin in fleet ENU while still on the ground (median of samples)."""
        st, dec = self.source.state, self.source.decoder
        offsets: list[tuple[float, float, float]] = []
        last_seq = None
        loop = asyncio.get_running_loop()
        deadline = loop.time() + timeout_s
        while len(offsets) < samples:
            if loop.time() > deadline:
                raise AutopilotError(
                    f"no RTK fix + LOCAL_POSITION_NED pairs in {timeout_s} s to fix the frame "
                    f"({len(offsets)}/{samples})"
                )
            await asyncio.sleep(1.0 / self.rate_hz)
            fix = dec.last_fix
            if fix is None or st.local_ned_m is None or fix.seq == last_seq:
                continue
            last_seq = fix.seq
            vn, ve, vd = st.local_vel_ned_mps
            if (vn * vn + ve * ve + vd * vd) ** 0.5 > 0.2:
                continue  # only while still: the fix and the EKF sample differ in time
            n, e, d = st.local_ned_m
            offsets.append((fix.east_m - e, fix.north_m - n, fix.up_m + d))
        origin = tuple(statistics.median(c) for c in zip(*offsets, strict=True))
        self.frame = FrameMap.from_offset(self.fleet_datum, origin)  # type: ignore[arg-type]
        return self.frame

    # --- the setpoint stream ------------------------------------------------------------------

    def send_setpoint(self, sp: Setpoint) -> None:
        """One SET_POSITION_TARGET_LOCAL_NED (position + velocity feed-forward)."""
        if self.frame is None:
            raise AutopilotError("send_setpoint before establish_frame")
        n, e, d = self.frame.fleet_to_ned((sp.east_m, sp.north_m, sp.up_m))
        vn, ve, vd = self.frame.vel_fleet_to_ned((sp.vel_east_mps, sp.vel_north_mps, sp.vel_up_mps))
        boot_ms = self.source.decoder.boot_ms & 0xFFFFFFFF
        st = self.source.state
        self.source.send_packed(
            "SET_POSITION_TARGET_LOCAL_NED",
            boot_ms,
            st.system_id or 1,
            1,
            mav2.MAV_FRAME_LOCAL_NED,
            TYPE_MASK_POS_VEL,
            n,
            e,
            d,
            vn,
            ve,
            vd,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
        )
        self.last_setpoint = sp
        self.counters["setpoints_sent"] += 1

    def tick(self) -> Setpoint | None:
        """Compute and send this tick's setpoint; returns it (its `abort` says what to do)."""
        pos = self.position_enu()
        if pos is None:
            self.counters["nav_stale"] += 1
            if self.last_setpoint is not None:
                self.send_setpoint(self.last_setpoint)
            return self.last_setpoint
        sp = self.planner.setpoint(self.fleet_now_ns(), pos)
        if sp.abort is None:
            self.send_setpoint(sp)
        return sp

    async def stream(self, stop: asyncio.Event | None = None) -> str:
        """Stream setpoints until an abort (then land/RTL, returns the action) or `stop`."""
        period = 1.0 / self.rate_hz
        loop = asyncio.get_running_loop()
        t_next = loop.time()
        while stop is None or not stop.is_set():
            sp = self.tick() if self._abort is None else None
            action = self._abort or (sp.abort if sp is not None else None)
            if action is not None:
                await (self.land() if action == "land" else self.rtl())
                return action
            t_next += period
            await asyncio.sleep(max(0.0, t_next - loop.time()))
        return "stopped"

    async def start_flight(self, altitude_m: float, climb_timeout_s: float = 30.0) -> None:
        """Mode, arm and take off to the mission altitude (height above the fleet datum).

        ArduPilot already airborne and armed (an agent restart left it in LOITER): GUIDED only,
        and the stream takes over from where it is. PX4 resumes the same way by its OFFBOARD
        sequence (arming an armed vehicle is accepted).

        A new flight: the planner forgets the last flight's command and a pending abort is
        cleared (a later `request_abort` still lands this one)."""
        self._abort = None
        self.planner.new_flight()
        if self.frame is None:
            await self.establish_frame()
        assert self.frame is not None
        origin_up = self.frame.ned_to_fleet((0.0, 0.0, 0.0))[2]
        self.planner.default_up_m = altitude_m  # hold there until the first swarm command
        if self.flavour == "ardupilot":
            await self.set_mode("GUIDED")
            if self.airborne():
                return  # resumed in flight (e.g. the agent restarted with it in LOITER)
            await self.arm()
            await self.takeoff(altitude_m - origin_up)
            loop = asyncio.get_running_loop()
            deadline = loop.time() + climb_timeout_s
            while True:
                pos = self.position_enu()
                if pos is not None and abs(pos[2] - altitude_m) < 0.3:
                    return
                if loop.time() > deadline:
                    raise AutopilotError(
                        f"takeoff to {altitude_m} m not reached in {climb_timeout_s} s"
                    )
                await asyncio.sleep(0.05)
        else:
            # PX4: a setpoint stream must exist before OFFBOARD is accepted
            pos = self.position_enu()
            if pos is None:
                raise AutopilotError("no position to hold before OFFBOARD")
            hold = Setpoint(pos[0], pos[1], altitude_m, hold=True, reason="takeoff")

            async def keep_streaming() -> None:
                while True:
                    self.send_setpoint(hold)
                    await asyncio.sleep(1.0 / self.rate_hz)

            async with running(keep_streaming()):
                await asyncio.sleep(1.0)  # > 2 Hz for a while before PX4 accepts OFFBOARD
                await self.set_mode("OFFBOARD")
                await self.arm()

    async def fly_mission(
        self, altitude_m: float, commands: AsyncIterator[SwarmCommand] | None = None
    ) -> str:
        """The whole flight: frame, mode/arm/takeoff, then setpoints from `commands` (each is
        offered as it arrives) until an abort; returns 'land' or 'rtl'."""
        await self.start_flight(altitude_m)

        async def feed() -> None:
            assert commands is not None
            async for cmd in commands:
                reason = self.offer(cmd)
                if reason is not None:
                    log.debug("swarm command seq %d rejected: %s", cmd.seq, reason)

        async with running(*([feed()] if commands is not None else [])):
            return await self.stream()


def _cmd_name(command: int) -> str:
    entry = mav2.enums["MAV_CMD"].get(command)
    return entry.name if entry is not None else str(command)


def _result_name(result: int) -> str:
    entry = mav2.enums["MAV_RESULT"].get(result)
    return entry.name if entry is not None else str(result)
