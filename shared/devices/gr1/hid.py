"""HID device transport: one interface, two implementations (Linux hidraw, emulator socket).

Why a transport object: the driver speaks reports (bytes), never devices. A real GR1 is a
hidraw character device; the laptop fleet's emulated GR1 cannot be one (no /dev/uhid here), so
it is a Unix SOCK_SEQPACKET socket, which keeps hidraw's semantics of one read = one whole
report. `open_transport(devnode)` picks the implementation from the node's file type; nothing
else in the driver knows which it has.

hidraw (linux/hidraw.h): reads return one input report each (report ID first for numbered
reports); `write()` sends an output report; report requests use ioctls built with the kernel's
_IOC macros: HIDIOCGRAWINFO, HIDIOCSFEATURE/HIDIOCGFEATURE, HIDIOCGINPUT/HIDIOCSOUTPUT (≥ 5.11).

Emulator socket framing (documented in docs/czt.md): the client opens two connections to the
same socket path and sends a hello packet on each, `b"HIDEMU1 data"` or `b"HIDEMU1 ctrl"`.
On the data connection the device sends each input report as one packet, bytes identical to a
hidraw read. On the control connection the host sends one request packet and gets one reply:

    request  'G' type report_id len_hi len_lo   get a report of `len` bytes (ID included)
             'S' type report bytes...             set a report
             'I'                                  device info
    reply    status(0 or errno) payload...        payload: report bytes / nothing /
                                                  bustype u32 BE, vendor u16 BE, product u16 BE

A vanished device (EOF, ENODEV, EIO, ESHUTDOWN, connection reset) raises `DeviceGone`.
"""

from __future__ import annotations

import errno
import fcntl
import os
import socket
import stat
import struct
from abc import ABC, abstractmethod
from dataclasses import dataclass
from enum import IntEnum

# --- linux/ioctl.h _IOC macros (asm-generic: nr 8 bits, type 8, size 14, dir 2) --------------
_IOC_NRSHIFT = 0
_IOC_TYPESHIFT = 8
_IOC_SIZESHIFT = 16
_IOC_DIRSHIFT = 30
IOC_WRITE = 1
IOC_READ = 2
_IOC_SIZEMASK = (1 << 14) - 1


def ioc(direction: int, type_char: str, nr: int, size: int) -> int:
    """The kernel's `_IOC(dir, type, nr, size)`."""
    if not 0 <= size <= _IOC_SIZEMASK:
        raise ValueError(f"ioctl size {size} does not fit 14 bits")
    return (
        (direction << _IOC_DIRSHIFT)
        | (ord(type_char) << _IOC_TYPESHIFT)
        | (nr << _IOC_NRSHIFT)
        | (size << _IOC_SIZESHIFT)
    )


HIDIOCGRAWINFO = ioc(IOC_READ, "H", 0x03, 8)
"""struct hidraw_devinfo { __u32 bustype; __s16 vendor; __s16 product; }."""


def HIDIOCSFEATURE(length: int) -> int:
    return ioc(IOC_WRITE | IOC_READ, "H", 0x06, length)


def HIDIOCGFEATURE(length: int) -> int:
    return ioc(IOC_WRITE | IOC_READ, "H", 0x07, length)


def HIDIOCGINPUT(length: int) -> int:
    return ioc(IOC_WRITE | IOC_READ, "H", 0x0A, length)


def HIDIOCSOUTPUT(length: int) -> int:
    return ioc(IOC_WRITE | IOC_READ, "H", 0x0B, length)


MAX_REPORT_BYTES = 4096
"""hidraw's HID_MAX_BUFFER_SIZE; no report is longer."""
GONE_ERRNOS = frozenset({errno.ENODEV, errno.EIO, errno.ESHUTDOWN, errno.ENXIO, errno.ECONNRESET})
CONTROL_TIMEOUT_S = 2.0
"""The SDK's CONFIGURATION_QUERY_TIMEOUT."""
HELLO_DATA = b"HIDEMU1 data"
HELLO_CTRL = b"HIDEMU1 ctrl"
_INFO = struct.Struct(">IHH")


class ReportType(IntEnum):
    """HID report types, numbered as in the USB HID class specification."""

    INPUT = 1
    OUTPUT = 2
    FEATURE = 3


class DeviceGone(ConnectionError):
    """The device vanished (unplugged, node removed, emulator stopped); reopen after re-plug."""


class ReportError(OSError):
    """The device is there but refused or did not answer a report request."""


@dataclass(frozen=True)
class HidDeviceInfo:
    """What HIDIOCGRAWINFO says about the device."""

    bustype: int
    vendor_id: int
    product_id: int


