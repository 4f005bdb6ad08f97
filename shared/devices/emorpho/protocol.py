"""Word-oriented eMorpho command/reply protocol: encode and decode bytes, no I/O.

Both the driver and the emulator use this module, so the two can only disagree
about the wire format if this file is wrong, never by drift.

What is Bridgeport Instruments' (public eMorpho Data Server reference, wxMCA
package): the register blocks and their sizes (fpga_ctrl 16 × uint16,
fpga_statistics 16 × uint32, fpga_results 16 × uint16, fpga_action 4 × uint16,
fpga_list_mode 1024 × uint16), the names of the command types (FPGA_WRITE,
FPGA_READ) and memory addresses (MA_CONTROLS, MA_STATISTICS, ...), the field
layout inside the blocks, and 16-bit little-endian words throughout.

What is assumed (Bridgeport publishes no byte framing for the FT245 FIFO): the
numeric values of the command types and addresses, the frame layout below, the
status codes, the INFO block, and the bit of ``lm_done`` in the status register.
See docs/clyc.md.

Request frame (host → device), all uint16 little endian::

    REQUEST_SYNC, (cmd_type << 8) | address, offset, count, [count data words if write]

Reply frame (device → host)::

    REPLY_SYNC, echo of word 1, status, count, [count data words if read]
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from enum import IntEnum

USB_VID = 0x1FA4
USB_PID = 0x6001
"""The eMorpho's USB ids (Bridgeport's vendor id, not FTDI's): how a plugged one is recognised."""

REQUEST_SYNC = 0x5AA5
REPLY_SYNC = 0xA55A
HEADER_WORDS = 4
HEADER_BYTES = 2 * HEADER_WORDS
MAX_COUNT = 4096
"""Largest word count one frame may carry (a whole list-mode buffer is 1024)."""

_HEADER = struct.Struct("<4H")


class CmdType(IntEnum):
    """Command types; names are Bridgeport's, values assumed."""

    FPGA_WRITE = 0x01
    FPGA_READ = 0x02


class Address(IntEnum):
    """Memory blocks; MA_* names are Bridgeport's, values and MA_INFO assumed."""

    MA_CONTROLS = 0x00
    MA_STATISTICS = 0x01
    MA_RESULTS = 0x02
    MA_HISTOGRAM = 0x03
    MA_TRACE = 0x04
    MA_LISTMODE = 0x05
    MA_WEIGHTS = 0x06
    MA_ACTIONS = 0x07
    MA_INFO = 0x10


BLOCK_WORDS: dict[Address, int] = {
    Address.MA_CONTROLS: 16,
    Address.MA_STATISTICS: 32,  # 16 uint32 registers, low word first (order assumed)
    Address.MA_RESULTS: 16,
    Address.MA_LISTMODE: 1024,
    Address.MA_ACTIONS: 4,
    Address.MA_INFO: 16,
}
"""Sizes in 16-bit words of the blocks this project uses."""


class Status(IntEnum):
    """Reply status codes (assumed)."""

    OK = 0
    BAD_COMMAND = 1
    BAD_ADDRESS = 2
    BAD_RANGE = 3
    READ_ONLY = 4


# fpga_action bits (Bridgeport's fpga_action layout).
AR0_CLEAR_HISTO = 1 << 0
AR0_CLEAR_STATISTICS = 1 << 1
AR0_CLEAR_TRACE = 1 << 2
AR0_CLEAR_LIST_MODE = 1 << 3
AR2_HISTO_RUN = 1 << 0
AR2_TRACE_RUN = 1 << 1
AR2_LM_RUN = 1 << 2

# fpga_results registers (Bridgeport's layout); status bits assumed.
RR_TEMPERATURE = 0
RR_STATUS = 2
RR_ADC_SR = 6
RR_VERSION = 7
RR_CUSTOM = 8
RR_BUILD = 9
RR2_HISTO_DONE = 1 << 0
RR2_TRACE_DONE = 1 << 1
RR2_LM_DONE = 1 << 2

# fpga_ctrl registers used here (Bridgeport's layout).
CR_FINE_GAIN = 0
CR_HOLD_OFF_TIME = 3
CR_INTEGRATION_TIME = 4

# INFO block (assumed): serial as 16 ASCII bytes, gain as uint32 micro-keV per bin.
INFO_SERIAL_WORDS = 8
INFO_GAIN_WORD = 8


class ProtocolError(ValueError):
    """Bytes that do not form a valid frame; the message says what and where."""


@dataclass(frozen=True, slots=True)
class Request:
    """One decoded host command."""

    cmd: CmdType
    address: int
    offset: int
    count: int
    data: tuple[int, ...] = ()


@dataclass(frozen=True, slots=True)
class ReplyHeader:
    """The fixed part of a device reply; `count` data words follow it."""

    cmd: int
    address: int
    status: int
    count: int


def _check_words(words: tuple[int, ...] | list[int]) -> None:
    for i, w in enumerate(words):
        if not 0 <= int(w) <= 0xFFFF:
            raise ProtocolError(f"data word {i} = {w} is not a uint16")


def encode_read(address: int, offset: int, count: int) -> bytes:
    """Encode a block read of `count` words starting at word `offset`."""
    _check_range(address, offset, count)
    return _HEADER.pack(REQUEST_SYNC, (CmdType.FPGA_READ << 8) | address, offset, count)


