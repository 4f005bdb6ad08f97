"""Kromek GR1 / GR1-A HID report formats: decode and encode bytes, no I/O.

The driver and the emulator both use this module, so they can only disagree about the wire
format if this file is wrong, never by drift.

From Kromek's public SDK (`IntervalCountProcessor.cpp`, `DeviceBase.cpp`, `kromek.h`,
`kromekusb.c`, `HIDDataInterfaceWindows.cpp`; mirrored in westpoint-robotics/kromek_sensor):

* Event input report: report ID 4, **63 bytes including the ID byte** (the SDK's
  `REPORT_SIZE 63`, the kernel module's `INPUT_BUFFER_SIZE 63`, Windows'
  `InputReportByteLength` 63), i.e. 31 two-byte slots at bytes 1..62. A slot holds an event
  when bit 0 of its second byte is set; channel = ((b0 << 4) & 0xFF0) | (b1 >> 4). The SDK
  stops at the first empty slot ("No more data in this report"); so do we, and a valid-looking
  slot after an empty one is counted (`slot_after_gap`) and skipped.
* Control reports: set LLD (legacy 0x01, value << 4), set LLD channel 0x09, gain 0x02, bias
  0x06; get gain 0x82, bias 0x86, serial 0x88, LLD channel 0x89, firmware 0x8A. 16-bit values
  are big endian (the processor's `GetEndian()` is `BigEndian`); gain and bias are one byte;
  the serial is a 50-byte NUL-terminated string (`DEVICE_SERIAL_LENGTH 50`). The SDK sends sets
  as HID *output* reports (`HidD_SetOutputReport`, kernel `SET_REPORT` with the output type) and
  reads gets with `HidD_GetInputReport`; which HID report type carries them is a transport
  choice (see `hid.ReportType`), the bytes are the same.

Assumed (not in the SDK): the byte order of the firmware report 0x8A (big endian, like the other
16-bit values; the SDK itself takes firmware and serial from the USB descriptors) and that it
holds a BCD version (`0x0102` → "1.02"). A read of 64 bytes (ID + 62 slot bytes + one pad
byte, the length docs/design.md §3 describes) is accepted with the same 31 slots; any other length
is counted.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np

VENDOR_ID = 0x04D8
"""Microchip's vendor id, shared with many products: always match the serial as well."""
PRODUCT_GR1 = 0x0000
PRODUCT_GR1A = 0x0101
MODELS = {PRODUCT_GR1: "GR1", PRODUCT_GR1A: "GR1-A"}

N_CHANNELS = 4096
EVENT_REPORT_ID = 0x04
EVENT_REPORT_LENGTH = 63
"""Bytes of one event report as read from the device, report ID byte included."""
ACCEPTED_REPORT_LENGTHS = (63, 64)
SLOTS_PER_REPORT = 31
SLOT_BYTES_END = 1 + 2 * SLOTS_PER_REPORT
DEAD_TIME_PER_EVENT_S = 10e-6
"""The SDK's `EVENT_DEADTIME` for GR1 / GR1-A."""
DEFAULT_LLD_CHANNEL = 32
MIN_LLD_CHANNEL = 5
SERIAL_LENGTH = 50


class ProtocolError(ValueError):
    """Bytes that are not a valid GR1 report; the message says which report and why."""


class Report(IntEnum):
    """Control report IDs (names after the SDK's `CONFIGURATION_*`)."""

    SET_LLD_LEGACY = 0x01
    SET_GAIN = 0x02
    SET_BIAS = 0x06
    SET_LLD = 0x09
    GET_GAIN = 0x82
    GET_BIAS = 0x86
    GET_SERIAL = 0x88
    GET_LLD = 0x89
    GET_FIRMWARE = 0x8A


@dataclass(frozen=True)
class ControlSpec:
    """Layout of one control report: total length (ID byte included) and value encoding."""

    name: str
    length: int
    encoding: str  # "u8", "u16be", "u16be_shl4" (legacy LLD: channel << 4), "serial"
    lo: int = 0
    hi: int = 255


