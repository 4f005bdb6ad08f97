"""Trust no relay: forged commands and missions injected at a drone router move no drone.

The agent runs as its own process in the secure profile (`--pki`, `drone-u1`) behind a drone
router that connects to the ground router, flying the MAVLink autopilot emulator. The test
plays the real brain (`brain-b1`, signing, through the ground router) and the ground station
(`ground-gs`, serving the signed mission). The attacker is the weak point the drone router
must admit: a ground identity, which may relay `swarm/**` and the mission there. It injects,
interleaved with the real brain's commands: unsigned commands with seq 2^62, commands signed
with a brain key of another CA, by the view identity and by the ground identity, a real
command with its slot altered, a command validly signed by the brain but with seq 2^62, and
unsigned and view-signed abort missions. The vehicle's position target never leaves the real
brain's slot, the planner accepts no more commands than the real brain sent, every forgery is
counted by reason, and afterwards the real brain still moves the drone.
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
import pytest

from services.sim.autopilot import AutopilotEmulator
from services.swarm_ctrl.replay_state import load_state, replay_path
from shared import keys, pki
from shared.geo import Datum
from shared.mesh.codec import encode
from shared.mesh.runtime import ServiceIdentity, ServiceRuntime
from shared.messages import Geofence, Health, Mission, Slot, SwarmCommand
from shared.mission import MissionServer
from shared.signing import SigningKey, sign

from .conftest import FLEET, NOW, Mesh

pytestmark = [pytest.mark.mesh, pytest.mark.timeout(180)]

REPO = Path(__file__).resolve().parents[2]
UAS = "u1"
DATUM = Datum(47.3977, 8.5456, 488.0)
HOME_ENU = (5.0, -3.0, 2.0)
ALTITUDE_M = 4.0
SLOT_A = (7.0, -1.0)
SLOT_B = (27.0, -1.0)  # where every forgery points
SLOT_C = (5.0, 1.0)


def mission(t_ns: int, mode: str = "seek") -> Mission:
    fence = Geofence(min_east_m=-50, min_north_m=-50, max_east_m=50, max_north_m=50)
    return Mission(
        t_ns=t_ns, seq=0, fleet_id=FLEET, mission_id="m1", mode=mode,
        datum_lat_deg=DATUM.lat_deg, datum_lon_deg=DATUM.lon_deg, datum_alt_m=DATUM.alt_m,
        altitude_m=ALTITUDE_M, max_speed_mps=3.0, geofence=fence, on_abort="land",
    )  # fmt: skip


def command(
    slot: tuple[float, float], brain_id: str = "b1", seq: int | None = None
) -> SwarmCommand:
    t_ns = time.time_ns()
    return SwarmCommand(
        t_ns=t_ns, seq=t_ns // 1_000_000 if seq is None else seq, brain_id=brain_id,
        mission_id="m1", mode="seek", center_east_m=slot[0] - 1.0, center_north_m=slot[1],
        altitude_m=ALTITUDE_M, vel_east_mps=0.0, vel_north_mps=0.0, heading_rad=0.0,
        radius_m=1.0, spin_phase_rad=0.0, spin_rate_radps=0.0,
        slots=[Slot(uas_id=UAS, index=0, east_m=slot[0], north_m=slot[1])],
    )  # fmt: skip


async def until(predicate: Callable[[], bool], timeout_s: float, what: str, log: Path) -> None:
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError(f"{what} not within {timeout_s} s; agent log:\n{log.read_text()}")
        await asyncio.sleep(0.05)


def target_enu(emu: AutopilotEmulator) -> tuple[float, float]:
    """The emulator's position target (NED about home) in fleet ENU."""
    assert emu.pos_target is not None
    north, east, _ = emu.pos_target.tolist()
    return HOME_ENU[0] + east, HOME_ENU[1] + north


