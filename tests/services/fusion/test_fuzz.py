"""Arbitrary bytes never crash a decoder, and good messages after them still come through."""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st
from sbp.navigation import MsgGPSTime, MsgPosLLH

from services.fusion.sbp_nav import SbpNavDecoder
from shared.mavlink.nav import MavlinkNavDecoder
from tests.nav_helpers import DATUM, UAS
from tests.shared.mavlink.test_nav import UNIX0_US, FakeAutopilot


@settings(max_examples=150, deadline=None)
@given(st.binary(max_size=600), st.booleans())
def test_mavlink_decoder_survives_any_bytes(noise: bytes, packet: bool) -> None:
    dec = MavlinkNavDecoder(UAS, DATUM)
    ap = FakeAutopilot()
    dec.feed(ap.heartbeat() + ap.system_time(1000), 0)
    dec.feed(noise, 0, packet=packet)
    out = []
    for k in range(1, 8):  # a stream may hold back up to one max-length bogus frame
        out += dec.feed(ap.gps(10_000_000 + k * 50_000), 0, packet=packet)
    assert out and out[-1].t_ns == (UNIX0_US + 10_000_000 + 7 * 50_000) * 1000


@settings(max_examples=150, deadline=None)
@given(st.binary(max_size=600))
def test_sbp_decoder_survives_any_bytes(noise: bytes) -> None:
    dec = SbpNavDecoder(UAS, DATUM)
    dec.feed(noise, 0)
    gps = MsgGPSTime(wn=2300, tow=1000, ns_residual=0, flags=1).to_binary()
    out = []
    for k in range(1, 8):
        pos = MsgPosLLH(
            tow=1000 + 50 * k,
            lat=DATUM.lat_deg,
            lon=DATUM.lon_deg,
            height=DATUM.alt_m,
            h_accuracy=10,
            v_accuracy=15,
            n_sats=20,
            flags=4,
        )
        out += dec.feed((gps if k == 1 else b"") + pos.to_binary() + b"\xaa" * 40, 0)
    assert out and out[-1].fix == "rtk_fixed"
