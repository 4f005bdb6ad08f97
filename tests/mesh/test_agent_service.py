"""The agent service as a process on the mesh, flying the autopilot emulator on loopback UDP.

The emulator runs in the test process (the agent connects to its port with `udpout:`), the
mission is served by a `MissionServer` in the test, and the test plays the brain: it publishes
`SwarmCommand`s on `rs/{f}/swarm/cmd` at 10 Hz.
"""

from __future__ import annotations

import asyncio
import math
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import msgspec
import numpy as np
import pytest
import zenoh

from services.sim.autopilot import AutopilotEmulator
from shared import keys
from shared.geo import Datum
from shared.mesh.profiles import client_config
from shared.mesh.runtime import ServiceIdentity, ServiceRuntime
from shared.messages import Geofence, Health, Mission, Slot, SwarmCommand
from shared.mission import MissionServer

pytestmark = pytest.mark.mesh

REPO = Path(__file__).resolve().parents[2]
FLEET, UAS = "test", "u1"
DATUM = Datum(47.3977, 8.5456, 488.0)
HOME_ENU = (5.0, -3.0, 2.0)
ALTITUDE_M = 4.0  # above the datum: 2 m above home


def mission(t_ns: int, mode: str = "seek") -> Mission:
    fence = Geofence(min_east_m=-50, min_north_m=-50, max_east_m=50, max_north_m=50)
    return Mission(
        t_ns=t_ns,
        seq=0,
        fleet_id=FLEET,
        mission_id="m1",
        mode=mode,
        datum_lat_deg=DATUM.lat_deg,
        datum_lon_deg=DATUM.lon_deg,
        datum_alt_m=DATUM.alt_m,
        altitude_m=ALTITUDE_M,
        max_speed_mps=3.0,
        geofence=fence,
        on_abort="land",
    )


def command(seq: int, center: tuple[float, float], vel_east_mps: float = 0.0) -> SwarmCommand:
    return SwarmCommand(
        t_ns=time.time_ns(),
        seq=seq,
        brain_id="brain",
        mode="seek",
        center_east_m=center[0],
        center_north_m=center[1],
        altitude_m=ALTITUDE_M,
        vel_east_mps=vel_east_mps,
        vel_north_mps=0.0,
        heading_rad=0.0,
        radius_m=1.0,
        spin_phase_rad=0.0,
        spin_rate_radps=0.0,
        slots=[Slot(uas_id=UAS, index=0, east_m=center[0] + 1.0, north_m=center[1])],
    )


async def until(predicate: Callable[[], bool], timeout_s: float, what: str, log: Path) -> None:
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError(f"{what} not within {timeout_s} s; agent log:\n{log.read_text()}")
        await asyncio.sleep(0.05)