async def test_forged_commands_and_missions_move_no_drone_and_lock_nobody_out(
    mesh: Mesh, pki_dir: Path, tmp_path: Path
) -> None:
    loop = asyncio.get_running_loop()
    ground = mesh.router("ground", "g0")
    drone_router = mesh.router("drone", UAS, connect=(ground,))
    keys_of = {cn: SigningKey.load(pki_dir, *cn.split("-"), now=NOW) for cn in
               ("brain-b1", "ground-gs", "view-v1")}  # fmt: skip
    other = tmp_path / "other-ca"
    pki.init_ca(other, FLEET, now=NOW)
    pki.issue(other, "brain", "b1", now=NOW)
    impostor = SigningKey.load(other, "brain", "b1", now=NOW)

    home = tuple(float(v) for v in DATUM.from_enu(HOME_ENU))
    emu = AutopilotEmulator(4, home, seed=5)  # type: ignore[arg-type]
    await emu.start()
    station = ServiceRuntime(
        ServiceIdentity("ground-station", FLEET), mesh.client("ground", "gs", ground), loop
    )
    MissionServer(station, mission(time.time_ns()), keys_of["ground-gs"]).put()
    alive = station.watch_liveliness(keys.uas_alive(FLEET, UAS))
    health = station.subscribe(keys.health(FLEET, UAS), Health)
    brain = ServiceRuntime(ServiceIdentity("b1", FLEET), mesh.client("brain", "b1", ground), loop)
    commands = brain.publisher(keys.swarm_cmd(FLEET), SwarmCommand)
    relay = mesh.client("ground", "gs", drone_router)  # the attacker, at the drone router

    log = tmp_path / "agent.log"
    state_dir = tmp_path / "state"
    argv = [sys.executable, "-m", "services", "agent", "--uas", UAS, "--fleet", FLEET,
            "--router", drone_router, "--pki", str(pki_dir), "--identity", f"drone-{UAS}",
            "--autopilot", f"udpout:127.0.0.1:{emu.local_address[1]}",
            "--state-dir", str(state_dir)]  # fmt: skip
    with log.open("ab") as out:
        proc = subprocess.Popen(
            argv, cwd=REPO, env={**os.environ, "PYTHONPATH": str(REPO)}, stdout=out,
            stderr=subprocess.STDOUT,
        )  # fmt: skip
    real_sent = 0
    real_slot = SLOT_A
    last_real: list[SwarmCommand] = []

    async def real_brain() -> None:
        """The real brain at 10 Hz, towards `real_slot`."""
        nonlocal real_sent
        while True:
            signed = sign(command(real_slot), keys_of["brain-b1"])
            commands.put(signed)
            real_sent += 1
            last_real[:] = [signed]
            await asyncio.sleep(0.1)

    def near(slot: tuple[float, float]) -> Callable[[], bool]:
        return lambda: math.dist(emu.true_position_enu(DATUM)[:2], slot) < 0.3

    brain_task: asyncio.Task[None] | None = None

    try:
        assert (await alive.get(timeout_s=20.0)).alive
        await until(lambda: emu.armed and emu.mode_name == "GUIDED", 10.0, "armed GUIDED", log)
        await until(
            lambda: abs(emu.true_position_enu(DATUM)[2] - ALTITUDE_M) < 0.3, 10.0, "takeoff", log
        )
        brain_task = asyncio.create_task(real_brain())
        await until(near(SLOT_A), 10.0, "at the real brain's slot A", log)

        forged_missions = [
            mission(time.time_ns(), "abort"),  # unsigned
            sign(mission(time.time_ns(), "abort"), keys_of["view-v1"]),
        ]
        worst_m = 0.0
        for _ in range(15):  # 1.5 s of attacks, interleaved with the real brain
            altered = msgspec.structs.replace(
                last_real[0], slots=[Slot(uas_id=UAS, index=0, east_m=SLOT_B[0], north_m=SLOT_B[1])]
            )
            forgeries = [
                command(SLOT_B, seq=2**62),  # unsigned: the lock-out of the report
                sign(command(SLOT_B), impostor),  # brain-b1, but not our CA's
                sign(command(SLOT_B, brain_id="v1"), keys_of["view-v1"]),
                sign(command(SLOT_B, brain_id="gs"), keys_of["ground-gs"]),
                altered,
                sign(command(SLOT_B, seq=2**62), keys_of["brain-b1"]),  # signed, seq ahead
            ]
            for forged in forgeries:
                relay.put(keys.swarm_cmd(FLEET), encode(forged))
            for forged_mission in forged_missions:
                relay.put(keys.mission(FLEET), encode(forged_mission))
            for _ in range(10):
                worst_m = max(worst_m, math.dist(target_enu(emu), SLOT_A))
                await asyncio.sleep(0.01)
        assert worst_m < 0.5, f"the position target moved {worst_m:.2f} m from the real slot"
        assert emu.mode_name == "GUIDED" and emu.armed  # no forged abort landed it

        real_slot = SLOT_C  # the real brain is not locked out: the drone goes to slot C
        await until(near(SLOT_C), 10.0, "at the real brain's slot C", log)

        counters: dict[str, int] = {}
        deadline = time.monotonic() + 5.0
        while time.monotonic() < deadline:
            h = (await health.get(timeout_s=3.0)).message
            if h.service == "agent":
                counters = h.counters
                if counters.get("planner:accepted", 0) >= real_sent - 5:
                    break
        brain_task.cancel()
        assert 0 < counters["planner:accepted"] <= real_sent
        for name in ("auth:rejected_unsigned", "auth:rejected_bad_signature",
                     "auth:rejected_not_allowed", "planner:rejected_seq_ahead",
                     "mission_rejected_unsigned", "mission_rejected_not_allowed"):  # fmt: skip
            assert counters.get(name, 0) >= 10, (name, counters)

        proc.send_signal(signal.SIGTERM)
        assert await asyncio.to_thread(proc.wait, 15) == 0
        state = load_state(replay_path(state_dir, UAS))  # kept for the next start
        assert state is not None and state.last_seqs["b1"] >= time.time_ns() // 1_000_000 - 5_000
    finally:
        if brain_task is not None:
            brain_task.cancel()
        if proc.poll() is None:
            proc.kill()
            proc.wait(5)
        brain.close()
        station.close()
        await emu.stop()
