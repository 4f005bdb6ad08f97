"""A TCP link proxy that can cut, fade and heal: the radio link between a drone and the ground.

toxiproxy and `tc netem` are not available here (docs/design.md §7), and a proxy in the path is also
how the laptop fleet gives each drone its own breakable link. Three states:

- `up`: bytes flow both ways (optionally after a fixed delay);
- `cut`: a hard cut — every connection is closed and new ones are refused (closed at once),
  like a radio that reports link loss;
- `fade`: a silent fade — connections stay open but every byte is swallowed, so only the
  Zenoh lease notices (the harder case).

Healing returns to `up`; the Zenoh sessions on both sides reconnect by themselves. The relay
tasks of every connection run in the proxy's TaskGroup (`shared.lifecycle.Component`).
"""

from __future__ import annotations

import asyncio
import logging
from typing import Literal

from shared.lifecycle import Component

log = logging.getLogger(__name__)

LinkState = Literal["up", "cut", "fade"]
_CHUNK = 65536


class LinkProxy(Component):
    """Relays `127.0.0.1:listen_port` to `upstream_host:upstream_port` with link faults."""

    def __init__(
        self, upstream_host: str, upstream_port: int, *, listen_host: str = "127.0.0.1"
    ) -> None:
        super().__init__()
        self.upstream = (upstream_host, upstream_port)
        self.listen_host = listen_host
        self.state: LinkState = "up"
        self.delay_s = 0.0
        self.bytes_forwarded = 0
        self.bytes_swallowed = 0
        self.connections_refused = 0
        self._server: asyncio.Server | None = None
        self._writers: set[asyncio.StreamWriter] = set()
        self._group: asyncio.TaskGroup | None = None
        self._listen_port = 0

    @property
    def port(self) -> int:
        if self._server is None:
            raise RuntimeError("proxy not started")
        return int(self._server.sockets[0].getsockname()[1])

    @property
    def endpoint(self) -> str:
        """The Zenoh endpoint to connect to instead of the upstream."""
        return f"tcp/{self.listen_host}:{self.port}"

    async def start(self, listen_port: int = 0) -> None:
        self._listen_port = listen_port
        await super().start()

    async def open(self) -> None:
        self._server = await asyncio.start_server(self._accept, self.listen_host, self._listen_port)

    def run(self, group: asyncio.TaskGroup) -> None:
        self._group = group  # owner of the relay tasks

    async def stop(self) -> None:
        """Refuse new connections, close the open ones, end their relays."""
        self._group = None
        if self._server is not None:
            self._server.close()
        self._close_all()
        await super().stop()

    async def close(self) -> None:
        if self._server is not None:
            await self._server.wait_closed()

    def cut(self) -> None:
        """Hard cut: close everything now and refuse new connections until `heal()`."""
        self.state = "cut"
        self._close_all()

    def fade(self) -> None:
        """Silent fade: keep connections open, swallow every byte until `heal()`."""
        self.state = "fade"

    def heal(self) -> None:
        """Back to a working link. A faded connection carried a torn byte stream, so it is
        closed too: the peers reconnect cleanly, as they would after a real radio fade."""
        was = self.state
        self.state = "up"
        if was == "fade":
            self._close_all()

    def _close_all(self) -> None:
        for writer in list(self._writers):
            writer.close()
        self._writers.clear()

    async def _accept(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        if self.state == "cut" or self._group is None:
            self.connections_refused += 1
            writer.close()
            return
        try:
            up_reader, up_writer = await asyncio.open_connection(*self.upstream)
        except OSError as error:
            log.info("upstream unreachable", extra={"fields": {"reason": str(error)}})
            writer.close()
            return
        if self._group is None:  # stopped while connecting upstream
            writer.close()
            up_writer.close()
            return
        self._writers.update((writer, up_writer))
        for source, sink in ((reader, up_writer), (up_reader, writer)):
            self._group.create_task(self._pump(source, sink))

    async def _pump(self, source: asyncio.StreamReader, sink: asyncio.StreamWriter) -> None:
        try:
            while data := await source.read(_CHUNK):
                if self.state != "up":
                    self.bytes_swallowed += len(data)
                    continue
                if self.delay_s:
                    await asyncio.sleep(self.delay_s)
                sink.write(data)
                await sink.drain()
                self.bytes_forwarded += len(data)
        except (ConnectionError, OSError) as error:
            log.debug("link pump ended", extra={"fields": {"reason": str(error)}})
        finally:
            self._writers.discard(sink)
            sink.close()