async def test_agent_takes_off_follows_holds_and_lands_on_abort(
    router: str, tmp_path: Path
) -> None:
    loop = asyncio.get_running_loop()
    home = tuple(float(v) for v in DATUM.from_enu(HOME_ENU))
    emu = AutopilotEmulator(4, home, seed=5)  # type: ignore[arg-type]
    await emu.start()
    session = zenoh.open(client_config(router))
    rt = ServiceRuntime(ServiceIdentity("brain", FLEET), session, loop)
    server = MissionServer(rt, mission(time.time_ns()))
    alive = rt.watch_liveliness(keys.uas_alive(FLEET, UAS))
    health = rt.subscribe(keys.health(FLEET, UAS), Health)
    cmds = rt.publisher(keys.swarm_cmd(FLEET), SwarmCommand)
    log = tmp_path / "agent.log"
    argv = [sys.executable, "-m", "services", "agent", "--uas", UAS, "--fleet", FLEET]
    argv += ["--autopilot", f"udpout:127.0.0.1:{emu.local_address[1]}", "--router", router]
    argv += ["--state-dir", str(tmp_path)]

    def spawn() -> subprocess.Popen[bytes]:
        with log.open("ab") as out:
            return subprocess.Popen(
                argv, cwd=REPO, env={**os.environ, "PYTHONPATH": str(REPO)}, stdout=out,
                stderr=subprocess.STDOUT,
            )  # fmt: skip

    proc = spawn()
    try:
        change = await alive.get(timeout_s=15.0)
        assert change.alive and change.key == keys.uas_alive(FLEET, UAS)

        # --- arms, GUIDED, takes off to the mission altitude ----------------------------
        await until(lambda: emu.armed and emu.mode_name == "GUIDED", 8.0, "armed GUIDED", log)
        await until(
            lambda: abs(emu.true_position_enu(DATUM)[2] - ALTITUDE_M) < 0.3, 8.0, "takeoff", log
        )

        # --- follows the swarm commands: converges to its (moving) slot -----------------
        seq, center = 0, (HOME_ENU[0] + 1.0, HOME_ENU[1] + 1.5)
        slot = (center[0] + 1.0, center[1])

        async def brain(seconds: float, vel_east_mps: float = 0.0) -> None:
            nonlocal seq, center, slot
            for _ in range(round(seconds * 10)):
                cmds.put(command(seq, center, vel_east_mps))
                seq += 1
                await asyncio.sleep(0.1)
                center = (center[0] + 0.1 * vel_east_mps, center[1])
                slot = (center[0] + 1.0, center[1])

        await brain(3.0)
        e, n, u = emu.true_position_enu(DATUM)
        assert math.hypot(e - slot[0], n - slot[1]) < 0.3 and abs(u - ALTITUDE_M) < 0.3
        await brain(1.0, vel_east_mps=0.5)  # the slot moves east: the target moves with it
        assert emu.vel_ff[1] == pytest.approx(0.5, abs=0.05)  # NED: east feed-forward

        # --- no more commands: holds within 1 s where it is --------------------------------
        t_stop = time.monotonic()
        await until(lambda: np.all(emu.vel_ff == 0.0), 2.0, "hold (zero velocity)", log)
        assert time.monotonic() - t_stop < 1.3
        target = emu.pos_target.copy()
        await asyncio.sleep(0.5)
        assert np.allclose(emu.pos_target, target)  # the hold point stays
        hold_e, hold_n = float(target[1]), float(target[0])  # NED about home
        e, n, _ = emu.true_position_enu()
        assert math.hypot(e - hold_e, n - hold_n) < 0.3  # ... and it is where the vehicle is
        h = None
        deadline = time.monotonic() + 3.0
        while time.monotonic() < deadline:
            h = (await health.get(timeout_s=3.0)).message
            if h.service == "agent" and "holding" in h.detail:
                break
        assert h is not None and h.status == "degraded"
        assert "holding: no swarm command for" in h.detail
        assert h.counters["planner:accepted"] >= 35

        # --- mission abort: lands -------------------------------------------------------
        server.put(msgspec.structs.replace(server.mission, t_ns=time.time_ns(), mode="abort"))
        await until(lambda: emu.mode_name == "LAND", 3.0, "LAND mode", log)
        await until(lambda: not emu.armed, 8.0, "touchdown and disarm", log)
        assert emu.true_position_enu(DATUM)[2] == pytest.approx(HOME_ENU[2], abs=0.05)

        # --- a new mission flies again; SIGTERM leaves it holding in LOITER ----------------
        server.put(msgspec.structs.replace(server.mission, t_ns=time.time_ns(), mode="seek"))
        await until(lambda: emu.armed and emu.pos_ned[2] < -1.0, 8.0, "second takeoff", log)
        proc.send_signal(signal.SIGTERM)
        assert await asyncio.to_thread(proc.wait, 10) == 0
        assert emu.mode_name == "LOITER" and emu.armed
        change = await alive.get(timeout_s=3.0)
        assert not change.alive

        # --- restarted in the air: resumes in GUIDED without a takeoff, then SIGTERM again --
        proc = spawn()
        assert (await alive.get(timeout_s=15.0)).alive
        sent = emu.counters["setpoints"]
        await until(lambda: emu.mode_name == "GUIDED", 8.0, "GUIDED again in the air", log)
        await until(lambda: emu.counters["setpoints"] > sent + 10, 3.0, "setpoints again", log)
        assert emu.armed and emu.pos_ned[2] < -1.0
        proc.send_signal(signal.SIGTERM)
        assert await asyncio.to_thread(proc.wait, 10) == 0
        assert emu.mode_name == "LOITER" and emu.armed
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(5)
        rt.close()
        await emu.stop()
