"""Forged, replayed and impossible swarm commands move no drone; setpoints never leave the fence.

Pure planner tests (every rejection reason, and a property over adversarial command streams),
then one flight against the MAVLink autopilot emulator: after a good command, a stream of bad
ones leaves the vehicle's position target where the good one put it.
"""

from __future__ import annotations

import asyncio
import dataclasses
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from services.swarm_ctrl.setpoints import SetpointPlanner
from shared.messages import Geofence, Slot, SwarmCommand

FENCE = Geofence(min_east_m=-50, min_north_m=-50, max_east_m=50, max_north_m=50, max_up_m=40)
T = 1_800_000_000 * 10**9
UAS = "u1"


def command(seq: int, t_ns: int = T, east_m: float = 10.0, **kw: object) -> SwarmCommand:
    fields: dict[str, object] = dict(
        brain_id="b1",
        mission_id="m1",
        mode="contour",
        center_east_m=east_m - 2.0,
        center_north_m=0.0,
        altitude_m=10.0,
        vel_east_mps=0.0,
        vel_north_mps=0.0,
        heading_rad=0.0,
        radius_m=2.0,
        spin_phase_rad=0.0,
        spin_rate_radps=0.0,
        slots=[Slot(uas_id=UAS, index=0, east_m=east_m, north_m=0.0)],
    )
    fields.update(kw)
    return SwarmCommand(t_ns=t_ns, seq=seq, **fields)  # type: ignore[arg-type]


def planner() -> SetpointPlanner:
    return SetpointPlanner(UAS, FENCE, max_speed_mps=5.0, mission_id="m1")


BAD = {
    "replay": command(1, T + 50_000_000, east_m=40.0),  # seq 1 again, newer time
    "older replay": command(0, T + 50_000_000, east_m=40.0),
    "wrong_mission": command(2, T + 50_000_000, east_m=40.0, mission_id="other"),
    "stale": command(3, T - 2_000_000_000, east_m=40.0),
    "future": command(4, T + 5_000_000_000, east_m=40.0),
    "impossible speed": command(5, T + 50_000_000, east_m=40.0, vel_east_mps=50.0),
    "above the fence": command(6, T + 50_000_000, east_m=40.0, altitude_m=80.0),
    "non-finite": command(7, T + 50_000_000, east_m=math.nan),
    "no slot": command(8, T + 50_000_000, slots=[Slot(uas_id="u2", index=0, east_m=40, north_m=0)]),
}


def test_bad_commands_leave_the_setpoint_where_the_good_one_put_it() -> None:
    p = planner()
    assert p.offer(command(1), T) is None
    good = p.setpoint(T + 60_000_000, (0.0, 0.0, 10.0))
    for name, bad in BAD.items():
        assert p.offer(bad, T + 60_000_000) is not None, name
    assert p.setpoint(T + 60_000_000, (0.0, 0.0, 10.0)) == good
    assert p.counters["accepted"] == 1
    rejected = sum(v for k, v in p.counters.items() if k.startswith("rejected_"))
    assert rejected == len(BAD)


def test_a_slot_outside_the_fence_is_clamped_counted_and_logged(
    caplog: pytest.LogCaptureFixture,
) -> None:
    p = planner()
    assert p.offer(command(1, east_m=49.0, center_east_m=47.0, vel_east_mps=3.0), T) is None
    with caplog.at_level("WARNING"):
        for k in range(5):  # the slot moves out at 3 m/s
            sp = p.setpoint(T + (k + 1) * 200_000_000, (45.0, 0.0, 10.0))
    assert sp.clamped and sp.east_m == 50.0 and sp.vel_east_mps == 0.0
    assert p.counters["clamped"] == 4  # 49.6 m is inside; 50.2 m and beyond are not
    assert [r.message for r in caplog.records] == ["setpoint clamped to the geofence"]


_coord = st.floats(-1e7, 1e7, allow_nan=False)


