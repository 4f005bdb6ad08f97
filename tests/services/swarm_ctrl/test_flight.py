"""End to end on loopback UDP: the MAVLink source and the agent against the emulator."""

from __future__ import annotations

import asyncio
import math
import socket

import numpy as np
import pytest

from services.fusion.align import FusionConfig, FusionEngine
from services.sim.autopilot import AutopilotEmulator
from services.swarm_ctrl.autopilot_link import AutopilotError, AutopilotLink
from services.swarm_ctrl.setpoints import SetpointPlanner
from shared.clock import OffsetClock, SystemClock
from shared.mavlink.source import MavlinkSource
from shared.messages import Geofence, Slot, SwarmCommand
from tests.nav_helpers import DATUM, UAS, make_batch

HOME = DATUM.from_enu([5.0, -3.0, 2.0])
HOME = (float(HOME[0]), float(HOME[1]), float(HOME[2]))
COMPANION_OFFSET_NS = -37_000_000  # the companion clock runs 37 ms behind GPS time


async def take(src: MavlinkSource, n: int, timeout_s: float = 5.0) -> list:
    out = []

    async def run() -> None:
        async for fix in src.fixes():
            out.append(fix)
            if len(out) >= n:
                return

    await asyncio.wait_for(run(), timeout_s)
    return out


@pytest.fixture
async def rig():
    clock = OffsetClock(SystemClock(), COMPANION_OFFSET_NS)
    src = MavlinkSource("udpin:127.0.0.1:0", UAS, DATUM, clock, timesync_period_s=0.1)
    await src.start()
    emu = AutopilotEmulator(3, HOME, outs=[("127.0.0.1", src.local_address[1])], seed=2)
    await emu.start()
    yield src, emu, clock
    await emu.stop()
    await src.stop()


async def test_source_reads_20hz_rtk_fixes_with_clock_offset(rig) -> None:
    src, emu, _ = rig
    fixes = await take(src, 40)
    fixes = fixes[10:]  # after TIMESYNC has converged
    assert all(f.fix == "rtk_fixed" and f.uas_id == UAS for f in fixes)
    dt_ms = np.diff([f.t_ns for f in fixes]) / 1e6
    assert 40 < np.median(dt_ms) < 60
    e = np.array([f.east_m for f in fixes])
    assert abs(e.mean() - 5.0) < 0.01 and e.std() < 0.02
    f = fixes[-1]
    assert abs(f.clock_offset_ns + COMPANION_OFFSET_NS) <= f.clock_offset_unc_ns
    assert f.clock_offset_unc_ns < 3_000_000
    assert (f.mode, f.armed, f.battery_fraction) == ("STABILIZE", False, 1.0)
    assert src.counters["timesync_replies"] > 3 and src.counters["bad_data"] == 0
    assert emu.counters["timesync_answers"] >= src.counters["timesync_replies"]


async def test_garbage_and_crc_errors_on_the_port_are_survived(rig) -> None:
    src, emu, _ = rig
    await take(src, 3)
    attacker = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    good = emu.mav.gps_raw_int_encode(1, 6, 1, 1, 0, 0, 0, 0, 0, 0).pack(emu.mav)
    bad = bytearray(good)
    bad[-2] ^= 0x55
    for payload in (b"\xfd" + bytes(range(200)), bytes(bad), b"hello world"):
        attacker.sendto(payload, src.local_address)
    attacker.close()
    fixes = await take(src, 10)
    assert src.counters["bad_data"] >= 2 and src.counters["crc_errors"] >= 1
    assert all(f.fix == "rtk_fixed" for f in fixes)


async def test_rtk_loss_gps_loss_and_silent_link(rig) -> None:
    src, emu, clock = rig
    engine = FusionEngine(FusionConfig(uas_id=UAS, max_wait_ns=200_000_000), DATUM)
    for f in await take(src, 5):
        engine.on_fix(f)
    emu.set_gps("rtk_float")
    fixes = await take(src, 6)
    assert fixes[-1].fix == "rtk_float" and fixes[-1].h_acc_m == 0.25
    emu.set_gps("lost")
    before = src.counters["invalid_fixes"]
    await asyncio.sleep(0.3)
    assert src.counters["invalid_fixes"] > before and src._fixes.empty()
    emu.set_gps("rtk_fixed")
    for f in await take(src, 3):
        engine.on_fix(f)
    emu.silent = True
    await asyncio.sleep(0.2)
    while not src._fixes.empty():
        engine.on_fix(src._fixes.get_nowait())
    # a count batch during the silence: never extrapolated, flushed stale
    assert engine.on_batch(make_batch(clock.time_ns(), duration_ns=100_000_000)) is None
    await asyncio.sleep(0.4)
    (m,) = engine.flush(clock.time_ns())
    assert m.stale and "no_later_fix" in m.flags
    emu.silent = False
    assert len(await take(src, 3)) == 3


