"""Blocking pyserial driver for the Bridgeport eMorpho (FT245 FIFO as a tty).

The eMorpho enumerates as VID 0x1FA4 / PID 0x6001 with an FTDI FT245RL inside;
binding ftdi_sio to it (``echo 1fa4 6001 > /sys/bus/usb-serial/drivers/ftdi_sio/new_id``)
gives /dev/ttyUSBn, which this driver opens. The emulator's pty looks the same.

Threading: every call blocks (bounded by `timeout_s`) and the driver holds no
thread of its own. The service runs it in one worker thread (or
``asyncio.to_thread`` / ``loop.run_in_executor``) that loops on
``read_buffer(timeout_s)`` and hands raw buffers to the pure decoder; calls
on one driver must not overlap. Any loss of the device surfaces as
`DeviceGone` (an `EmorphoError`): close the driver and wait for the hot-plug
event; nothing here retries behind the caller's back.
"""

from __future__ import annotations

import contextlib
import termios
import time
from dataclasses import dataclass

import serial

from services.sensor_clyc.recorder import ListModeRecorder
from shared.devices.emorpho import protocol as p
from shared.devices.emorpho.listmode import BUFFER_BYTES, BUFFER_WORDS
from shared.devices.emorpho.timeline import CLOCK_NS, ROLLOVER_CLOCKS

_IO_ERRORS = (serial.SerialException, OSError, termios.error)
"""What a vanished tty raises: pyserial wraps reads, but tcflush raises termios.error."""


class EmorphoError(Exception):
    """Any failure talking to the eMorpho."""


class DeviceGone(EmorphoError):
    """The tty failed (unplugged, closed, I/O error) or a reply stopped mid-way."""


class ReplyTimeout(EmorphoError):
    """The device sent nothing within the timeout."""


class DeviceRejected(EmorphoError):
    """The device answered with an error status or a malformed reply."""


@dataclass(frozen=True, slots=True)
class DeviceInfo:
    """Identity and calibration of the attached eMorpho."""

    serial: str
    firmware_version: int
    adc_bits: int
    build: int
    custom: int
    adc_rate_hz: float
    gain_keV_per_bin: float | None
    """From the INFO block; None when the device carries no calibration."""


@dataclass(frozen=True, slots=True)
class Statistics:
    """fpga_statistics bank 0: real and dead time (65536-clock resolution), counts."""

    real_time_s: float
    dead_time_s: float
    events: int
    triggers: int

    @property
    def live_time_s(self) -> float:
        return max(0.0, self.real_time_s - self.dead_time_s)