@st.composite
def adversarial(draw: st.DrawFn) -> tuple[SwarmCommand, int]:
    now = T + draw(st.integers(0, 5_000_000_000))
    cmd = SwarmCommand(
        t_ns=now + draw(st.integers(-3_000_000_000, 3_000_000_000)),
        seq=draw(st.integers(0, 20)),
        brain_id=draw(st.sampled_from(["b1", "b2"])),
        mission_id=draw(st.sampled_from(["m1", "", "m2"])),
        mode=draw(st.sampled_from(["seek", "contour", "hold", "abort"])),
        center_east_m=draw(_coord),
        center_north_m=draw(_coord),
        altitude_m=draw(st.floats(0.0, 1000.0)),
        vel_east_mps=draw(st.floats(-1000.0, 1000.0)),
        vel_north_mps=draw(st.floats(-1000.0, 1000.0)),
        heading_rad=0.0,
        radius_m=draw(st.floats(0.0, 1000.0)),
        spin_phase_rad=0.0,
        spin_rate_radps=draw(st.floats(-10.0, 10.0)),
        slots=[Slot(uas_id=UAS, index=0, east_m=draw(_coord), north_m=draw(_coord))],
        valid_for_s=draw(st.floats(0.01, 10.0)),
    )
    return cmd, now


@settings(max_examples=200, deadline=None)
@given(st.lists(adversarial(), min_size=1, max_size=20))
def test_no_command_stream_puts_a_setpoint_outside_the_fence(stream) -> None:
    p = planner()
    for cmd, now in sorted(stream, key=lambda c: c[1]):
        p.offer(cmd, now)
        sp = p.setpoint(now, (0.0, 0.0, 10.0))
        if sp.abort is not None:
            continue
        values = dataclasses.astuple(sp)[:6]
        assert all(math.isfinite(v) for v in values)
        assert FENCE.min_east_m <= sp.east_m <= FENCE.max_east_m
        assert FENCE.min_north_m <= sp.north_m <= FENCE.max_north_m
        assert p.min_up_m <= sp.up_m <= FENCE.max_up_m


# --- against the autopilot emulator -------------------------------------------------------


async def test_replayed_and_forged_commands_do_not_move_the_emulated_vehicle() -> None:
    from services.sim.autopilot import AutopilotEmulator
    from services.swarm_ctrl.autopilot_link import AutopilotLink
    from shared.clock import SystemClock
    from shared.geo import Datum
    from shared.mavlink.source import MavlinkSource

    datum = Datum(36.1, -115.1, 600.0)
    home = tuple(float(x) for x in datum.from_enu([0.0, 0.0, 0.0]))
    clock = SystemClock()
    src = MavlinkSource("udpin:127.0.0.1:0", UAS, datum, clock, timesync_period_s=0.1)
    await src.start()
    emu = AutopilotEmulator(3, home, outs=[("127.0.0.1", src.local_address[1])], seed=1)
    await emu.start()
    p = SetpointPlanner(UAS, FENCE, max_speed_mps=5.0, mission_id="m1")
    link = AutopilotLink(src, p, datum, clock)
    try:
        await link.connect(5.0)
        frame = await link.establish_frame(samples=5)
        await link.start_flight(altitude_m=4.0)
        stream = asyncio.create_task(link.stream())
        target = (3.0, 0.0, 4.0)

        def fresh(seq: int, **kw: object) -> SwarmCommand:
            kw.setdefault("east_m", target[0])
            return command(seq, link.fleet_now_ns(), altitude_m=4.0, **kw)  # type: ignore[arg-type]

        assert link.offer(fresh(1)) is None
        for k in range(8):  # 0.8 s of bad commands at 10 Hz, all towards east 40 m
            now = link.fleet_now_ns()
            for bad in (
                command(1, now, east_m=40.0, altitude_m=4.0),  # replayed seq
                command(100 + k, now, east_m=40.0, altitude_m=4.0, mission_id="forged"),
                command(200 + k, now - 3_000_000_000, east_m=40.0, altitude_m=4.0),  # stale
                command(300 + k, now, east_m=40.0, altitude_m=4.0, vel_east_mps=80.0),
            ):
                assert link.offer(bad) is not None
            await asyncio.sleep(0.1)
        wanted = frame.fleet_to_ned(target)
        assert emu.pos_target is not None
        assert math.dist(emu.pos_target.tolist(), wanted) < 0.5
        assert p.counters["accepted"] == 1
        stream.cancel()
        with pytest.raises(asyncio.CancelledError):
            await stream
    finally:
        await emu.stop()
        await src.stop()
