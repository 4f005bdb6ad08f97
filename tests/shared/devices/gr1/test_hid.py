"""HID transports: ioctl numbers, transport choice by node type, DeviceGone on a vanished device."""

from __future__ import annotations

import errno
import os
import socket
import struct
from pathlib import Path

import pytest

from shared.devices.gr1 import hid


def test_ioctl_numbers_match_the_kernel_headers() -> None:
    # Values of the linux/hidraw.h macros as compiled on x86-64/arm64 (asm-generic ioctl.h).
    assert hid.HIDIOCGRAWINFO == 0x80084803
    assert hid.HIDIOCSFEATURE(9) == 0xC0094806
    assert hid.HIDIOCGFEATURE(9) == 0xC0094807
    assert hid.HIDIOCGINPUT(3) == 0xC003480A
    assert hid.HIDIOCSOUTPUT(3) == 0xC003480B


def test_ioc_rejects_sizes_beyond_14_bits() -> None:
    with pytest.raises(ValueError, match="14 bits"):
        hid.ioc(hid.IOC_READ, "H", 1, 1 << 14)


def test_missing_node_is_device_gone(tmp_path: Path) -> None:
    with pytest.raises(hid.DeviceGone, match="open"):
        hid.open_transport(str(tmp_path / "hidraw9"))


def test_regular_file_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "not-a-device"
    path.write_bytes(b"")
    with pytest.raises(ValueError, match="neither a hidraw"):
        hid.open_transport(str(path))


def test_char_device_gets_the_hidraw_transport() -> None:
    # /dev/null is a character device: the hidraw transport opens it; it reads EOF, which is
    # what a vanished device looks like, and rejects HID ioctls (ENOTTY) as a report error.
    transport = hid.open_transport("/dev/null")
    try:
        assert isinstance(transport, hid.HidrawTransport)
        with pytest.raises(hid.DeviceGone, match="vanished during read"):
            transport.read_report()
        with pytest.raises(hid.ReportError):
            transport.device_info()
        with pytest.raises(hid.ReportError):
            transport.get_report(hid.ReportType.FEATURE, 0x82, 2)
    finally:
        transport.close()
    with pytest.raises(hid.DeviceGone, match="closed"):
        transport.read_report()


def test_socket_gets_the_seqpacket_transport_and_eof_is_device_gone(short_dir: Path) -> None:
    path = str(short_dir / "dev.sock")
    listener = socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET)
    listener.bind(path)
    listener.listen(2)
    transport = hid.open_transport(path)
    try:
        assert isinstance(transport, hid.SeqpacketTransport)
        data, _ = listener.accept()
        ctrl, _ = listener.accept()
        assert data.recv(64) == hid.HELLO_DATA
        assert ctrl.recv(64) == hid.HELLO_CTRL
        assert transport.read_report() is None  # nothing pending: non-blocking
        data.send(b"\x04" + bytes(62))
        data.send(b"\x04\x01\x11" + bytes(60))
        reports = transport.read_reports()
        assert [len(r) for r in reports] == [63, 63]  # one packet = one whole report
        ctrl.send(b"\x20")  # a reply with errno 32 (EPIPE): the device stalled the request
        with pytest.raises(hid.ReportError, match="Broken pipe"):
            transport.set_report(hid.ReportType.OUTPUT, b"\x02\x05")
        assert ctrl.recv(64) == b"S\x02\x02\x05"
        data.close()
        with pytest.raises(hid.DeviceGone, match="end of file"):
            transport.read_report()
        ctrl.close()
        with pytest.raises(hid.DeviceGone):
            transport.get_report(hid.ReportType.INPUT, 0x82, 2)
    finally:
        transport.close()
        listener.close()


def test_connection_reset_is_device_gone(short_dir: Path) -> None:
    path = str(short_dir / "dev.sock")
    listener = socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET)
    listener.bind(path)
    listener.listen(2)
    transport = hid.SeqpacketTransport(path)
    try:
        listener.close()  # unaccepted connections are reset when the listener goes
        with pytest.raises(hid.DeviceGone):
            for _ in range(3):
                transport.read_report()
    finally:
        transport.close()


def test_no_listener_is_device_gone(short_dir: Path) -> None:
    with pytest.raises(hid.DeviceGone):
        hid.SeqpacketTransport(str(short_dir / "nobody.sock"))