def encode_write(address: int, offset: int, words: tuple[int, ...] | list[int]) -> bytes:
    """Encode a block write of `words` starting at word `offset`."""
    _check_range(address, offset, len(words))
    _check_words(words)
    head = _HEADER.pack(REQUEST_SYNC, (CmdType.FPGA_WRITE << 8) | address, offset, len(words))
    return head + struct.pack(f"<{len(words)}H", *words)


def _check_range(address: int, offset: int, count: int) -> None:
    if not 0 <= address <= 0xFF:
        raise ProtocolError(f"address {address} does not fit in 8 bits")
    if not 0 <= offset <= 0xFFFF:
        raise ProtocolError(f"offset {offset} is not a uint16")
    if not 1 <= count <= MAX_COUNT:
        raise ProtocolError(f"count {count} outside 1..{MAX_COUNT}")


def encode_reply(cmd: int, address: int, status: int, words: bytes | tuple[int, ...] = ()) -> bytes:
    """Encode a device reply; `words` is raw little-endian bytes or a tuple of uint16."""
    if isinstance(words, bytes | bytearray | memoryview):
        payload = bytes(words)
        if len(payload) % 2:
            raise ProtocolError(f"reply payload has odd length {len(payload)}")
    else:
        _check_words(words)
        payload = struct.pack(f"<{len(words)}H", *words)
    count = len(payload) // 2
    return _HEADER.pack(REPLY_SYNC, (cmd << 8) | address, status, count) + payload


def decode_reply_header(raw: bytes) -> ReplyHeader:
    """Decode the 8-byte reply header; raises ProtocolError on a bad sync or size."""
    if len(raw) != HEADER_BYTES:
        raise ProtocolError(f"reply header is {len(raw)} bytes, expected {HEADER_BYTES}")
    sync, cmd_addr, status, count = _HEADER.unpack(raw)
    if sync != REPLY_SYNC:
        raise ProtocolError(f"reply sync word 0x{sync:04X}, expected 0x{REPLY_SYNC:04X}")
    if count > MAX_COUNT:
        raise ProtocolError(f"reply count {count} exceeds {MAX_COUNT}")
    return ReplyHeader(cmd=cmd_addr >> 8, address=cmd_addr & 0xFF, status=status, count=count)


class RequestDecoder:
    """Incremental request parser for the device side: feed bytes, get Requests.

    Bytes arrive from a tty in arbitrary pieces. A wrong sync word or command
    is reported (counted by the caller) and the decoder skips one byte to
    resynchronise, so line noise never wedges the device.
    """

    def __init__(self) -> None:
        self._buf = bytearray()
        self.errors = 0

    def feed(self, data: bytes) -> list[Request | ProtocolError]:
        """Append `data`; return the complete requests (or errors) found, in order."""
        self._buf += data
        out: list[Request | ProtocolError] = []
        while len(self._buf) >= HEADER_BYTES:
            sync, cmd_addr, offset, count = _HEADER.unpack_from(self._buf)
            if sync != REQUEST_SYNC:
                out.append(ProtocolError(f"request sync 0x{sync:04X}; skipping a byte"))
                self.errors += 1
                del self._buf[0]
                continue
            cmd_value = cmd_addr >> 8
            if cmd_value not in (CmdType.FPGA_READ, CmdType.FPGA_WRITE) or not (
                1 <= count <= MAX_COUNT
            ):
                out.append(ProtocolError(f"bad command 0x{cmd_addr:04X} count {count}"))
                self.errors += 1
                del self._buf[0]
                continue
            cmd = CmdType(cmd_value)
            n_data = count if cmd is CmdType.FPGA_WRITE else 0
            need = HEADER_BYTES + 2 * n_data
            if len(self._buf) < need:
                break
            data_words = struct.unpack_from(f"<{n_data}H", self._buf, HEADER_BYTES)
            del self._buf[:need]
            out.append(Request(cmd, cmd_addr & 0xFF, offset, count, tuple(data_words)))
        return out


def words_to_u32(words: tuple[int, ...], index: int) -> int:
    """The uint32 register `index` of a block stored low word first."""
    return words[2 * index] | (words[2 * index + 1] << 16)


def u32_to_words(values: list[int]) -> tuple[int, ...]:
    """Split uint32 registers into low-word-first uint16 pairs."""
    out: list[int] = []
    for v in values:
        v = int(v) & 0xFFFFFFFF
        out += [v & 0xFFFF, v >> 16]
    return tuple(out)


def serial_to_words(serial: str) -> tuple[int, ...]:
    """Encode a serial (≤ 16 ASCII chars) into the INFO block's 8 words."""
    raw = serial.encode("ascii")
    if len(raw) > 2 * INFO_SERIAL_WORDS:
        raise ProtocolError(f"serial {serial!r} longer than {2 * INFO_SERIAL_WORDS} chars")
    raw = raw.ljust(2 * INFO_SERIAL_WORDS, b"\0")
    return struct.unpack(f"<{INFO_SERIAL_WORDS}H", raw)


def words_to_serial(words: tuple[int, ...]) -> str:
    """Decode the INFO block's serial words; non-ASCII bytes raise ProtocolError."""
    raw = struct.pack(f"<{INFO_SERIAL_WORDS}H", *words[:INFO_SERIAL_WORDS]).rstrip(b"\0")
    try:
        return raw.decode("ascii")
    except UnicodeDecodeError as exc:
        raise ProtocolError(f"serial bytes {raw!r} are not ASCII") from exc
