"""Device and navigation input: the GR1 report parser, the eMorpho buffer parser, and the
MAVLink and SBP decoders' `feed`, on mutated valid streams (random bytes alone are covered by
each area's own tests). Device bytes never raise; only a caller's mis-sized buffer array does,
with a ValueError naming the size."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from services.fusion.sbp_nav import SbpNavDecoder
from shared.devices.emorpho import listmode
from shared.devices.gr1 import protocol as gr1
from shared.geo import Datum
from shared.mavlink.nav import MavlinkNavDecoder

from .conftest import TIMEOUT_S, fuzz_settings, mutated

pytestmark = pytest.mark.timeout(TIMEOUT_S)

DATUM = Datum(36.1, -115.1, 600.0)
UAS = "u1"


def test_the_seeds_are_valid() -> None:
    """Mutations start from streams that decode, so they reach the paths behind the framing."""
    assert gr1.decode_reports(_GR1_REPORTS).channels.size > 100
    assert listmode.decode_buffers(_BUFFER).counts.buffers == 1
    assert MavlinkNavDecoder(UAS, DATUM).feed(_MAVLINK, 0)
    assert len(SbpNavDecoder(UAS, DATUM).feed(_SBP, 0)) == 3


# --- Kromek GR1 --------------------------------------------------------------------------

_GR1_REPORTS = gr1.encode_events(np.arange(0, 4096, 37, dtype=np.uint16))


@fuzz_settings
@given(st.data())
def test_gr1_reports(data: st.DataObject) -> None:
    reads = [data.draw(mutated(r, max_ops=3)) for r in _GR1_REPORTS[:4]]
    decoded = gr1.decode_reports(reads)
    c = decoded.counters
    assert c.reports + c.wrong_report_id + c.wrong_length == len(reads)
    assert decoded.channels.size == 0 or int(decoded.channels.max()) < gr1.N_CHANNELS


_GR1_CONTROL = [
    gr1.encode_control(gr1.Report.SET_GAIN, 7),
    gr1.encode_control(gr1.Report.SET_LLD, 112),
    gr1.encode_control(gr1.Report.GET_SERIAL, "GR1-1234"),
]


@fuzz_settings
@given(st.sampled_from(_GR1_CONTROL).flatmap(mutated))
def test_gr1_control_reports(report: bytes) -> None:
    try:
        gr1.decode_control(report)
    except gr1.ProtocolError as error:
        assert str(error)


# --- Bridgeport eMorpho list mode --------------------------------------------------------

_rng = np.random.default_rng(7)
_BUFFER = listmode.encode_buffer(
    _rng.integers(0, 60000, 200, dtype=np.uint16),
    _rng.integers(0, 30000, 200, dtype=np.uint16),
    np.sort(_rng.integers(0, 65535, 200)).astype(np.uint16),
)


@fuzz_settings
@given(mutated(_BUFFER * 2, max_ops=12))
def test_emorpho_buffers(data: bytes) -> None:
    try:
        decoded = listmode.decode_buffers(data)
    except ValueError as error:  # only a length that is not whole buffers
        assert len(data) % listmode.BUFFER_BYTES and "buffer" in str(error)
        return
    assert decoded.counts.buffers == len(data) // listmode.BUFFER_BYTES


@fuzz_settings
@given(st.integers(0, 2**32 - 1), st.integers(1, 3))
def test_emorpho_random_whole_buffers(seed: int, n: int) -> None:
    data = np.random.default_rng(seed).bytes(n * listmode.BUFFER_BYTES)
    decoded = listmode.decode_buffers(data)
    assert decoded.counts.buffers == n


# --- MAVLink ------------------------------------------------------------------------------


def _mavlink_stream() -> bytes:
    from pymavlink.dialects.v20 import ardupilotmega as mav2

    mav = mav2.MAVLink(None, srcSystem=1, srcComponent=1)
    out = b""
    for k, msg in enumerate(
        [
            mav.heartbeat_encode(2, 3, 129, 4, 4),
            mav.system_time_encode(1_700_000_000_000_000, 1000),
            mav.gps_raw_int_encode(
                1_000_000,
                6,
                361000000,
                -1151000000,
                600000,
                70,
                100,
                0,
                0,
                24,
                alt_ellipsoid=600000,
                h_acc=10,
                v_acc=15,
            ),
            mav.timesync_encode(5, 7),
            mav.global_position_int_encode(1000, 361000000, -1151000000, 600000, 0, 0, 0, 0, 0),
            mav.gps_raw_int_encode(
                1_050_000,
                6,
                361000001,
                -1151000000,
                600000,
                70,
                100,
                0,
                0,
                24,
                alt_ellipsoid=600000,
                h_acc=10,
                v_acc=15,
            ),
        ]
    ):
        mav.seq = k
        out += msg.pack(mav)
    return out


_MAVLINK = _mavlink_stream()


@fuzz_settings
@given(mutated(_MAVLINK, max_ops=10), st.booleans(), st.integers(1, 64))
def test_mavlink_feed(stream: bytes, packet: bool, chunk: int) -> None:
    dec = MavlinkNavDecoder(UAS, DATUM)
    for at in range(0, len(stream), chunk):  # arbitrary read boundaries
        for fix in dec.feed(stream[at : at + chunk], 0, packet=packet):
            assert fix.uas_id == UAS


# --- Swift SBP ----------------------------------------------------------------------------


def _sbp_stream() -> bytes:
    from services.sim.sbp_receiver import SbpReceiverEmulator, static_truth

    lat, lon, h = DATUM.from_enu([3.0, 4.0, 10.0])
    rx = SbpReceiverEmulator(
        static_truth(float(lat), float(lon), float(h)),
        (DATUM.lat_deg, DATUM.lon_deg, DATUM.alt_m),
        seed=1,
    )
    t0 = 1_700_000_000 * 10**9
    return b"".join(rx.epoch_bytes(t0 + k * 50_000_000) for k in range(3))


_SBP = _sbp_stream()


@fuzz_settings
@given(mutated(_SBP, max_ops=10), st.integers(1, 64))
def test_sbp_feed(stream: bytes, chunk: int) -> None:
    dec = SbpNavDecoder(UAS, DATUM)
    for at in range(0, len(stream), chunk):
        for fix in dec.feed(stream[at : at + chunk], 0):
            assert fix.uas_id == UAS