class FakeHidrawKernel:
    """Stands in for the hidraw ioctls on an fd: records requests, answers like the kernel."""

    def __init__(self) -> None:
        self.calls: list[tuple[int, bytes]] = []
        self.fail_errno: int | None = None

    def ioctl(self, fd: int, request: int, buf: bytearray, mutate: bool = True) -> int:
        assert mutate
        self.calls.append((request, bytes(buf)))
        if self.fail_errno is not None:
            raise OSError(self.fail_errno, os.strerror(self.fail_errno))
        if request == hid.HIDIOCGRAWINFO:
            buf[:] = struct.pack("=Ihh", 3, 0x04D8, 0x0101)
            return 0
        if request in (hid.HIDIOCGINPUT(len(buf)), hid.HIDIOCGFEATURE(len(buf))):
            assert buf[0] == 0x89  # the report id goes in byte 0
            buf[1:3] = b"\x00\x20"
            return 3
        return len(buf)


@pytest.fixture
def fake_hidraw(monkeypatch):
    kernel = FakeHidrawKernel()
    monkeypatch.setattr(hid.fcntl, "ioctl", kernel.ioctl)
    transport = hid.HidrawTransport("/dev/null")
    yield transport, kernel
    transport.close()


def test_hidraw_requests_use_the_right_ioctls(fake_hidraw) -> None:
    transport, kernel = fake_hidraw
    assert transport.device_info() == hid.HidDeviceInfo(3, 0x04D8, 0x0101)
    assert transport.get_report(hid.ReportType.INPUT, 0x89, 3) == b"\x89\x00\x20"
    assert transport.get_report(hid.ReportType.FEATURE, 0x89, 3) == b"\x89\x00\x20"
    transport.set_report(hid.ReportType.FEATURE, b"\x02\x07")
    assert [req for req, _ in kernel.calls] == [
        hid.HIDIOCGRAWINFO,
        hid.HIDIOCGINPUT(3),
        hid.HIDIOCGFEATURE(3),
        hid.HIDIOCSFEATURE(2),
    ]
    assert kernel.calls[-1][1] == b"\x02\x07"
    with pytest.raises(ValueError, match="cannot get"):
        transport.get_report(hid.ReportType.OUTPUT, 0x89, 3)
    with pytest.raises(ValueError, match="cannot set"):
        transport.set_report(hid.ReportType.INPUT, b"\x02\x07")


def test_hidraw_output_reports_are_written(fake_hidraw, monkeypatch) -> None:
    transport, _ = fake_hidraw
    written: list[bytes] = []
    monkeypatch.setattr(hid.os, "write", lambda fd, data: written.append(data) or len(data))
    transport.set_report(hid.ReportType.OUTPUT, b"\x09\x00\x28")
    assert written == [b"\x09\x00\x28"]


@pytest.mark.parametrize(
    ("code", "error"),
    [
        (errno.ENODEV, hid.DeviceGone),
        (errno.ESHUTDOWN, hid.DeviceGone),
        (errno.EPIPE, hid.ReportError),
        (errno.ETIMEDOUT, hid.ReportError),
    ],
)
def test_hidraw_ioctl_errors_map_to_gone_or_refused(fake_hidraw, code: int, error: type) -> None:
    transport, kernel = fake_hidraw
    kernel.fail_errno = code
    with pytest.raises(error):
        transport.get_report(hid.ReportType.INPUT, 0x89, 3)


@pytest.mark.parametrize("code", [errno.EIO, errno.ENODEV, errno.ESHUTDOWN])
def test_hidraw_read_errors_of_a_vanished_device_are_device_gone(
    fake_hidraw, monkeypatch, code: int
) -> None:
    transport, _ = fake_hidraw

    def read(fd: int, n: int) -> bytes:
        raise OSError(code, os.strerror(code))

    monkeypatch.setattr(hid.os, "read", read)
    with pytest.raises(hid.DeviceGone, match="vanished during read"):
        transport.read_reports()


def test_hidraw_nothing_pending_is_none(fake_hidraw, monkeypatch) -> None:
    transport, _ = fake_hidraw

    def read(fd: int, n: int) -> bytes:
        raise BlockingIOError(errno.EAGAIN, "try again")

    monkeypatch.setattr(hid.os, "read", read)
    assert transport.read_report() is None
    assert transport.read_reports() == []
