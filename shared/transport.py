"""Byte links to navigation devices, chosen by a pymavlink-style connection string.

Real autopilots, RTK receivers and their emulators meet the service at this boundary, so a
service never knows whether it is simulated. Syntax (`PROTO+` prefix optional, default MAVLink):

    udpin:HOST:PORT          listen on HOST:PORT; replies go to the last sender (companion side
                             of an autopilot that sends telemetry to us; PORT 0 = any free port)
    udpout:HOST:PORT         send to HOST:PORT from an ephemeral port; receive the replies there
    tcp:HOST:PORT            connect to a TCP server (SITL, MAVProxy, a Swift receiver's port)
    /dev/ttyACM0,921600      a serial device with its baud rate (default 57600 MAVLink, 115200 SBP)
    serial:/dev/ttyX,BAUD    the same, explicit
    sbp+tcp:HOST:PORT        Swift Binary Protocol over TCP (Piksi/Duro default port 55555)
    sbp+udpin:HOST:PORT      SBP datagrams sent to us
    sbp+serial:/dev/ttyX,BAUD

Every link is asyncio-native (`recv()`/`send()`), reads in chunks and never blocks the loop.
"""

from __future__ import annotations

import asyncio
import os
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal, Protocol

Protocol_ = Literal["mavlink", "sbp"]
Kind = Literal["udpin", "udpout", "tcp", "serial"]

DEFAULT_BAUD: dict[str, int] = {"mavlink": 57600, "sbp": 115200}
_QUEUE = 1024


class ConnectionStringError(ValueError):
    """A connection string that does not parse; the message shows the accepted forms."""


@dataclass(frozen=True)
class Endpoint:
    """A parsed connection string."""

    protocol: Protocol_
    kind: Kind
    host: str = ""
    port: int = 0
    device: str = ""
    baud: int = 0

    def __str__(self) -> str:
        prefix = "sbp+" if self.protocol == "sbp" else ""
        if self.kind == "serial":
            return f"{prefix}serial:{self.device},{self.baud}"
        return f"{prefix}{self.kind}:{self.host}:{self.port}"


def parse_connection(text: str) -> Endpoint:
    """Parse a connection string (see the module docstring) or raise `ConnectionStringError`."""
    s = text.strip()
    protocol: Protocol_ = "mavlink"
    if s.startswith("sbp+"):
        protocol, s = "sbp", s[4:]
    elif s.startswith("mavlink+"):
        s = s[8:]
    if s.startswith("serial:"):
        s = s[7:]
    elif s.startswith(("udpin:", "udpout:", "tcp:", "udp:")):
        kind_text, _, rest = s.partition(":")
        kind: Kind = "udpin" if kind_text == "udp" else kind_text  # type: ignore[assignment]
        host, sep, port_text = rest.rpartition(":")
        if not sep or not host:
            raise ConnectionStringError(f"connection {text!r}: expected {kind_text}:HOST:PORT")
        try:
            port = int(port_text)
        except ValueError:
            raise ConnectionStringError(
                f"connection {text!r}: port {port_text!r} is not a number"
            ) from None
        if not 0 <= port <= 65535 or (port == 0 and kind != "udpin"):
            raise ConnectionStringError(f"connection {text!r}: port {port} out of range")
        return Endpoint(protocol, kind, host=host, port=port)
    if not s.startswith("/"):
        raise ConnectionStringError(
            f"connection {text!r}: use udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT, "
            "/dev/DEVICE[,BAUD] or serial:/dev/DEVICE,BAUD (prefix sbp+ for Swift receivers)"
        )
    device, _, baud_text = s.partition(",")
    try:
        baud = int(baud_text) if baud_text else DEFAULT_BAUD[protocol]
    except ValueError:
        raise ConnectionStringError(
            f"connection {text!r}: baud {baud_text!r} is not a number"
        ) from None
    if baud <= 0:
        raise ConnectionStringError(f"connection {text!r}: baud must be positive")
    return Endpoint(protocol, "serial", device=device, baud=baud)


class Link(Protocol):
    """A byte link: chunks in, bytes out. `recv()` raises `ConnectionError` when closed."""

    counters: dict[str, int]

    async def recv(self) -> bytes: ...

    def send(self, data: bytes) -> None: ...

    def close(self) -> None: ...


class _Udp(asyncio.DatagramProtocol):
    """Datagrams into a bounded queue; a full queue drops (counted), never blocks."""

    def __init__(self, link: UdpLink) -> None:
        self.link = link

    def datagram_received(self, data: bytes, addr: tuple) -> None:
        self.link._on_datagram(data, addr)

    def error_received(self, exc: Exception) -> None:
        self.link.counters["socket_errors"] += 1


