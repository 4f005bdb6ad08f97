"""The ArduPilot-Copter emulator's semantics, stepped without a network or a clock."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav2

from services.sim.autopilot import AutopilotEmulator, VehicleLimits
from shared.clock import ManualClock

HOME = (47.3977, 8.5456, 488.0)
GCS = mav2.MAVLink(None, srcSystem=255, srcComponent=190)


def emulator(**kw) -> tuple[AutopilotEmulator, list]:
    emu = AutopilotEmulator(1, HOME, clock=ManualClock(10**18), **kw)
    sent: list = []
    emu.send = sent.append  # capture instead of UDP
    return emu, sent


def command(emu: AutopilotEmulator, sent: list, cmd: int, *p: float) -> int:
    params = [*p, *([0.0] * (7 - len(p)))]
    emu.handle(GCS.command_long_encode(1, 1, cmd, 0, *params))
    ack = sent[-1]
    assert ack.get_type() == "COMMAND_ACK" and ack.command == cmd
    return ack.result


def guided_airborne(alt: float = 5.0, **kw) -> tuple[AutopilotEmulator, list]:
    emu, sent = emulator(**kw)
    assert command(emu, sent, mav2.MAV_CMD_DO_SET_MODE, 1, 4) == mav2.MAV_RESULT_ACCEPTED
    assert command(emu, sent, mav2.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mav2.MAV_RESULT_ACCEPTED
    assert command(emu, sent, mav2.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, alt) == 0
    for _ in range(100):
        emu.step(0.1)
    assert -emu.pos_ned[2] == pytest.approx(alt, abs=0.05)
    return emu, sent


def setpoint(emu, mask: int, pos=(0, 0, 0), vel=(0, 0, 0), frame=1) -> None:
    emu.handle(
        GCS.set_position_target_local_ned_encode(0, 1, 1, frame, mask, *pos, *vel, 0, 0, 0, 0, 0)
    )


def test_arming_needs_gps_and_takeoff_needs_guided() -> None:
    emu, sent = emulator()
    emu.set_gps("lost")
    assert command(emu, sent, 400, 1) == mav2.MAV_RESULT_FAILED
    emu.set_gps("rtk_fixed")
    assert command(emu, sent, 400, 1) == mav2.MAV_RESULT_ACCEPTED  # STABILIZE is armable
    assert command(emu, sent, 22, 0, 0, 0, 0, 0, 0, 5) == mav2.MAV_RESULT_FAILED
    assert command(emu, sent, 176, 1, 77) == mav2.MAV_RESULT_FAILED  # unknown mode
    assert command(emu, sent, 12345) == mav2.MAV_RESULT_UNSUPPORTED
    emu.handle(GCS.set_mode_encode(1, 1, 5))
    assert emu.mode_name == "LOITER" and sent[-1].command == mav2.MAVLINK_MSG_ID_SET_MODE


def test_takeoff_respects_the_climb_limit() -> None:
    emu, sent = emulator()
    command(emu, sent, 176, 1, 4)
    command(emu, sent, 400, 1)
    command(emu, sent, 22, 0, 0, 0, 0, 0, 0, 10.0)
    ups = []
    for _ in range(40):
        emu.step(0.1)
        ups.append(-emu.vel_ned[2])
    assert max(ups) <= 2.5 + 1e-9 and -emu.pos_ned[2] > 5.0


def test_position_setpoint_is_reached_within_speed_and_accel_limits() -> None:
    emu, _ = guided_airborne(limits=VehicleLimits(max_speed_mps=3.0, max_accel_mps2=2.0))
    setpoint(emu, 3576, pos=(30.0, 0.0, -5.0))
    speeds, prev = [], emu.vel_ned.copy()
    accels = []
    for _ in range(400):
        emu.step(0.05)
        speeds.append(float(np.hypot(*emu.vel_ned[:2])))
        accels.append(float(np.hypot(*(emu.vel_ned[:2] - prev[:2]))) / 0.05)
        prev = emu.vel_ned.copy()
        if _ % 20 == 0:
            setpoint(emu, 3576, pos=(30.0, 0.0, -5.0))  # keep it fresh
    assert max(speeds) <= 3.0 + 1e-9 and max(accels) <= 2.0 + 1e-6
    assert emu.pos_ned[0] == pytest.approx(30.0, abs=0.1)


def test_velocity_setpoint_times_out_after_3_s() -> None:
    emu, _ = guided_airborne()
    setpoint(emu, 3527, vel=(1.0, 0.0, 0.0))
    for _ in range(25):
        emu.step(0.1)
    assert emu.vel_ned[0] == pytest.approx(1.0, abs=0.05)  # still moving at 2.5 s
    for _ in range(40):
        emu.step(0.1)
    assert emu.counters["setpoint_timeouts"] == 1
    assert abs(emu.vel_ned[0]) < 0.05  # stopped where it was


def test_position_plus_velocity_and_ignored_setpoints() -> None:
    emu, _ = guided_airborne()
    setpoint(emu, 3520, pos=(1.0, 2.0, -5.0), vel=(0.5, 0.0, 0.0))
    assert emu.counters["setpoints"] == 1 and emu.vel_ff[0] == 0.5
    setpoint(emu, 3520, frame=mav2.MAV_FRAME_BODY_NED)
    setpoint(emu, 0b110111111111)  # neither position nor velocity
    setpoint(emu, 3576, pos=(math.nan, 0.0, 0.0))
    assert emu.counters["setpoints_ignored"] == 3
    emu.mode = 5  # LOITER: guided targets do not apply
    setpoint(emu, 3576, pos=(1.0, 1.0, -5.0))
    assert emu.counters["setpoints_ignored"] == 4


def test_land_descends_and_disarms() -> None:
    emu, sent = guided_airborne(alt=3.0)
    emu.pos_ned[:2] = (5.0, 5.0)
    assert command(emu, sent, mav2.MAV_CMD_NAV_LAND) == 0
    for _ in range(100):
        emu.step(0.1)
    assert not emu.armed and emu.pos_ned[2] == 0.0
    assert emu.pos_ned[:2] == pytest.approx([5.0, 5.0], abs=0.05)


def test_rtl_climbs_returns_and_lands() -> None:
    emu, sent = guided_airborne(alt=3.0)
    setpoint(emu, 3576, pos=(20.0, -10.0, -3.0))
    for _ in range(150):
        emu.step(0.1)
    assert command(emu, sent, mav2.MAV_CMD_NAV_RETURN_TO_LAUNCH) == 0
    peak = 0.0
    for _ in range(600):
        emu.step(0.1)
        peak = max(peak, -emu.pos_ned[2])
    assert peak == pytest.approx(15.0, abs=0.5)
    assert not emu.armed and np.hypot(*emu.pos_ned[:2]) < 0.5


def test_disarm_in_flight_is_refused_unless_forced() -> None:
    emu, sent = guided_airborne()
    assert command(emu, sent, 400, 0) == mav2.MAV_RESULT_FAILED
    assert command(emu, sent, 400, 0, 21196) == mav2.MAV_RESULT_ACCEPTED


def test_telemetry_messages_and_battery_drain() -> None:
    emu, sent = guided_airborne()
    sent.clear()
    emu.telemetry(tick=0)
    kinds = [m.get_type() for m in sent]
    for k in (
        "GPS_RAW_INT",
        "GLOBAL_POSITION_INT",
        "LOCAL_POSITION_NED",
        "ATTITUDE",
        "HEARTBEAT",
        "SYS_STATUS",
        "BATTERY_STATUS",
        "SYSTEM_TIME",
    ):
        assert k in kinds
    gps = sent[kinds.index("GPS_RAW_INT")]
    assert (gps.fix_type, gps.h_acc, gps.v_acc) == (6, 10, 15)
    assert emu.battery < 1.0
    emu.set_gps("rtk_float")
    sent.clear()
    emu.telemetry(tick=1)
    assert sent[0].fix_type == 5 and sent[0].h_acc == 250
    with pytest.raises(ValueError, match="gps state"):
        emu.set_gps("bogus")


def test_timesync_is_answered_with_boot_time() -> None:
    emu, sent = emulator()
    emu.clock.advance(2_000_000_000)
    emu.handle(GCS.timesync_encode(0, 42))
    assert (sent[-1].tc1, sent[-1].ts1) == (2_000_000_000, 42)
    emu.handle(GCS.timesync_encode(5, 43))  # a reply, not a request: ignored
    assert sent[-1].ts1 == 42


async def test_a_telemetry_tick_is_one_datagram_of_back_to_back_frames() -> None:
    """The receivers wake once per tick: every message of the tick in one UDP datagram."""
    import asyncio
    import socket

    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.bind(("127.0.0.1", 0))
    rx.setblocking(False)
    emu = AutopilotEmulator(1, HOME, outs=[rx.getsockname()], clock=ManualClock(10**18))
    # its socket without its 20 Hz task: this test drives the ticks
    loop = asyncio.get_running_loop()
    emu._transport, _ = await loop.create_datagram_endpoint(
        asyncio.DatagramProtocol, local_addr=("127.0.0.1", 0)
    )
    try:
        emu.telemetry(tick=0)  # with the 1 Hz messages
        emu.telemetry(tick=1)
        await asyncio.sleep(0.05)
        datagrams = [rx.recv(4096), rx.recv(4096)]
        with pytest.raises(BlockingIOError):
            rx.recv(4096)
    finally:
        await emu.stop()
        rx.close()
    parser = mav2.MAVLink(None)
    kinds = [[m.get_type() for m in parser.parse_buffer(d)] for d in datagrams]
    per_tick = ["GPS_RAW_INT", "GLOBAL_POSITION_INT", "LOCAL_POSITION_NED", "ATTITUDE"]
    assert kinds[0][:4] == per_tick and set(kinds[0][4:]) == {
        "HEARTBEAT",
        "SYS_STATUS",
        "BATTERY_STATUS",
        "SYSTEM_TIME",
    }
    assert kinds[1] == per_tick
    assert emu.counters["tx_datagrams"] == 2 and emu.counters["tx_messages"] == 12
