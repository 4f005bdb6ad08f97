"""SBP: framing, GPS time, fix modes, and the decoder against the emulator's bytes."""

from __future__ import annotations

import datetime as dt

import pytest
from sbp.navigation import MsgGPSTime, MsgPosLLH, MsgVelNED

from services.fusion.sbp_nav import SbpFramer, SbpNavDecoder, gps_to_utc_ns
from services.sim.sbp_receiver import SbpReceiverEmulator, static_truth
from tests.nav_helpers import DATUM, UAS

UTC0 = int(dt.datetime(2026, 6, 1, 12, 0, 0, tzinfo=dt.UTC).timestamp()) * 1_000_000_000


def test_gps_week_2000_starts_18_s_before_the_utc_midnight() -> None:
    expected = dt.datetime(2018, 5, 5, 23, 59, 42, tzinfo=dt.UTC).timestamp()
    assert gps_to_utc_ns(2000, 0) == int(expected) * 1_000_000_000
    assert gps_to_utc_ns(2000, 1500, 250) - gps_to_utc_ns(2000, 0) == 1_500_000_250


def test_framer_resyncs_after_garbage_and_crc_errors() -> None:
    good = MsgGPSTime(wn=2300, tow=1000, ns_residual=0, flags=1).to_binary()
    bad = bytearray(good)
    bad[8] ^= 0x01
    f = SbpFramer()
    frames = f.feed(b"\x55\x55junk" + bytes(bad) + good[:5])
    frames += f.feed(good[5:] + b"\x00\x55")
    # the false preamble announced a 107-byte payload: nothing comes out until it is complete
    assert frames == []
    frames += f.feed(b"\xaa" * 120)
    assert [fr.msg_type for fr in frames] == [0x0102]  # the good frame, rescanned
    assert f.counters["crc_errors"] >= 1 and f.counters["garbage_bytes"] >= 4


def emulator(mode: str = "rtk_fixed") -> SbpReceiverEmulator:
    lat, lon, h = DATUM.from_enu([3.0, 4.0, 10.0])
    rx = SbpReceiverEmulator(
        static_truth(float(lat), float(lon), float(h)),
        (DATUM.lat_deg, DATUM.lon_deg, DATUM.alt_m),
        seed=1,
    )
    rx.mode = mode
    return rx


def test_decoder_reads_the_emulated_receiver() -> None:
    rx = emulator()
    dec = SbpNavDecoder(UAS, DATUM)
    fixes = []
    for k in range(200):
        t = UTC0 + k * 50_000_000
        fixes += dec.feed(
            rx.epoch_bytes(t), now_ns=t - 30_000_000 + 2_000_000 + (k % 3) * 1_000_000
        )
    assert len(fixes) == 200
    assert all(f.fix == "rtk_fixed" and f.source == "sbp" for f in fixes)
    assert fixes[0].t_ns == UTC0
    import numpy as np

    e = np.array([f.east_m for f in fixes])
    u = np.array([f.up_m for f in fixes])
    assert abs(e.mean() - 3.0) < 0.003 and 0.004 < e.std() < 0.010  # 10 mm horizontal RMS
    assert abs(u.mean() - 10.0) < 0.004 and 0.010 < u.std() < 0.020  # 15 mm vertical
    assert (fixes[0].h_acc_m, fixes[0].v_acc_m) == (0.01, 0.015)
    # arrival was 28 ms (+0..2 ms jitter) ahead: the offset is the max of epoch − arrival
    assert fixes[-1].clock_offset_ns == 28_000_000
    assert dec.baseline_ned_m is not None and dec.baseline_ned_m[0] == pytest.approx(4.0, abs=0.05)


@pytest.mark.parametrize(("mode", "fix"), [("rtk_float", "rtk_float"), ("spp", "3d")])
def test_rtk_loss_is_reported(mode: str, fix: str) -> None:
    rx = emulator(mode)
    dec = SbpNavDecoder(UAS, DATUM)
    (f,) = dec.feed(rx.epoch_bytes(UTC0), now_ns=UTC0)
    assert f.fix == fix and f.h_acc_m > 0.1


def test_no_solution_and_corrupted_messages_are_counted() -> None:
    rx = emulator("none")
    dec = SbpNavDecoder(UAS, DATUM)
    assert dec.feed(rx.epoch_bytes(UTC0), now_ns=UTC0) == []
    rx.mode = "rtk_fixed"
    rx.corrupt_next = True
    assert dec.feed(rx.epoch_bytes(UTC0 + 50_000_000), now_ns=UTC0) == []
    assert dec.all_counters["crc_errors"] == 1
    assert len(dec.feed(rx.epoch_bytes(UTC0 + 100_000_000), now_ns=UTC0)) == 1


def test_time_order_velocity_and_week_rollover() -> None:
    dec = SbpNavDecoder(UAS, DATUM)
    week_ms = 604_800_000

    def pos(tow: int) -> bytes:
        return MsgPosLLH(
            tow=tow,
            lat=DATUM.lat_deg,
            lon=DATUM.lon_deg,
            height=DATUM.alt_m,
            h_accuracy=10,
            v_accuracy=15,
            n_sats=20,
            flags=4,
        ).to_binary()

    assert dec.feed(pos(1000), 0) == []  # no GPS week known yet
    assert dec.counters["no_gps_week"] == 1
    dec.feed(MsgGPSTime(wn=2300, tow=week_ms - 50, ns_residual=0, flags=1).to_binary(), 0)
    vel = MsgVelNED(
        tow=week_ms - 50, n=1000, e=-2000, d=500, h_accuracy=1, v_accuracy=1, n_sats=20, flags=1
    )
    (a,) = dec.feed(vel.to_binary() + pos(week_ms - 50), 0)
    assert (a.vel_north_mps, a.vel_east_mps, a.vel_up_mps) == (1.0, -2.0, -0.5)
    (b,) = dec.feed(pos(0), 0)  # tow wrapped: next week
    assert b.t_ns - a.t_ns == 50_000_000
    assert dec.feed(pos(week_ms - 100), 0) == []  # older than the last
    assert dec.feed(pos(0), 0) == []  # repeated
    assert (dec.counters["fixes_out_of_order"], dec.counters["fixes_repeated"]) == (1, 1)
    dec.feed(pos(5000), 0)
    assert dec.counters["fix_time_jumps"] == 1


async def test_sbp_source_over_tcp_survives_garbage_and_reports_rtk_loss() -> None:
    import asyncio

    from services.fusion.sources import SbpSource, open_source
    from shared.clock import SystemClock

    rx = emulator()
    await rx.start()
    src = open_source(f"sbp+tcp:127.0.0.1:{rx.port}", UAS, DATUM, SystemClock())
    assert isinstance(src, SbpSource)

    async def take(n: int) -> list:
        out = []
        async for f in src.fixes():
            out.append(f)
            if len(out) == n:
                return out
        return out

    try:
        first = await asyncio.wait_for(take(5), 5)
        assert all(f.fix == "rtk_fixed" for f in first)
        rx.inject(b"\x55\x0a\x02garbage" * 4)
        rx.corrupt_next = True
        rx.mode = "rtk_float"
        later = await asyncio.wait_for(take(10), 5)
        assert later[-1].fix == "rtk_float"
        assert src.counters["crc_errors"] >= 1 and src.counters["garbage_bytes"] > 0
        assert abs(later[-1].clock_offset_ns) < 50_000_000  # same host clock, < 50 ms latency
    finally:
        await src.stop()
        await rx.stop()
