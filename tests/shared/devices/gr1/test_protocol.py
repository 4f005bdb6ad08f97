"""GR1 report formats: known bytes → channels, every corrupt case counted, control round trips."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from shared.devices.gr1 import protocol as proto


def _slot(channel: int) -> bytes:
    return bytes([channel >> 4, ((channel & 0xF) << 4) | 1])


def _report(channels: list[int], length: int = 63, report_id: int = 4) -> bytes:
    body = b"".join(_slot(c) for c in channels)
    return (bytes([report_id]) + body).ljust(length, b"\0")


def test_known_bytes_decode_to_channels() -> None:
    # b0 = 0xAB, b1 = 0xC1 → ((0xAB << 4) & 0xFF0) | (0xC1 >> 4) = 0xABC; bit 0 set → valid.
    report = bytes([4, 0xAB, 0xC1, 0x00, 0x11, 0xFF, 0xF1]) + bytes(56)
    decoded = proto.decode_reports([report])
    assert decoded.channels.tolist() == [0xABC, 0x001, 0xFFF]
    assert decoded.counters.reports == 1
    assert decoded.counters.events == 3
    assert decoded.counters.rejected == 0


def test_reserved_bits_of_second_byte_do_not_change_the_channel() -> None:
    report = bytes([4, 0x12, 0x3F]) + bytes(60)  # bits 1–3 set as well as the valid bit
    assert proto.decode_reports([report]).channels.tolist() == [0x123]


def test_full_report_holds_31_events_in_order() -> None:
    channels = list(range(100, 131))
    decoded = proto.decode_reports([_report(channels)])
    assert decoded.channels.tolist() == channels


def test_many_reports_decode_in_arrival_order() -> None:
    reports = [_report([i, i + 1000]) for i in range(50)]
    decoded = proto.decode_reports(reports)
    expected = [c for i in range(50) for c in (i, i + 1000)]
    assert decoded.channels.tolist() == expected
    assert decoded.counters.reports == 50


def test_empty_slot_ends_the_report_and_later_slots_are_counted() -> None:
    body = _slot(10) + b"\0\0" + _slot(20) + _slot(30)
    report = (b"\x04" + body).ljust(63, b"\0")
    decoded = proto.decode_reports([report])
    assert decoded.channels.tolist() == [10]
    assert decoded.counters.slot_after_gap == 2


def test_wrong_report_id_is_counted_and_skipped() -> None:
    decoded = proto.decode_reports([_report([5], report_id=3), _report([6])])
    assert decoded.channels.tolist() == [6]
    assert decoded.counters.wrong_report_id == 1
    assert decoded.counters.reports == 1


@pytest.mark.parametrize("length", [0, 1, 2, 31, 62, 65, 128])
def test_wrong_length_is_counted_and_skipped(length: int) -> None:
    bad = _report([7], length=max(length, 1))[:length]
    decoded = proto.decode_reports([bad, _report([8])])
    assert decoded.channels.tolist() == [8]
    assert decoded.counters.wrong_length == 1


def test_64_byte_read_with_pad_byte_is_accepted() -> None:
    decoded = proto.decode_reports([_report([9, 10], length=64)])
    assert decoded.channels.tolist() == [9, 10]
    assert decoded.counters.wrong_length == 0


def test_channel_beyond_a_smaller_mca_is_counted() -> None:
    decoded = proto.decode_reports([_report([100, 2047, 2048, 4095])], n_channels=2048)
    assert decoded.channels.tolist() == [100, 2047]
    assert decoded.counters.channel_out_of_range == 2


def test_all_corrupt_cases_at_once_never_raise() -> None:
    rng = np.random.default_rng(7)
    junk = [rng.integers(0, 256, size=int(n), dtype=np.uint8).tobytes() for n in range(0, 80)]
    decoded = proto.decode_reports(junk)
    c = decoded.counters
    assert c.wrong_length == 78  # every length but 63 and 64
    assert c.reports + c.wrong_report_id == 2


def test_counters_add_up() -> None:
    total = proto.DecodeCounters()
    total.add(proto.decode_reports([_report([1, 2])]).counters)
    total.add(proto.decode_reports([b"\x04"]).counters)
    assert total.events == 2 and total.wrong_length == 1 and total.rejected == 1


@settings(max_examples=50, deadline=None)
@given(st.lists(st.integers(0, proto.N_CHANNELS - 1), max_size=200))
def test_encode_events_round_trips(channels: list[int]) -> None:
    reports = proto.encode_events(np.array(channels, dtype=np.int64))
    assert all(len(r) == proto.EVENT_REPORT_LENGTH for r in reports)
    assert len(reports) == -(-len(channels) // 31)
    decoded = proto.decode_reports(reports)
    assert decoded.channels.tolist() == channels
    assert decoded.counters.rejected == 0


def test_encode_events_rejects_impossible_channels() -> None:
    with pytest.raises(proto.ProtocolError, match=r"0\.\.4095"):
        proto.encode_events(np.array([4096]))


# --- control reports -------------------------------------------------------------------------

ROUND_TRIPS = [
    (proto.Report.SET_LLD_LEGACY, 40, bytes([0x01, 0x02, 0x80])),
    (proto.Report.SET_LLD, 40, bytes([0x09, 0x00, 0x28])),
    (proto.Report.SET_GAIN, 200, bytes([0x02, 200])),
    (proto.Report.SET_BIAS, 17, bytes([0x06, 17])),
    (proto.Report.GET_GAIN, 3, bytes([0x82, 3])),
    (proto.Report.GET_BIAS, 255, bytes([0x86, 255])),
    (proto.Report.GET_LLD, 4095, bytes([0x89, 0x0F, 0xFF])),
    (proto.Report.GET_FIRMWARE, 0x0102, bytes([0x8A, 0x01, 0x02])),
]


@pytest.mark.parametrize(("report_id", "value", "wire"), ROUND_TRIPS)
def test_every_control_report_round_trips(report_id: int, value: int, wire: bytes) -> None:
    assert proto.encode_control(report_id, value) == wire
    assert proto.decode_control(wire) == (report_id, value)


def test_serial_report_round_trips_and_is_nul_padded() -> None:
    wire = proto.encode_control(proto.Report.GET_SERIAL, "GR1A-00123")
    assert len(wire) == 51 and wire[0] == 0x88 and wire.endswith(b"\0")
    assert proto.decode_control(wire) == (0x88, "GR1A-00123")


def test_every_listed_report_is_covered() -> None:
    covered = {r for r, _, _ in ROUND_TRIPS} | {proto.Report.GET_SERIAL}
    assert covered == set(proto.CONTROL_REPORTS)


@pytest.mark.parametrize(
    ("report_id", "value", "match"),
    [
        (proto.Report.SET_GAIN, 256, "outside"),
        (proto.Report.SET_GAIN, -1, "outside"),
        (proto.Report.SET_LLD, 4096, "outside"),
        (proto.Report.SET_BIAS, True, "must be an int"),
        (proto.Report.GET_SERIAL, "x" * 50, "does not fit"),
        (proto.Report.GET_SERIAL, "é", "printable ASCII"),
        (0x55, 1, "unknown"),
    ],
)
def test_encode_rejects_bad_values(report_id: int, value: object, match: str) -> None:
    with pytest.raises(proto.ProtocolError, match=match):
        proto.encode_control(report_id, value)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("wire", "match"),
    [
        (b"", "empty"),
        (bytes([0x89, 0x01]), "needs 3"),
        (bytes([0x89, 0x10, 0x00]), "outside"),
        (bytes([0x01, 0x00, 0x2F]), "low nibble"),
        (bytes([0x88]) + b"\xff" + bytes(49), "non-ASCII"),
        (bytes([0x88]) + b"a\x07" + bytes(48), "unprintable"),
        (bytes([0x77, 0]), "unknown"),
    ],
)
def test_decode_rejects_corrupt_control_reports(wire: bytes, match: str) -> None:
    with pytest.raises(proto.ProtocolError, match=match):
        proto.decode_control(wire)


def test_decode_checks_the_expected_id() -> None:
    with pytest.raises(proto.ProtocolError, match="expected control report 0x82"):
        proto.decode_control(bytes([0x86, 1]), expect_id=0x82)


def test_firmware_text_is_bcd() -> None:
    assert proto.firmware_text(0x0102) == "1.02"
    assert proto.firmware_text(0x1234) == "12.34"


@settings(max_examples=100, deadline=None)
@given(st.lists(st.binary(min_size=0, max_size=80), max_size=40))
def test_any_bytes_decode_without_raising_and_every_read_is_accounted(reads: list[bytes]) -> None:
    decoded = proto.decode_reports(reads)
    c = decoded.counters
    assert c.reports + c.wrong_report_id + c.wrong_length == len(reads)
    assert c.events == decoded.channels.size <= 31 * c.reports
    assert decoded.channels.size == 0 or int(decoded.channels.max()) < proto.N_CHANNELS