class EmorphoDriver:
    """One eMorpho on one serial port; use as a context manager."""

    def __init__(
        self,
        port: str,
        *,
        timeout_s: float = 1.0,
        poll_interval_s: float = 0.05,
        recorder: ListModeRecorder | None = None,
    ) -> None:
        self.port = port
        self.timeout_s = timeout_s
        self.poll_interval_s = poll_interval_s
        self.recorder = recorder
        self._serial: serial.Serial | None = None
        self.buffers_read = 0

    # -- lifecycle -------------------------------------------------------------------
    def open(self) -> None:
        try:
            self._serial = serial.Serial(
                self.port, baudrate=3_000_000, timeout=self.timeout_s, exclusive=True
            )
        except _IO_ERRORS as exc:
            raise DeviceGone(f"{self.port}: cannot open ({exc})") from exc

    def close(self) -> None:
        if self._serial is not None:
            with contextlib.suppress(*_IO_ERRORS):
                self._serial.close()
            self._serial = None

    def __enter__(self) -> EmorphoDriver:
        self.open()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- transport -------------------------------------------------------------------
    def _port(self) -> serial.Serial:
        if self._serial is None:
            raise DeviceGone(f"{self.port}: not open")
        return self._serial

    def _read_exact(self, n: int, what: str) -> bytes:
        port = self._port()
        try:
            data = port.read(n)
        except _IO_ERRORS as exc:
            raise DeviceGone(f"{self.port}: read failed during {what} ({exc})") from exc
        if len(data) == n:
            return data
        if not data:
            raise ReplyTimeout(f"{self.port}: no {what} within {self.timeout_s} s")
        raise DeviceGone(f"{self.port}: {what} truncated: {len(data)} of {n} bytes")

    def _transact(self, request: bytes, cmd: int, address: int, expect_words: int) -> bytes:
        port = self._port()
        try:
            port.reset_input_buffer()
            port.write(request)
        except _IO_ERRORS as exc:
            raise DeviceGone(f"{self.port}: write failed ({exc})") from exc
        try:
            head = p.decode_reply_header(self._read_exact(p.HEADER_BYTES, "reply header"))
        except p.ProtocolError as exc:
            raise DeviceRejected(f"{self.port}: {exc}") from exc
        if (head.cmd, head.address) != (cmd, address):
            raise DeviceRejected(
                f"{self.port}: reply for cmd {head.cmd}/address {head.address}, "
                f"expected {cmd}/{address}"
            )
        payload = self._read_exact(2 * head.count, "reply payload") if head.count else b""
        if head.status != p.Status.OK:
            try:
                name: str = p.Status(head.status).name
            except ValueError:
                name = str(head.status)
            raise DeviceRejected(f"{self.port}: address {address}: status {name}")
        if head.count != expect_words:
            raise DeviceRejected(
                f"{self.port}: address {address}: {head.count} words, expected {expect_words}"
            )
        return payload

    # -- registers -------------------------------------------------------------------
    def read_block_bytes(self, address: int, offset: int, count: int) -> bytes:
        """Raw little-endian bytes of `count` words from block `address`."""
        req = p.encode_read(address, offset, count)
        return self._transact(req, p.CmdType.FPGA_READ, address, count)

    def read_block(self, address: int, offset: int, count: int) -> tuple[int, ...]:
        raw = self.read_block_bytes(address, offset, count)
        return tuple(int.from_bytes(raw[i : i + 2], "little") for i in range(0, len(raw), 2))

    def write_block(self, address: int, offset: int, words: tuple[int, ...] | list[int]) -> None:
        req = p.encode_write(address, offset, words)
        self._transact(req, p.CmdType.FPGA_WRITE, address, 0)

    def read_controls(self) -> tuple[int, ...]:
        return self.read_block(p.Address.MA_CONTROLS, 0, p.BLOCK_WORDS[p.Address.MA_CONTROLS])

    def write_controls(self, words: tuple[int, ...] | list[int]) -> None:
        """Write all 16 fpga_ctrl registers (Bridgeport requires the full block)."""
        n = p.BLOCK_WORDS[p.Address.MA_CONTROLS]
        if len(words) != n:
            raise ValueError(f"fpga_ctrl needs {n} words, got {len(words)}")
        self.write_block(p.Address.MA_CONTROLS, 0, words)

    def read_info(self) -> DeviceInfo:
        info = self.read_block(p.Address.MA_INFO, 0, p.BLOCK_WORDS[p.Address.MA_INFO])
        res = self.read_block(p.Address.MA_RESULTS, 0, p.BLOCK_WORDS[p.Address.MA_RESULTS])
        try:
            serial_no = p.words_to_serial(info)
        except p.ProtocolError as exc:
            raise DeviceRejected(f"{self.port}: {exc}") from exc
        micro = p.words_to_u32(info, p.INFO_GAIN_WORD // 2)
        return DeviceInfo(
            serial=serial_no,
            firmware_version=res[p.RR_VERSION] & 0xFF,
            adc_bits=res[p.RR_VERSION] >> 8,
            build=res[p.RR_BUILD],
            custom=res[p.RR_CUSTOM],
            adc_rate_hz=res[p.RR_ADC_SR] * 1e6,
            gain_keV_per_bin=micro * 1e-6 if micro else None,
        )

    def read_status(self) -> int:
        """fpga_results RR2 (status bits; RR2_LM_DONE = a list-mode buffer is ready)."""
        return self.read_block(p.Address.MA_RESULTS, p.RR_STATUS, 1)[0]

    def read_statistics(self) -> Statistics:
        w = self.read_block(p.Address.MA_STATISTICS, 0, p.BLOCK_WORDS[p.Address.MA_STATISTICS])
        unit_s = ROLLOVER_CLOCKS * CLOCK_NS * 1e-9
        return Statistics(
            real_time_s=p.words_to_u32(w, 0) * unit_s,
            dead_time_s=p.words_to_u32(w, 3) * unit_s,
            events=p.words_to_u32(w, 1),
            triggers=p.words_to_u32(w, 2),
        )

    # -- list mode -------------------------------------------------------------------
    def start_list_mode(self, clear: bool = True) -> None:
        """Clear list mode and statistics (optional) and set lm_run."""
        ar0 = (p.AR0_CLEAR_LIST_MODE | p.AR0_CLEAR_STATISTICS) if clear else 0
        self.write_block(p.Address.MA_ACTIONS, 0, [ar0, 0, p.AR2_LM_RUN, 0])

    def stop_list_mode(self) -> None:
        self.write_block(p.Address.MA_ACTIONS, 0, [0, 0, 0, 0])

    def read_buffer(self, timeout_s: float) -> bytes | None:
        """Wait ≤ timeout_s for a list-mode buffer; its raw 2048 bytes, or None.

        Polls RR2 lm_done every `poll_interval_s`, then reads MA_LISTMODE. The
        recorder (if any) gets the bytes exactly as read.
        """
        deadline = time.monotonic() + timeout_s
        while True:
            if self.read_status() & p.RR2_LM_DONE:
                raw = self.read_block_bytes(p.Address.MA_LISTMODE, 0, BUFFER_WORDS)
                if len(raw) != BUFFER_BYTES:
                    raise DeviceRejected(f"{self.port}: list-mode buffer of {len(raw)} bytes")
                self.buffers_read += 1
                if self.recorder is not None:
                    self.recorder.write(raw)
                return raw
            if time.monotonic() >= deadline:
                return None
            time.sleep(self.poll_interval_s)
