"""shared.mavlink.codec on its own: frames checked against pymavlink's own encoder and parser
(the independent reference: the project only borrows its message definitions)."""

from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav2

from shared.mavlink.codec import FrameEncoder, FrameParser, message_id

GCS = mav2.MAVLink(None, srcSystem=255, srcComponent=190)


def frame(msg: mav2.MAVLink_message) -> bytes:
    data = msg.pack(GCS)
    GCS.seq = (GCS.seq + 1) % 256
    return data


def test_parser_without_a_system_decodes_every_valid_frame() -> None:
    """The emulator's use: its own types unpacked here, any other valid type by pymavlink (a
    GCS heartbeat still names a peer), garbage and bad CRCs counted, never raised."""
    parser = FrameParser(("COMMAND_LONG", "TIMESYNC"))
    command = frame(GCS.command_long_encode(1, 1, 400, 0, 1.0, 0, 0, 0, 0, 0, 0))
    heartbeat = frame(GCS.heartbeat_encode(6, 8, 0, 0, 0))
    corrupt = bytearray(frame(GCS.timesync_encode(0, 7)))
    corrupt[-1] ^= 0xFF
    msgs = parser.parse(b"junk" + command + bytes(corrupt) + heartbeat, packet=True)
    assert [m.get_type() for m in msgs] == ["COMMAND_LONG", "HEARTBEAT"]
    assert msgs[0].command == 400 and msgs[0].param1 == 1.0 and msgs[0].get_srcSystem() == 255
    assert parser.counters["crc_errors"] == 1 and parser.counters["bad_data"] >= 2


def test_parser_with_a_system_skips_other_systems_and_unwanted_types() -> None:
    parser = FrameParser(("TIMESYNC", "COMMAND_LONG"), wanted=("TIMESYNC",))
    other = mav2.MAVLink(None, srcSystem=9, srcComponent=1)
    data = frame(GCS.timesync_encode(0, 1)) + frame(GCS.command_long_encode(1, 1, 400, 0, *[0] * 7))
    data += other.timesync_encode(0, 2).pack(other)
    msgs = parser.parse(data, packet=True, system_id=255)
    assert [(m.get_type(), m.ts1) for m in msgs] == [("TIMESYNC", 1)]
    assert (parser.counters["skipped"], parser.counters["other_system"]) == (1, 1)


def test_stream_bytes_split_anywhere_give_the_same_messages() -> None:
    data = b"".join(frame(GCS.timesync_encode(i, i + 1)) for i in range(5))
    for cut in range(1, len(data)):
        parser = FrameParser(("TIMESYNC",))
        msgs = parser.parse(data[:cut]) + parser.parse(data[cut:])
        assert [m.tc1 for m in msgs] == list(range(5)), cut


def test_encoder_frames_are_pymavlinks_byte_for_byte_with_one_sequence() -> None:
    enc = FrameEncoder(255, 191)
    ref = mav2.MAVLink(None, srcSystem=255, srcComponent=191)
    for i in range(300):
        if i % 2:
            ours = enc.pack("TIMESYNC", 0, i)
            theirs = ref.timesync_encode(0, i).pack(ref)
        else:
            cells = [4000 + i] * 4 + [0xFFFF] * 6
            ours = enc.encode(enc.mav.battery_status_encode(0, 0, 0, 2500, cells, 1, -1, -1, 57))
            theirs = ref.battery_status_encode(0, 0, 0, 2500, cells, 1, -1, -1, 57).pack(ref)
        ref.seq = (ref.seq + 1) % 256
        assert ours == theirs, i
    with pytest.raises(ValueError, match="array fields"):
        enc.pack("BATTERY_STATUS", 0)
    with pytest.raises(KeyError, match="NO_SUCH"):
        message_id("NO_SUCH")