CONTROL_REPORTS: dict[int, ControlSpec] = {
    Report.SET_LLD_LEGACY: ControlSpec("set_lld_legacy", 3, "u16be_shl4", 0, N_CHANNELS - 1),
    Report.SET_GAIN: ControlSpec("set_gain", 2, "u8"),
    Report.SET_BIAS: ControlSpec("set_bias", 2, "u8"),
    Report.SET_LLD: ControlSpec("set_lld", 3, "u16be", 0, N_CHANNELS - 1),
    Report.GET_GAIN: ControlSpec("gain", 2, "u8"),
    Report.GET_BIAS: ControlSpec("bias", 2, "u8"),
    Report.GET_SERIAL: ControlSpec("serial", 1 + SERIAL_LENGTH, "serial"),
    Report.GET_LLD: ControlSpec("lld", 3, "u16be", 0, N_CHANNELS - 1),
    Report.GET_FIRMWARE: ControlSpec("firmware", 3, "u16be", 0, 0xFFFF),
}
SET_REPORTS = frozenset({Report.SET_LLD_LEGACY, Report.SET_GAIN, Report.SET_BIAS, Report.SET_LLD})
GET_REPORTS = frozenset(set(CONTROL_REPORTS) - SET_REPORTS)


def _spec(report_id: int) -> ControlSpec:
    try:
        return CONTROL_REPORTS[report_id]
    except KeyError:
        raise ProtocolError(f"unknown GR1 control report id 0x{report_id:02X}") from None


def encode_control(report_id: int, value: int | str) -> bytes:
    """The bytes of control report `report_id` carrying `value` (range-checked)."""
    spec = _spec(report_id)
    if spec.encoding == "serial":
        if not isinstance(value, str):
            raise ProtocolError(f"{spec.name}: value must be a string")
        if not value.isascii() or not value.isprintable():
            raise ProtocolError(f"{spec.name}: {value!r} must be printable ASCII")
        raw = value.encode("ascii")
        if len(raw) >= SERIAL_LENGTH or b"\0" in raw:
            raise ProtocolError(f"{spec.name}: {value!r} does not fit {SERIAL_LENGTH - 1} bytes")
        return bytes([report_id]) + raw.ljust(SERIAL_LENGTH, b"\0")
    if isinstance(value, bool) or not isinstance(value, int):
        raise ProtocolError(f"{spec.name}: value must be an int, got {type(value).__name__}")
    if not spec.lo <= value <= spec.hi:
        raise ProtocolError(f"{spec.name}: {value} is outside {spec.lo}..{spec.hi}")
    if spec.encoding == "u8":
        return bytes([report_id, value])
    if spec.encoding == "u16be_shl4":
        value <<= 4
    return bytes([report_id]) + value.to_bytes(2, "big")


def decode_control(report: bytes, expect_id: int | None = None) -> tuple[int, int | str]:
    """(report id, value) of a control report; raises `ProtocolError` naming what is wrong.

    Longer reports are accepted (devices pad to their declared report size); shorter are not.
    """
    if not report:
        raise ProtocolError("empty control report")
    report_id = report[0]
    if expect_id is not None and report_id != expect_id:
        raise ProtocolError(f"expected control report 0x{expect_id:02X}, got 0x{report_id:02X}")
    spec = _spec(report_id)
    if len(report) < spec.length:
        raise ProtocolError(
            f"{spec.name} report 0x{report_id:02X} is {len(report)} bytes, needs {spec.length}"
        )
    if spec.encoding == "serial":
        raw = bytes(report[1 : 1 + SERIAL_LENGTH]).split(b"\0", 1)[0]
        try:
            text = raw.decode("ascii")
        except UnicodeDecodeError:
            raise ProtocolError(f"serial report holds non-ASCII bytes {raw[:16]!r}") from None
        if not text.isprintable():
            raise ProtocolError(f"serial report holds unprintable characters {text[:16]!r}")
        return report_id, text.strip()
    if spec.encoding == "u8":
        value = report[1]
    else:
        value = int.from_bytes(report[1:3], "big")
        if spec.encoding == "u16be_shl4":
            if value & 0xF:
                raise ProtocolError(f"{spec.name}: low nibble of 0x{value:04X} must be zero")
            value >>= 4
    if not spec.lo <= value <= spec.hi:
        raise ProtocolError(f"{spec.name}: {value} is outside {spec.lo}..{spec.hi}")
    return report_id, value


def firmware_text(bcd: int) -> str:
    """A BCD version word as text: 0x0102 → "1.02" (the USB bcdDevice convention)."""
    return f"{bcd >> 8:x}.{bcd & 0xFF:02x}"


# --- event reports ---------------------------------------------------------------------------