class HidTransport(ABC):
    """A HID device as reports: non-blocking input reads, synchronous report requests."""

    path: str

    @abstractmethod
    def fileno(self) -> int:
        """Readable when input reports are pending (for `loop.add_reader`)."""

    @abstractmethod
    def read_report(self) -> bytes | None:
        """One whole input report, or None when none is pending; raises `DeviceGone`."""

    _gone_after_drain: DeviceGone | None = None

    def read_reports(self, max_reports: int = 4096) -> list[bytes]:
        """Every pending input report, up to `max_reports`.

        Reports read before the device turned out to be gone are returned first; the
        `DeviceGone` is raised by the next call, so no event that arrived is lost.
        """
        if self._gone_after_drain is not None:
            raise self._gone_after_drain
        out: list[bytes] = []
        while len(out) < max_reports:
            try:
                report = self.read_report()
            except DeviceGone as exc:
                if not out:
                    raise
                self._gone_after_drain = exc
                break
            if report is None:
                break
            out.append(report)
        return out

    @abstractmethod
    def get_report(self, report_type: ReportType, report_id: int, length: int) -> bytes:
        """Request report `report_id` (`length` bytes, ID included) of type INPUT or FEATURE."""

    @abstractmethod
    def set_report(self, report_type: ReportType, data: bytes) -> None:
        """Send a report (ID first) of type OUTPUT or FEATURE."""

    @abstractmethod
    def device_info(self) -> HidDeviceInfo:
        """Bus type, vendor and product id."""

    @abstractmethod
    def close(self) -> None:
        """Release the device; idempotent."""

    def __enter__(self) -> HidTransport:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _gone(path: str, what: str, exc: OSError | None = None) -> DeviceGone:
    reason = f"{exc.strerror or exc}" if exc is not None else "end of file"
    return DeviceGone(f"HID device {path} vanished during {what}: {reason}")


class HidrawTransport(HidTransport):
    """A Linux hidraw node (/dev/hidrawN), opened read-write and non-blocking."""

    def __init__(self, path: str) -> None:
        self.path = path
        try:
            self._fd: int | None = os.open(path, os.O_RDWR | os.O_NONBLOCK | os.O_CLOEXEC)
        except OSError as exc:
            if exc.errno in GONE_ERRNOS or exc.errno == errno.ENOENT:
                raise _gone(path, "open", exc) from exc
            raise

    def _require_fd(self) -> int:
        if self._fd is None:
            raise DeviceGone(f"HID device {self.path} is closed")
        return self._fd

    def fileno(self) -> int:
        return self._require_fd()

    def read_report(self) -> bytes | None:
        fd = self._require_fd()
        try:
            data = os.read(fd, MAX_REPORT_BYTES)
        except BlockingIOError:
            return None
        except OSError as exc:
            if exc.errno in GONE_ERRNOS:
                raise _gone(self.path, "read", exc) from exc
            raise
        if not data:
            raise _gone(self.path, "read")
        return data

    def _ioctl(self, request: int, buf: bytearray, what: str) -> int:
        fd = self._require_fd()
        try:
            return fcntl.ioctl(fd, request, buf, True)
        except OSError as exc:
            if exc.errno in (errno.ENODEV, errno.ESHUTDOWN, errno.ENXIO):
                raise _gone(self.path, what, exc) from exc
            raise ReportError(exc.errno, f"{what} on {self.path}: {exc.strerror}") from exc

    def get_report(self, report_type: ReportType, report_id: int, length: int) -> bytes:
        if report_type is ReportType.FEATURE:
            request = HIDIOCGFEATURE(length)
        elif report_type is ReportType.INPUT:
            request = HIDIOCGINPUT(length)
        else:
            raise ValueError(f"cannot get a report of type {report_type.name}")
        buf = bytearray(length)
        buf[0] = report_id
        n = self._ioctl(request, buf, f"get {report_type.name.lower()} report 0x{report_id:02X}")
        return bytes(buf[: max(n, 0)])

    def set_report(self, report_type: ReportType, data: bytes) -> None:
        what = f"set {report_type.name.lower()} report 0x{data[0]:02X}"
        if report_type is ReportType.FEATURE:
            self._ioctl(HIDIOCSFEATURE(len(data)), bytearray(data), what)
            return
        if report_type is not ReportType.OUTPUT:
            raise ValueError(f"cannot set a report of type {report_type.name}")
        fd = self._require_fd()
        try:
            written = os.write(fd, data)
        except OSError as exc:
            if exc.errno in GONE_ERRNOS:
                raise _gone(self.path, what, exc) from exc
            raise ReportError(exc.errno, f"{what} on {self.path}: {exc.strerror}") from exc
        if written != len(data):
            raise ReportError(errno.EIO, f"{what}: wrote {written} of {len(data)} bytes")

    def device_info(self) -> HidDeviceInfo:
        buf = bytearray(8)
        self._ioctl(HIDIOCGRAWINFO, buf, "HIDIOCGRAWINFO")
        bustype, vendor, product = struct.unpack("=Ihh", buf)
        return HidDeviceInfo(bustype, vendor & 0xFFFF, product & 0xFFFF)

    def close(self) -> None:
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None