class UdpLink:
    """`udpin` (bind, answer the last peer) or `udpout` (send to a fixed peer)."""

    def __init__(self) -> None:
        self.counters = {"rx_bytes": 0, "tx_bytes": 0, "rx_dropped": 0, "tx_no_peer": 0}
        self.counters["socket_errors"] = 0
        self._queue: asyncio.Queue[bytes] = asyncio.Queue(_QUEUE)
        self._transport: asyncio.DatagramTransport | None = None
        self._receiver: Callable[[bytes], None] | None = None
        self.peer: tuple | None = None
        self._fixed_peer = False

    def set_receiver(self, receiver: Callable[[bytes], None] | None) -> None:
        """Hand each datagram to `receiver` as it arrives, instead of queueing it for `recv()`.

        Why: a datagram is a whole unit of work; calling its consumer from the protocol
        callback saves the queue and the task switch per datagram (at 20+ datagrams a second
        per autopilot that was a tenth of fusion's CPU). `receiver` must not block or raise.
        """
        self._receiver = receiver

    @classmethod
    async def open(cls, ep: Endpoint) -> UdpLink:
        link = cls()
        loop = asyncio.get_running_loop()
        if ep.kind == "udpin":
            transport, _ = await loop.create_datagram_endpoint(
                lambda: _Udp(link), local_addr=(ep.host, ep.port)
            )
        else:
            transport, _ = await loop.create_datagram_endpoint(
                lambda: _Udp(link), remote_addr=(ep.host, ep.port)
            )
            link.peer = (ep.host, ep.port)
            link._fixed_peer = True
        link._transport = transport
        return link

    @property
    def local_address(self) -> tuple:
        assert self._transport is not None
        return self._transport.get_extra_info("sockname")

    def _on_datagram(self, data: bytes, addr: tuple) -> None:
        self.counters["rx_bytes"] += len(data)
        if not self._fixed_peer:
            self.peer = addr
        if self._receiver is not None:
            self._receiver(data)
            return
        try:
            self._queue.put_nowait(data)
        except asyncio.QueueFull:
            self.counters["rx_dropped"] += 1

    async def recv(self) -> bytes:
        if self._transport is None or self._transport.is_closing():
            raise ConnectionError("udp link closed")
        return await self._queue.get()

    def send(self, data: bytes) -> None:
        if self._transport is None or self.peer is None:
            self.counters["tx_no_peer"] += 1
            return
        self.counters["tx_bytes"] += len(data)
        if self._fixed_peer:
            self._transport.sendto(data)
        else:
            self._transport.sendto(data, self.peer)

    def close(self) -> None:
        if self._transport is not None:
            self._transport.close()


class StreamLink:
    """TCP (or any asyncio stream)."""

    def __init__(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        self.counters = {"rx_bytes": 0, "tx_bytes": 0}
        self._reader, self._writer = reader, writer

    @classmethod
    async def open(cls, ep: Endpoint) -> StreamLink:
        reader, writer = await asyncio.open_connection(ep.host, ep.port)
        return cls(reader, writer)

    async def recv(self) -> bytes:
        data = await self._reader.read(4096)
        if not data:
            raise ConnectionError("tcp link closed by peer")
        self.counters["rx_bytes"] += len(data)
        return data

    def send(self, data: bytes) -> None:
        self.counters["tx_bytes"] += len(data)
        self._writer.write(data)

    def close(self) -> None:
        self._writer.close()


class SerialLink:
    """A tty configured by pyserial, read through the event loop's fd reader (no thread)."""

    def __init__(self, port: object, fd: int) -> None:
        self.counters = {"rx_bytes": 0, "tx_bytes": 0, "rx_dropped": 0}
        self._port = port
        self._fd = fd
        self._queue: asyncio.Queue[bytes] = asyncio.Queue(_QUEUE)
        self._closed = False
        self._loop = asyncio.get_running_loop()
        self._loop.add_reader(fd, self._readable)

    @classmethod
    async def open(cls, ep: Endpoint) -> SerialLink:
        import serial  # pyserial: only needed for real devices

        port = serial.Serial(ep.device, ep.baud, timeout=0)
        return cls(port, port.fileno())

    def _readable(self) -> None:
        try:
            data = os.read(self._fd, 4096)
        except BlockingIOError:
            return
        except OSError:
            data = b""
        if not data:  # device unplugged: wake the reader with the empty sentinel
            self.close()
        else:
            self.counters["rx_bytes"] += len(data)
        try:
            self._queue.put_nowait(data)
        except asyncio.QueueFull:
            self.counters["rx_dropped"] += 1

    async def recv(self) -> bytes:
        data = await self._queue.get()
        if not data or self._closed:
            raise ConnectionError("serial device closed")
        return data

    def send(self, data: bytes) -> None:
        self.counters["tx_bytes"] += len(data)
        os.write(self._fd, data)

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self._loop.remove_reader(self._fd)
            self._port.close()  # type: ignore[attr-defined]


async def open_link(ep: Endpoint | str) -> UdpLink | StreamLink | SerialLink:
    """Open the link an endpoint (or connection string) names."""
    if isinstance(ep, str):
        ep = parse_connection(ep)
    if ep.kind in ("udpin", "udpout"):
        return await UdpLink.open(ep)
    if ep.kind == "tcp":
        return await StreamLink.open(ep)
    return await SerialLink.open(ep)