@dataclass
class DecodeCounters:
    """Running totals of what decoding saw: accepted work and every reason for skipping."""

    reports: int = 0
    events: int = 0
    wrong_report_id: int = 0
    wrong_length: int = 0
    slot_after_gap: int = 0
    channel_out_of_range: int = 0

    def add(self, other: DecodeCounters) -> None:
        for name in self.__dataclass_fields__:
            setattr(self, name, getattr(self, name) + getattr(other, name))

    @property
    def rejected(self) -> int:
        """Reports and slots skipped for any reason (the `dropped_events` of a batch)."""
        return (
            self.wrong_report_id
            + self.wrong_length
            + self.slot_after_gap
            + self.channel_out_of_range
        )

    def as_dict(self) -> dict[str, int]:
        return {name: getattr(self, name) for name in self.__dataclass_fields__}


@dataclass
class DecodedEvents:
    """Channels of the accepted events, in arrival order, with what was skipped and why."""

    channels: np.ndarray
    counters: DecodeCounters = field(default_factory=DecodeCounters)


def decode_report_array(reports: np.ndarray, n_channels: int = N_CHANNELS) -> DecodedEvents:
    """Decode an (n, ≥63) uint8 array of event reports at once (rows = reports).

    Vectorized: one pass of numpy over all slots, no Python loop per report or event.
    """
    counters = DecodeCounters()
    if reports.ndim != 2 or reports.shape[1] < SLOT_BYTES_END:
        raise ProtocolError(f"report array must be (n, >= {SLOT_BYTES_END}), got {reports.shape}")
    good_id = reports[:, 0] == EVENT_REPORT_ID
    counters.wrong_report_id = int(reports.shape[0] - np.count_nonzero(good_id))
    if counters.wrong_report_id:
        reports = reports[good_id]
    counters.reports = int(reports.shape[0])
    slots = reports[:, 1:SLOT_BYTES_END].reshape(-1, SLOTS_PER_REPORT, 2)
    b0 = slots[:, :, 0].astype(np.uint16)
    b1 = slots[:, :, 1]
    valid = (b1 & 1).astype(bool)
    in_run = np.logical_and.accumulate(valid, axis=1)
    counters.slot_after_gap = int(np.count_nonzero(valid) - np.count_nonzero(in_run))
    channels = (((b0 << 4) & 0xFF0) | (b1 >> 4))[in_run]
    if n_channels < N_CHANNELS:
        ok = channels < n_channels
        counters.channel_out_of_range = int(channels.size - np.count_nonzero(ok))
        channels = channels[ok]
    counters.events = int(channels.size)
    return DecodedEvents(channels=channels, counters=counters)


def decode_reports(reports: list[bytes], n_channels: int = N_CHANNELS) -> DecodedEvents:
    """Decode whole reports as read from the device (one bytes object per read).

    Reports of a length other than 63 or 64 are counted (`wrong_length`) and skipped; a wrong
    report ID is counted and skipped; nothing raises on device bytes.
    """
    if reports and all(len(r) == EVENT_REPORT_LENGTH for r in reports):
        array = np.frombuffer(b"".join(reports), dtype=np.uint8)
        return decode_report_array(array.reshape(-1, EVENT_REPORT_LENGTH), n_channels)
    kept = [r[:EVENT_REPORT_LENGTH] for r in reports if len(r) in ACCEPTED_REPORT_LENGTHS]
    wrong_length = len(reports) - len(kept)
    if kept:
        array = np.frombuffer(b"".join(kept), dtype=np.uint8).reshape(-1, EVENT_REPORT_LENGTH)
        decoded = decode_report_array(array, n_channels)
    else:
        decoded = DecodedEvents(channels=np.zeros(0, dtype=np.uint16))
    decoded.counters.wrong_length = wrong_length
    return decoded


def encode_events(channels: np.ndarray) -> list[bytes]:
    """Pack channels into 63-byte event reports, 31 per report, the last one zero-padded."""
    channels = np.asarray(channels)
    if channels.size and (channels.min() < 0 or channels.max() >= N_CHANNELS):
        raise ProtocolError(f"channels must be within 0..{N_CHANNELS - 1}")
    n_reports = -(-channels.size // SLOTS_PER_REPORT)
    if n_reports == 0:
        return []
    slots = np.zeros((n_reports * SLOTS_PER_REPORT, 2), dtype=np.uint8)
    ch = channels.astype(np.uint16)
    slots[: ch.size, 0] = ch >> 4
    slots[: ch.size, 1] = ((ch & 0xF) << 4) | 1
    out = np.empty((n_reports, EVENT_REPORT_LENGTH), dtype=np.uint8)
    out[:, 0] = EVENT_REPORT_ID
    out[:, 1:] = slots.reshape(n_reports, -1)
    return [row.tobytes() for row in out]
