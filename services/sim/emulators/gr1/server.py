"""Serve an emulated GR1 on a Unix SOCK_SEQPACKET socket, in real time, on its own thread.

Why a thread of its own: the driver's control requests are synchronous (like hidraw ioctls);
if the emulator shared the driver's event loop, a request would wait for a reply that loop can
never send. One thread per device with a `selectors` loop keeps each emulator independent of
whoever hosts it (the world process, a test).

Framing: see `shared.devices.gr1.hid` (hello packet per connection, one packet per input
report on data connections, request/reply on control connections).
"""

from __future__ import annotations

import errno
import logging
import os
import selectors
import socket
import struct
import threading
import time
from collections.abc import Callable
from pathlib import Path

from services.sim.emulators.gr1.device import ControlRefused, GR1Device
from shared.devices.gr1.hid import HELLO_CTRL, HELLO_DATA, MAX_REPORT_BYTES, ReportType

log = logging.getLogger(__name__)

BUS_USB = 0x03
MAX_UNIX_PATH = 107
_INFO = struct.Struct(">IHH")


class EmulatorServer:
    """Runs `device` behind `socket_path` until `stop()`: reports out, control requests in."""

    def __init__(
        self,
        device: GR1Device,
        socket_path: str | Path,
        *,
        tick_s: float = 0.005,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.device = device
        self.socket_path = str(socket_path)
        if len(os.fsencode(self.socket_path)) > MAX_UNIX_PATH:
            raise ValueError(f"socket path {self.socket_path} is longer than {MAX_UNIX_PATH} bytes")
        self.tick_s = tick_s
        self._clock = clock
        self.lock = threading.Lock()
        """Held while the device state changes; take it to call `device.set_rates` safely."""
        self.dropped_reports = 0
        """Reports not delivered because a reader's socket buffer was full (like hidraw's ring)."""
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._listener: socket.socket | None = None

    def start(self) -> None:
        Path(self.socket_path).unlink(missing_ok=True)
        listener = socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET | socket.SOCK_CLOEXEC)
        listener.bind(self.socket_path)
        listener.listen(8)
        listener.setblocking(False)
        self._listener = listener
        self._stop.clear()
        self._thread = threading.Thread(
            target=self._run, name=f"gr1-emulator-{self.device.serial}", daemon=True
        )
        self._thread.start()

    def stop(self) -> None:
        """Unplug: close every connection (readers see EOF) and remove the socket."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
            if self._thread.is_alive():
                log.warning("emulator %s: server thread did not stop in 5 s", self.socket_path)
            self._thread = None

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def _run(self) -> None:
        assert self._listener is not None
        sel = selectors.DefaultSelector()
        sel.register(self._listener, selectors.EVENT_READ, "listen")
        data_clients: set[socket.socket] = set()
        last = self._clock()
        try:
            while not self._stop.is_set():
                for key, _ in sel.select(timeout=self.tick_s):
                    sock = key.fileobj
                    assert isinstance(sock, socket.socket)
                    if key.data == "listen":
                        try:
                            conn, _ = sock.accept()
                        except BlockingIOError:
                            continue
                        conn.setblocking(False)
                        sel.register(conn, selectors.EVENT_READ, "hello")
                    else:
                        self._on_packet(sel, sock, key.data, data_clients)
                now = self._clock()
                with self.lock:
                    reports = self.device.generate(max(0.0, now - last))
                last = now
                if reports:
                    self._broadcast(sel, reports, data_clients)
        finally:
            for key in list(sel.get_map().values()):
                sock = key.fileobj
                sel.unregister(sock)
                assert isinstance(sock, socket.socket)
                sock.close()
            sel.close()
            Path(self.socket_path).unlink(missing_ok=True)

    def _drop(self, sel: selectors.BaseSelector, sock: socket.socket, clients: set) -> None:
        clients.discard(sock)
        sel.unregister(sock)
        sock.close()

    def _broadcast(
        self, sel: selectors.BaseSelector, reports: list[bytes], clients: set[socket.socket]
    ) -> None:
        for sock in list(clients):
            for i, report in enumerate(reports):
                try:
                    sock.send(report)
                except BlockingIOError:
                    self.dropped_reports += len(reports) - i
                    break
                except OSError:
                    self._drop(sel, sock, clients)
                    break
        if not clients:
            self.dropped_reports += len(reports)

    def _on_packet(
        self,
        sel: selectors.BaseSelector,
        sock: socket.socket,
        role: str,
        data_clients: set[socket.socket],
    ) -> None:
        try:
            packet = sock.recv(MAX_REPORT_BYTES + 8)
        except BlockingIOError:
            return
        except OSError:
            packet = b""
        if not packet:
            self._drop(sel, sock, data_clients)
            return
        if role == "hello":
            if packet == HELLO_DATA:
                sel.modify(sock, selectors.EVENT_READ, "data")
                data_clients.add(sock)
            elif packet == HELLO_CTRL:
                sel.modify(sock, selectors.EVENT_READ, "ctrl")
            else:
                log.warning("emulator %s: bad hello %r", self.socket_path, packet[:16])
                self._drop(sel, sock, data_clients)
            return
        if role == "data":  # a hidraw write(): an output report, no reply
            try:
                with self.lock:
                    self.device.handle_set(packet)
            except ControlRefused as exc:
                log.warning("emulator %s: output report refused: %s", self.socket_path, exc)
            return
        reply = self._control(packet)
        try:
            sock.send(reply)
        except OSError:
            self._drop(sel, sock, data_clients)

    def _control(self, packet: bytes) -> bytes:
        op = packet[:1]
        try:
            with self.lock:
                if op == b"I" and len(packet) == 1:
                    info = _INFO.pack(BUS_USB, self.device.vendor_id, self.device.product_id)
                    return b"\0" + info
                if op == b"G" and len(packet) == 5:
                    ReportType(packet[1])
                    length = int.from_bytes(packet[3:5], "big")
                    return b"\0" + self.device.handle_get(packet[2], length)
                if op == b"S" and len(packet) >= 3:
                    ReportType(packet[1])
                    self.device.handle_set(packet[2:])
                    return b"\0"
        except ControlRefused as exc:
            return bytes([exc.errno])
        except ValueError:
            return bytes([errno.EINVAL])
        return bytes([errno.EINVAL])
