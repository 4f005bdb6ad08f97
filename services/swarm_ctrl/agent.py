"""The per-UAS agent service: mission and swarm commands in, MAVLink setpoints out.

`radswarm agent --uas U [--fleet F] --autopilot URL [--router E]` (flags:
`services/commands/agent.py`, settings: `AgentConfig`), one per drone:

1. waits for the mission (`MissionWatch`: datum, altitude, geofence, speeds, `on_abort`);
2. opens the autopilot link (`--autopilot`, a MAVLink connection string, e.g.
   `udpout:127.0.0.1:5762`) and, at the first HEARTBEAT, declares `rs/{f}/uas/{u}/alive`;
3. while the mission mode is `seek`, `contour`, `survey` or `refine`: establishes the frame
   (EKF origin in fleet ENU), GUIDED/OFFBOARD, arms, takes off to `mission.altitude_m`, then streams
   setpoints at 20 Hz from `rs/{f}/swarm/cmd` (`SwarmCommand`, plain subscription) through the
   `SetpointPlanner` (stale / replayed / impossible / no-slot commands are rejected and
   counted, setpoints clamped to the geofence). Without a fresh command for 1 s the setpoint is
   where the vehicle is (zero velocity), and health says "holding: no swarm command for N s";
4. mission `hold`: the stream goes on with the position where the hold began (so PX4's
   offboard failsafe never trips and `seek` resumes at once); mission `abort` (or a swarm
   command with mode `abort`): LAND or RTL per `mission.on_abort`. A mission that lists this
   drone in `recalled` (the operator's per-drone return or land) is an abort for this drone
   alone, with the recall's action; the brain gives it no slot. After touchdown it waits for a
   later mission to fly again. A battery below the mission's `battery_reserve_fraction` (for
   3 s, `battery.py`) is the same for this drone alone, by RTL: it declares
   `rs/{f}/uas/{u}/returning` (the brain gives it no slot, as for a lost drone), says why in its
   health (degraded) and does not take off again below the reserve;
5. SIGTERM/SIGINT: the stream stops and, if the vehicle is armed in GUIDED/OFFBOARD, it is put
   in LOITER (ArduPilot) / HOLD (PX4). Why that and not LAND: a service restart (an update, a
   crash loop of systemd) must not bring the swarm down in the middle of a field, and an
   ArduPilot GUIDED vehicle left without setpoints stops its velocity feed-forward after 3 s
   but keeps no explicit hold; LOITER holds position by the autopilot itself and an RC pilot can
   take over with the sticks. LAND or RTL in progress is left alone (already safe).

Mission updates while flying (geofence, speed, abort action) are applied to the planner at
once; the datum is fixed for the process (a new one is reported in health).

Authenticity (the secure profile, `--pki`): every command and mission must be signed by an
identity allowed to issue it, whose certificate is in the PKI directory (`shared.signing`);
the others are counted (`auth:rejected_*`, `mission_rejected_*`) and dropped before the
planner sees them. Replay: the planner's last seq per brain is kept in `--state-dir`
(`replay_state.py`) and restored at start, with the start time as a floor.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import os
import sys
import time
from collections import Counter
from collections.abc import Awaitable
from pathlib import Path

from services.swarm_ctrl.autopilot_link import AutopilotError, AutopilotLink
from services.swarm_ctrl.battery import ReserveWatch, below_reserve, reserve_reason
from services.swarm_ctrl.config import AgentConfig
from services.swarm_ctrl.preflight_probe import DEFAULT_EXPECTED_SERVICES, PreflightProbe
from services.swarm_ctrl.replay_state import (
    ReplayFile,
    ReplayState,
    ReplayStateError,
    load_state,
    replay_path,
)
from services.swarm_ctrl.setpoints import Setpoint, SetpointPlanner
from shared import keys
from shared.clock import SystemClock
from shared.geo import Datum
from shared.log import setup_logging
from shared.mavlink.nav import CONTROL_MESSAGES
from shared.mavlink.source import MavlinkSource
from shared.mesh.bridge import Subscription
from shared.mesh.runtime import ServiceIdentity, ServiceRuntime, run_event_loop, serve
from shared.messages import AbortAction, HealthStatus, Mission, SwarmCommand
from shared.mission import MissionWatch
from shared.pki import PkiError
from shared.signing import TrustStore, from_environment

log = logging.getLogger(__name__)

FLY_MODES = ("seek", "contour", "survey", "refine")
SETPOINT_RATE_HZ = 20.0
HEARTBEAT_LOST_S = 3.0
HOLD_AFTER_S = 1.0
MISSION_POLL_S = 0.2
SAFE_MODE_TIMEOUT_S = 4.0
COUNTER_SYNC_S = 0.5
BATTERY_POLL_S = 0.5


def run(config: AgentConfig) -> int:
    """Run the agent until SIGTERM/SIGINT; exit code 0 on a clean stop."""
    setup_logging("agent", config.uas, config.log_level)
    try:
        security = from_environment(os.environ, uas=config.uas)
    except PkiError as error:
        print(f"radswarm agent: {error}", file=sys.stderr)
        return 2
    trust = security[1] if security is not None else None
    identity = ServiceIdentity("agent", config.fleet, config.uas)
    return run_event_loop(serve(identity, Agent(config, trust).run, router=config.router))


def state_directory(config: AgentConfig) -> Path:
    """`--state-dir`, else systemd's `$STATE_DIRECTORY` (its first entry), else the current
    directory (as fusion's store)."""
    if config.state_dir:
        return Path(config.state_dir)
    return Path(os.environ.get("STATE_DIRECTORY", ".").split(":")[0])


class Agent:
    """The wiring of one UAS: mission → flight phases; swarm commands → planner → autopilot."""

    def __init__(self, config: AgentConfig, trust: TrustStore | None = None) -> None:
        self.config = config
        self.trust = trust
        """Verifies commands and missions; None on the insecure mesh (nothing is verified)."""
        self.auth_counters: Counter[str] = Counter()
        self.replay = ReplayFile(replay_path(state_directory(config), config.uas))
        self.started_ns = time.time_ns()
        self.fleet: str = config.fleet
        self.uas: str = config.uas
        self.phase = "waiting for the mission"
        self.error = ""
        self.datum_note = ""
        self.link: AutopilotLink | None = None
        self.last_command_mono: float | None = None
        self.flight_start_mono = 0.0
        self.in_control = False
        """True from takeoff until LAND/RTL is commanded: the vehicle flies on our setpoints."""
        self.rt: ServiceRuntime | None = None
        self.battery_note = ""
        """Why this drone left the formation on its own (its battery), while it is out of it."""
        self.launch_enu: tuple[float, float] | None = None
        """Where the current flight took off (fleet ENU): the home RTL returns to."""

    # --- lifecycle ------------------------------------------------------------------------------

    async def run(self, rt: ServiceRuntime) -> None:
        """The service's main coroutine (see the module docstring)."""
        self.rt = rt
        rt.add_health_check(self.health)
        watch = MissionWatch(rt, self.fleet, self.trust)
        mission = await watch.current()
        datum = Datum(mission.datum_lat_deg, mission.datum_lon_deg, mission.datum_alt_m)
        clock = SystemClock()
        source = MavlinkSource(
            self.config.autopilot,
            self.uas,
            datum,
            clock,
            keep_fixes=False,
            messages=(*CONTROL_MESSAGES, "SYS_STATUS", "BATTERY_STATUS"),  # the reserve
        )
        planner = SetpointPlanner(
            self.uas,
            mission.geofence,
            max_speed_mps=mission.max_speed_mps,
            hold_after_ns=round(HOLD_AFTER_S * 1e9),
            mission_id=mission.mission_id,
            on_abort=mission.on_abort,
        )
        self.restore_replay(rt, planner)
        link = AutopilotLink(source, planner, datum, clock, rate_hz=SETPOINT_RATE_HZ)
        self.link = link
        probe = PreflightProbe(
            rt,
            self.fleet,
            self.uas,
            link,
            watch,
            expected_services=self.config.expect_service or DEFAULT_EXPECTED_SERVICES,
            store_path=Path(self.config.store or f"fused-{self.uas}.sqlite"),
            home=self.home,
            flying=lambda: self.in_control,
        )
        await source.start()
        try:
            async with asyncio.TaskGroup() as group:
                group.create_task(probe.run())  # answers "no heartbeat" while connecting
                self.phase = "connecting to the autopilot"
                while True:
                    try:
                        flavour = await link.connect(timeout_s=5.0)
                        break
                    except TimeoutError as error:
                        log.warning(str(error))
                rt.declare_token(keys.uas_alive(self.fleet, self.uas))
                log.info("autopilot link up", extra={"fields": {"flavour": flavour}})
                commands = rt.subscribe(keys.swarm_cmd(self.fleet), SwarmCommand)
                group.create_task(watch.follow())
                group.create_task(self.feed(rt, link, commands))
                group.create_task(self.sync_counters(rt, link))
                group.create_task(self.fly(link, watch, datum))
        finally:
            await self.make_safe(link)
            await source.stop()
            self.save_replay(rt, planner, None)

    async def make_safe(self, link: AutopilotLink) -> None:
        """On the way out: an armed vehicle under our control is left in LOITER / HOLD."""
        st = link.source.state
        ours = st.armed and st.mode in ("GUIDED", "OFFBOARD")
        # the HEARTBEAT that says "armed" comes at 1 Hz: trust our own phase as well
        if st.heartbeat_ns is None or not (ours or self.in_control):
            return
        try:
            mode = await asyncio.wait_for(link.hold_mode(), SAFE_MODE_TIMEOUT_S)
            log.info("left the vehicle holding", extra={"fields": {"mode": mode}})
        except (AutopilotError, TimeoutError) as error:
            fields = {"reason": str(error)}
            log.error("could not put the vehicle in a hold mode", extra={"fields": fields})

    # --- commands -------------------------------------------------------------------------------

    def restore_replay(self, rt: ServiceRuntime, planner: SetpointPlanner) -> None:
        """The last run's replay gate, and this run's start as the floor (see the docstring)."""
        try:
            state = load_state(self.replay.path) or ReplayState()
        except ReplayStateError as error:
            rt.count("replay_state_errors")
            log.error("replay state unusable", extra={"fields": {"reason": str(error)}})
            state = ReplayState()
        planner.restore(dict(state.last_seqs), max(state.last_t_ns, self.started_ns))

    def save_replay(
        self, rt: ServiceRuntime, planner: SetpointPlanner, now_s: float | None
    ) -> None:
        """Persist the gate (rate-bounded while flying; `now_s` None: now, at shutdown)."""
        state = ReplayState(last_seqs=planner.last_seqs, last_t_ns=planner.last_t_ns)
        try:
            if now_s is None:
                self.replay.save(state)
            else:
                self.replay.save_if_due(state, now_s)
        except OSError as error:
            rt.count("replay_state_errors")
            log.error(
                "cannot write the replay state",
                extra={"fields": {"path": str(self.replay.path), "reason": str(error)}},
            )

    async def feed(
        self, rt: ServiceRuntime, link: AutopilotLink, commands: Subscription[SwarmCommand]
    ) -> None:
        """Offer every authentic swarm command to the planner (rejections are counted)."""
        async for received in commands:
            cmd = received.message
            reason = None
            if self.trust is not None:
                reason = self.trust.verify(cmd, received.payload, link.fleet_now_ns())
                if reason is not None:
                    self.auth_counters[f"rejected_{reason}"] += 1
            if reason is None:
                reason = link.offer(cmd)
            if reason is None:
                self.last_command_mono = time.monotonic()
                self.save_replay(rt, link.planner, time.monotonic())
            else:
                log.debug(
                    "swarm command rejected",
                    extra={"fields": {"seq": cmd.seq, "signer": cmd.signer, "reason": reason}},
                )

    # --- flight phases --------------------------------------------------------------------------

    async def fly(self, link: AutopilotLink, watch: MissionWatch, datum: Datum) -> None:
        """Ground → takeoff → airborne → landing → ground, driven by the mission mode."""
        seen = 0
        while True:
            mission = await self._flying_mission(watch)
            self.apply(link, mission, datum)
            if mission.t_ns <= seen:  # a mission we already flew (or failed) to the end
                await self._next_mission(watch, seen)
                continue
            fraction = link.source.state.battery_fraction
            if below_reserve(fraction, mission.battery_reserve_fraction):
                self.leave_formation(reserve_reason(fraction, mission.battery_reserve_fraction))
                self.phase = "on the ground: no takeoff"
                seen = mission.t_ns
                continue
            self.rejoin_formation()
            self.phase = "taking off"
            self.launch_enu = self.home()
            self.flight_start_mono = time.monotonic()
            self.in_control = True
            takeoff = asyncio.ensure_future(link.start_flight(mission.altitude_m))
            try:
                interrupted = await self._until_mode_leaves(watch, takeoff, (*FLY_MODES, "hold"))
            except AutopilotError as error:
                self.in_control = False
                self.error = f"takeoff failed: {error}"
                log.error(self.error)
                seen = watch.mission.t_ns if watch.mission else mission.t_ns
                self.phase = "on the ground"
                continue
            self.error = ""
            if interrupted:
                current = watch.mission
                assert current is not None
                link.request_abort(self.abort_action(current))
                action = await link.stream()
            else:
                action = await self.airborne(link, watch, datum)
            self.in_control = False
            seen = watch.mission.t_ns if watch.mission else mission.t_ns
            self.phase = "landing" if action == "land" else "returning to launch"
            log.info("flight ends", extra={"fields": {"action": action}})
            while link.source.state.armed:
                await asyncio.sleep(0.1)
            self.phase = "on the ground"

    async def airborne(self, link: AutopilotLink, watch: MissionWatch, datum: Datum) -> str:
        """Stream until an abort; mission `hold` holds where the vehicle is. Returns land/rtl."""
        stop = asyncio.Event()
        stream = asyncio.ensure_future(link.stream(stop))
        holding: asyncio.Future[None] | None = None
        low = asyncio.ensure_future(self._until_battery_low(link, watch))
        try:
            while True:
                mission = watch.mission
                assert mission is not None
                self.apply(link, mission, datum)
                mode = self.mode_of(mission)
                if low.done():  # below the reserve: home alone, the others fly on
                    self.leave_formation(low.result())
                    mode = "abort"
                if mode == "abort":
                    if holding is not None:
                        holding.cancel()
                        stream = asyncio.ensure_future(link.stream())
                    link.request_abort("rtl" if low.done() else self.abort_action(mission))
                    return await stream
                if mode == "hold" and holding is None:
                    stop.set()
                    await stream
                    holding = asyncio.ensure_future(self.hold_here(link))
                    self.phase = "holding: mission hold"
                elif mode in FLY_MODES and holding is not None:
                    holding.cancel()
                    holding = None
                    stop = asyncio.Event()
                    stream = asyncio.ensure_future(link.stream(stop))
                if holding is None:
                    self.phase = "flying"
                changed = asyncio.ensure_future(self._next_mission(watch, mission.t_ns))
                waits = {changed, low, stream if holding is None else holding}
                done, _ = await asyncio.wait(waits, return_when=asyncio.FIRST_COMPLETED)
                if holding is not None and holding in done:
                    holding.result()  # the hold stream failed: raise it
                if low in done:
                    changed.cancel()
                    continue
                if changed not in done:
                    changed.cancel()
                    return stream.result()  # an abort from the swarm command stream
        finally:
            for task in (stream, holding, low):
                if task is not None and not task.done():
                    task.cancel()
                    with contextlib.suppress(asyncio.CancelledError):
                        await task

    async def _until_battery_low(self, link: AutopilotLink, watch: MissionWatch) -> str:
        """Return the reason once the battery stays below the mission's reserve."""
        reserve = ReserveWatch()
        while True:
            mission = watch.mission
            assert mission is not None
            fraction = link.source.state.battery_fraction
            if reserve.update(fraction, mission.battery_reserve_fraction, link.clock.time_ns()):
                return reserve_reason(fraction, mission.battery_reserve_fraction)
            await asyncio.sleep(BATTERY_POLL_S)

    def leave_formation(self, reason: str) -> None:
        """Out of the formation on our own: the brain sees the token, the operator the reason."""
        if not self.battery_note:
            log.warning("leaving the formation", extra={"fields": {"reason": reason}})
        self.battery_note = reason
        if self.rt is not None:
            self.rt.declare_token(keys.uas_returning(self.fleet, self.uas))

    def rejoin_formation(self) -> None:
        """A new flight with enough battery: back in the formation."""
        if self.battery_note and self.rt is not None:
            self.rt.undeclare_token(keys.uas_returning(self.fleet, self.uas))
        self.battery_note = ""

    async def hold_here(self, link: AutopilotLink) -> None:
        """Stream the position where the hold began, zero velocity (mission `hold`)."""
        pos = link.position_enu() or (0.0, 0.0, 0.0)
        hold = Setpoint(*pos, hold=True, reason="mission_hold")
        while True:
            link.send_setpoint(hold)
            await asyncio.sleep(1.0 / link.rate_hz)

    def home(self) -> tuple[float, float] | None:
        """The launch point in flight, else where the vehicle stands now (fleet ENU)."""
        if self.in_control and self.launch_enu is not None:
            return self.launch_enu
        pos = self.link.position_enu() if self.link is not None else None
        return None if pos is None else (pos[0], pos[1])

    def mode_of(self, mission: Mission) -> str:
        """The mission's mode for this drone: `abort` once the operator recalled it."""
        return "abort" if mission.recall_of(self.uas) is not None else mission.mode

    def abort_action(self, mission: Mission) -> AbortAction:
        """How this drone ends an abort: its recall's action, else the mission's `on_abort`."""
        return mission.recall_of(self.uas) or mission.on_abort

    def apply(self, link: AutopilotLink, mission: Mission, datum: Datum) -> None:
        """Mission parameters that may change in flight go to the planner at once."""
        planner = link.planner
        planner.geofence = mission.geofence
        planner.max_speed_mps = mission.max_speed_mps
        planner.mission_id = mission.mission_id
        planner.on_abort = self.abort_action(mission)
        new = (mission.datum_lat_deg, mission.datum_lon_deg, mission.datum_alt_m)
        running = (datum.lat_deg, datum.lon_deg, datum.alt_m)
        self.datum_note = "" if new == running else f"mission datum {new}: restart to apply"

    async def _flying_mission(self, watch: MissionWatch) -> Mission:
        """The current mission once its mode is one of FLY_MODES (on the ground meanwhile)."""
        while True:
            mission = watch.mission
            if mission is not None and self.mode_of(mission) in FLY_MODES:
                return mission
            self.phase = "on the ground"
            await self._next_mission(watch, mission.t_ns if mission else 0)

    async def _next_mission(self, watch: MissionWatch, after_t_ns: int) -> Mission:
        """Wait for a mission newer than `after_t_ns` (polled too: no change is ever missed)."""
        while watch.mission is None or watch.mission.t_ns <= after_t_ns:
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(watch.changed(), MISSION_POLL_S)
        return watch.mission

    async def _until_mode_leaves(
        self, watch: MissionWatch, work: Awaitable[None], modes: tuple[str, ...]
    ) -> bool:
        """Run `work`; True (and `work` cancelled) if the mission mode leaves `modes` first."""
        task = asyncio.ensure_future(work)
        try:
            while not task.done():
                mission = watch.mission
                if mission is not None and self.mode_of(mission) not in modes:
                    return True
                await asyncio.wait({task}, timeout=MISSION_POLL_S)
            task.result()
            return False
        finally:
            if not task.done():
                task.cancel()
                with contextlib.suppress(asyncio.CancelledError):
                    await task

    # --- health ---------------------------------------------------------------------------------

    def health(self) -> tuple[HealthStatus, str]:
        """Degraded without autopilot heartbeat, while holding for lack of commands, on errors."""
        link = self.link
        details = [self.phase]
        status: HealthStatus = "ok"
        if link is not None:
            st = link.source.state
            if st.heartbeat_ns is not None:
                silent_s = (link.clock.time_ns() - st.heartbeat_ns) * 1e-9
                if silent_s > HEARTBEAT_LOST_S:
                    status = "degraded"
                    details.append(f"no autopilot heartbeat for {silent_s:.1f} s")
            elif self.phase == "connecting to the autopilot":
                status = "degraded"
                details.append(f"no autopilot heartbeat on {self.config.autopilot}")
            sp = link.last_setpoint
            if self.phase == "flying" and sp is not None and sp.hold:
                status = "degraded"
                since = self.last_command_mono
                if since is None or since < self.flight_start_mono:
                    since = self.flight_start_mono
                details[0] = f"holding: no swarm command for {time.monotonic() - since:.1f} s"
        if self.error:
            status = "degraded"
            details.append(self.error)
        if self.datum_note:
            status = "degraded"
            details.append(self.datum_note)
        if self.battery_note:
            status = "degraded"
            details.append(f"out of the formation: {self.battery_note}")
        return status, "; ".join(details)

    async def sync_counters(self, rt: ServiceRuntime, link: AutopilotLink) -> None:
        """Copy planner, link and MAVLink counters into the runtime (as deltas)."""
        while True:
            groups = (
                ("planner", link.planner.counters),
                ("link", link.counters),
                ("nav", link.source.counters),
                ("auth", self.auth_counters),
            )
            for prefix, counters in groups:
                rt.mirror_counters(prefix, counters)
            await asyncio.sleep(COUNTER_SYNC_S)