class SeqpacketTransport(HidTransport):
    """An emulated HID device behind a Unix SOCK_SEQPACKET socket (framing: module docstring)."""

    def __init__(self, path: str, timeout_s: float = CONTROL_TIMEOUT_S) -> None:
        self.path = path
        self._data = self._connect(HELLO_DATA, None)
        self._data.setblocking(False)
        try:
            self._ctrl = self._connect(HELLO_CTRL, timeout_s)
        except BaseException:
            self._data.close()
            raise
        self._closed = False

    def _connect(self, hello: bytes, timeout_s: float | None) -> socket.socket:
        sock = socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET | socket.SOCK_CLOEXEC)
        try:
            sock.settimeout(timeout_s if timeout_s is not None else CONTROL_TIMEOUT_S)
            sock.connect(self.path)
            sock.send(hello)
        except (FileNotFoundError, ConnectionRefusedError) as exc:
            sock.close()
            raise _gone(self.path, "open", exc) from exc
        except BaseException:
            sock.close()
            raise
        return sock

    def fileno(self) -> int:
        if self._closed:
            raise DeviceGone(f"HID device {self.path} is closed")
        return self._data.fileno()

    def read_report(self) -> bytes | None:
        if self._closed:
            raise DeviceGone(f"HID device {self.path} is closed")
        try:
            data = self._data.recv(MAX_REPORT_BYTES)
        except BlockingIOError:
            return None
        except OSError as exc:
            if isinstance(exc, ConnectionError) or exc.errno in GONE_ERRNOS:
                raise _gone(self.path, "read", exc) from exc
            raise
        if not data:
            raise _gone(self.path, "read")
        return data

    def _request(self, packet: bytes, what: str) -> bytes:
        if self._closed:
            raise DeviceGone(f"HID device {self.path} is closed")
        try:
            self._ctrl.send(packet)
            reply = self._ctrl.recv(MAX_REPORT_BYTES + 1)
        except TimeoutError as exc:
            raise ReportError(errno.ETIMEDOUT, f"{what} on {self.path}: no reply") from exc
        except OSError as exc:
            if isinstance(exc, ConnectionError) or exc.errno in GONE_ERRNOS:
                raise _gone(self.path, what, exc) from exc
            raise
        if not reply:
            raise _gone(self.path, what)
        if reply[0] != 0:
            raise ReportError(reply[0], f"{what} on {self.path}: {os.strerror(reply[0])}")
        return reply[1:]

    def get_report(self, report_type: ReportType, report_id: int, length: int) -> bytes:
        if report_type not in (ReportType.INPUT, ReportType.FEATURE):
            raise ValueError(f"cannot get a report of type {report_type.name}")
        packet = bytes([ord("G"), report_type, report_id]) + length.to_bytes(2, "big")
        return self._request(packet, f"get {report_type.name.lower()} report 0x{report_id:02X}")

    def set_report(self, report_type: ReportType, data: bytes) -> None:
        if report_type not in (ReportType.OUTPUT, ReportType.FEATURE):
            raise ValueError(f"cannot set a report of type {report_type.name}")
        what = f"set {report_type.name.lower()} report 0x{data[0]:02X}"
        self._request(bytes([ord("S"), report_type]) + bytes(data), what)

    def device_info(self) -> HidDeviceInfo:
        payload = self._request(b"I", "device info")
        if len(payload) != _INFO.size:
            raise ReportError(errno.EPROTO, f"device info reply of {len(payload)} bytes")
        return HidDeviceInfo(*_INFO.unpack(payload))

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self._data.close()
            self._ctrl.close()


def open_transport(devnode: str) -> HidTransport:
    """Open `devnode` with the transport its file type calls for (char device or socket)."""
    try:
        mode = os.stat(devnode).st_mode
    except FileNotFoundError as exc:
        raise _gone(devnode, "open", exc) from exc
    if stat.S_ISCHR(mode):
        return HidrawTransport(devnode)
    if stat.S_ISSOCK(mode):
        return SeqpacketTransport(devnode)
    raise ValueError(f"{devnode} is neither a hidraw character device nor an emulator socket")