def command(link: AutopilotLink, seq: int, **kw) -> SwarmCommand:
    base = dict(
        brain_id="brain",
        mode="seek",
        center_east_m=8.0,
        center_north_m=-3.0,
        altitude_m=4.0,
        vel_east_mps=0.5,
        vel_north_mps=0.0,
        heading_rad=0.0,
        radius_m=1.0,
        spin_phase_rad=0.0,
        spin_rate_radps=0.0,
        slots=[Slot(uas_id=UAS, index=0, east_m=9.0, north_m=-3.0)],
    )
    base.update(kw)
    return SwarmCommand(t_ns=link.fleet_now_ns(), seq=seq, **base)


async def test_agent_flies_guided_follows_holds_and_lands(rig) -> None:
    src, emu, clock = rig
    fence = Geofence(min_east_m=-50, min_north_m=-50, max_east_m=50, max_north_m=50)
    link = AutopilotLink(src, SetpointPlanner(UAS, fence, max_speed_mps=5.0), DATUM, clock)
    assert await link.connect(5.0) == "ardupilot"
    frame = await link.establish_frame(samples=8)
    origin = frame.ned_to_fleet((0.0, 0.0, 0.0))
    assert math.dist(origin, (5.0, -3.0, 2.0)) < 0.02  # the EKF origin is home
    await link.start_flight(altitude_m=4.0)
    assert emu.mode_name == "GUIDED" and emu.armed
    stream = asyncio.create_task(link.stream())
    for k in range(25):  # 2.5 s of commands at 10 Hz, centre moving east at 0.5 m/s
        east = 4.0 + 0.05 * k  # the brain moves the centre; the agent interpolates between
        slot = [Slot(uas_id=UAS, index=0, east_m=east + 1.0, north_m=-3.0)]
        assert link.offer(command(link, k, center_east_m=east, slots=slot)) is None
        await asyncio.sleep(0.1)
    e, n, u = emu.true_position_enu(DATUM)
    sp = link.last_setpoint
    assert sp is not None and sp.reason == "follow" and sp.vel_east_mps == 0.5
    assert abs(n + 3.0) < 0.3 and abs(u - 4.0) < 0.3 and abs(e - 6.25) < 0.2  # on the moving slot
    await asyncio.sleep(1.3)  # no commands for > 1 s: hold where it is
    assert link.last_setpoint.hold and link.last_setpoint.reason == "stale"
    assert link.offer(command(link, 3)) == "replay"
    assert link.offer(command(link, 99, mode="abort", slots=[])) is None
    assert await asyncio.wait_for(stream, 3.0) == "land"
    await asyncio.sleep(0.2)
    assert emu.mode_name == "LAND"
    assert emu.counters["setpoints"] > 50 and emu.counters["setpoints_ignored"] == 0


async def test_refused_commands_raise_with_the_reason(rig) -> None:
    src, emu, clock = rig
    fence = Geofence(min_east_m=-50, min_north_m=-50, max_east_m=50, max_north_m=50)
    link = AutopilotLink(src, SetpointPlanner(UAS, fence, max_speed_mps=5.0), DATUM, clock)
    await link.connect(5.0)
    emu.set_gps("lost")
    with pytest.raises(AutopilotError, match="COMPONENT_ARM_DISARM refused: MAV_RESULT_FAILED"):
        await link.arm()
    with pytest.raises(AutopilotError, match="mode 'OFFBOARD'"):
        await link.set_mode("OFFBOARD")


async def test_fly_mission_from_a_command_stream_and_abort_to_rtl(rig) -> None:
    src, emu, clock = rig
    fence = Geofence(min_east_m=-50, min_north_m=-50, max_east_m=50, max_north_m=50)
    link = AutopilotLink(src, SetpointPlanner(UAS, fence, max_speed_mps=5.0), DATUM, clock)
    await link.connect(5.0)

    async def brain():
        for k in range(10):
            yield command(
                link,
                k,
                center_east_m=4.0,
                slots=[Slot(uas_id=UAS, index=0, east_m=5.0, north_m=-3.0)],
            )
            await asyncio.sleep(0.1)
        link.request_abort("rtl")
        await asyncio.sleep(10)

    assert await asyncio.wait_for(link.fly_mission(3.0, brain()), 20.0) == "rtl"
    assert emu.mode_name == "RTL" and link.planner.counters["accepted"] == 10
    with pytest.raises(ValueError, match="abort action"):
        link.request_abort("explode")  # type: ignore[arg-type]
