"""The word-oriented command/reply framing shared by driver and emulator."""

from __future__ import annotations

import pytest

from shared.devices.emorpho import protocol as p


def test_read_request_round_trip() -> None:
    raw = p.encode_read(p.Address.MA_CONTROLS, 3, 2)
    assert raw == bytes.fromhex("a55a 0002 0300 0200".replace(" ", ""))
    dec = p.RequestDecoder()
    (req,) = dec.feed(raw)
    assert req == p.Request(p.CmdType.FPGA_READ, p.Address.MA_CONTROLS, 3, 2, ())


def test_write_request_fed_byte_by_byte() -> None:
    raw = p.encode_write(p.Address.MA_ACTIONS, 0, [8, 0, 4, 0])
    dec = p.RequestDecoder()
    out = []
    for i in range(len(raw)):
        out += dec.feed(raw[i : i + 1])
    assert out == [p.Request(p.CmdType.FPGA_WRITE, p.Address.MA_ACTIONS, 0, 4, (8, 0, 4, 0))]


def test_decoder_resynchronises_after_garbage() -> None:
    dec = p.RequestDecoder()
    good = p.encode_read(p.Address.MA_RESULTS, 0, 16)
    out = dec.feed(b"\x00\xff\x13" + good)
    errors = [o for o in out if isinstance(o, p.ProtocolError)]
    reqs = [o for o in out if isinstance(o, p.Request)]
    assert len(errors) == 3 and dec.errors == 3
    assert reqs == [p.Request(p.CmdType.FPGA_READ, p.Address.MA_RESULTS, 0, 16, ())]


def test_bad_command_and_count_are_rejected() -> None:
    dec = p.RequestDecoder()
    out = dec.feed(bytes.fromhex("a55a 0903 0000 0100".replace(" ", "")))
    assert any(isinstance(o, p.ProtocolError) for o in out)
    assert not any(isinstance(o, p.Request) for o in out)


def test_reply_header_round_trip_and_errors() -> None:
    raw = p.encode_reply(p.CmdType.FPGA_READ, p.Address.MA_INFO, p.Status.OK, (1, 2, 3))
    head = p.decode_reply_header(raw[: p.HEADER_BYTES])
    assert (head.cmd, head.address, head.status, head.count) == (2, 0x10, 0, 3)
    assert raw[p.HEADER_BYTES :] == bytes([1, 0, 2, 0, 3, 0])
    with pytest.raises(p.ProtocolError, match="sync"):
        p.decode_reply_header(b"\x00" * p.HEADER_BYTES)
    with pytest.raises(p.ProtocolError, match="bytes"):
        p.decode_reply_header(raw[:5])


@pytest.mark.parametrize(
    ("address", "offset", "count"), [(256, 0, 1), (0, 70000, 1), (0, 0, 0), (0, 0, 5000)]
)
def test_encode_validates_ranges(address: int, offset: int, count: int) -> None:
    with pytest.raises(p.ProtocolError):
        p.encode_read(address, offset, count)


def test_write_rejects_non_uint16() -> None:
    with pytest.raises(p.ProtocolError, match="uint16"):
        p.encode_write(p.Address.MA_CONTROLS, 0, [70000])


def test_serial_and_u32_helpers() -> None:
    words = p.serial_to_words("EMU-CLYC-0001")
    assert len(words) == p.INFO_SERIAL_WORDS
    assert p.words_to_serial(words) == "EMU-CLYC-0001"
    with pytest.raises(p.ProtocolError):
        p.serial_to_words("x" * 17)
    with pytest.raises(p.ProtocolError, match="ASCII"):
        p.words_to_serial((0xFFFF,) * 8)
    w = p.u32_to_words([0x12345678, 7])
    assert w == (0x5678, 0x1234, 7, 0)
    assert p.words_to_u32(w, 0) == 0x12345678
