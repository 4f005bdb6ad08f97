"""The dashboard's HTTP and WebSocket server (aiohttp), inside the ground station's event loop.

Routes:

- `GET /` the page, `GET /static/…` its script and style (nothing from the internet);
- `GET /ws` a WebSocket: the state snapshot (`DashboardState.snapshot`, JSON text) at up to
  `PUSH_HZ`, only when it changed (and once a second regardless, so ages and alarms move
  while the mesh is quiet);
- `GET /api/state` the same snapshot as JSON, for scripts and tests;
- the console's routes (`services/ground_station/console/routes.py`): session, login, logout,
  the mission-control API, and the access policy in front of all of these;
- `GET /products/` a JSON list of the mission products present in the station's `--out`
  directory, and `GET /products/{name}` one of them, read-only. Only the names the ground
  station writes are served (`PRODUCT_NAME`), resolved inside the directory: nothing else that
  lives there (logs, run files) and no path traversal.

A slow client must not slow the station: each client has one pending slot (the newest
snapshot replaces an unsent one, counted as `dropped`) and its own sender task; a send that
takes longer than `SEND_TIMEOUT_S` closes that client. The snapshot is encoded once per push
for all clients.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import re
import socket
import ssl
import time
from collections.abc import AsyncIterator, Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import msgspec
from aiohttp import WSMsgType, web

from services.ground_station.console.control import MissionControl
from services.ground_station.console.desk import MissionDesk
from services.ground_station.console.operators import OperatorStore
from services.ground_station.console.preflight_poll import MeshPreflight
from services.ground_station.console.routes import Console
from services.ground_station.dashboard.address import url_of
from services.ground_station.dashboard.estimate import estimate_contour
from services.ground_station.dashboard.state import DashboardState
from shared import keys
from shared.lifecycle import Component, running
from shared.messages import Message

if TYPE_CHECKING:
    from services.ground_station.service import GroundStation

log = logging.getLogger(__name__)

STATIC_DIR = Path(__file__).parent / "static"
PUSH_HZ = 5.0
KEEPALIVE_S = 1.0
CONTOUR_PERIOD_S = 2.0
SEND_TIMEOUT_S = 10.0
MAX_CLIENTS = 32
PRODUCT_NAME = re.compile(
    r"(mission\.mcap|track\.csv|measurements\.csv|metrics\.json|products\.json|plot\.png"
    r"|map\.png|map\.tif|contour\.geojson|contour\.kml|report\.html"
    r"|spectra/[A-Za-z0-9_][A-Za-z0-9_.\-]{0,127}\.n42)"
)
"""The files the ground station writes into --out (services/ground_station/products.py)."""


class DashboardBindError(RuntimeError):
    """The dashboard's address cannot be bound (in use, not local, no permission)."""


@dataclass(eq=False)  # identity: clients live in a set
class _Client:
    """One WebSocket client: one pending snapshot slot and its own sender task."""

    ws: web.WebSocketResponse
    pending: str | None = None
    wake: asyncio.Event = field(default_factory=asyncio.Event)
    sent: int = 0
    dropped: int = 0

    def offer(self, text: str) -> None:
        if self.pending is not None:
            self.dropped += 1
        self.pending = text
        self.wake.set()


@dataclass(eq=False)  # a Component: identity, as its tasks refer to it
class DashboardServer(Component):
    """Serves `state` on (host, port); `start()` returns the URL actually bound."""

    state: DashboardState
    out_dir: Path
    host: str
    port: int
    clock_ns: Callable[[], int] = time.time_ns
    clients: set[_Client] = field(default_factory=set)
    errors: int = 0
    console: Console | None = None
    """Logins and mission control; None: a read-only page with no login (tests, tools)."""
    ssl_context: ssl.SSLContext | None = None
    """HTTPS with this context (the fleet PKI's certificate in deployed fleets)."""
    one_time_login: bool = False
    """Log a one-time login URL with `dashboard up` (`radswarm demo` prints it)."""

    def __post_init__(self) -> None:
        super().__init__()
        self._runner: web.AppRunner | None = None
        self._encoder = msgspec.json.Encoder()
        self.url = ""

    # --- observers: the ground station calls these for every message and token ------------

    def observe_message(self, key: str, message: Message) -> None:
        self.state.on_message(key, message, self.clock_ns())

    def observe_liveliness(self, key: str, alive: bool) -> None:
        self.state.on_liveliness(key, alive, self.clock_ns())

    # --- lifecycle (`Component`: the server, then its two loops in a TaskGroup) -------------

    async def start(self) -> str:
        """Bind, serve and start the push and contour loops; returns the URL."""
        await super().start()
        return self.url

    async def open(self) -> None:
        app = web.Application(client_max_size=64 * 1024)  # the API takes small JSON bodies
        if self.console is not None:
            self.console.routes(app)
        app.router.add_get("/", self._index)
        app.router.add_get("/api/state", self._api_state)
        app.router.add_get("/ws", self._websocket)
        app.router.add_get("/products/", self._product_list)
        app.router.add_get("/products/{name:.+}", self._product)
        app.router.add_static("/static/", STATIC_DIR, show_index=False, follow_symlinks=False)
        app.on_shutdown.append(self._close_clients)
        runner = web.AppRunner(app, access_log=None, handle_signals=False)
        await runner.setup()
        try:
            await web.TCPSite(runner, self.host, self.port, ssl_context=self.ssl_context).start()
        except OSError as error:
            await runner.cleanup()
            raise DashboardBindError(
                f"cannot serve the dashboard on {self.host}:{self.port}: {error.strerror or error}"
                " (choose another address with --http HOST:PORT; port 0 picks a free one)"
            ) from error
        self._runner = runner
        host, port = runner.addresses[0][:2]
        self.url = url_of(str(host), int(port), https=self.ssl_context is not None)
        fields = {"url": self.url}
        if self.console is not None and self.console.login_required and not self.console.https:
            log.warning(
                "dashboard on a non-loopback address without HTTPS: logins are refused",
                extra={"fields": fields},
            )
        if self.console is not None and self.one_time_login:
            fields["login_url"] = f"{self.url}login?token={self.console.one_time_login()}"
        log.info("dashboard up", extra={"fields": fields})

    def run(self, group: asyncio.TaskGroup) -> None:
        group.create_task(self._push_loop(), name="dashboard-push")
        group.create_task(self._contour_loop(), name="dashboard-contour")

    async def close(self) -> None:
        if self._runner is not None:
            await self._runner.cleanup()
            self._runner = None

    async def _close_clients(self, _app: web.Application) -> None:
        for client in list(self.clients):
            await client.ws.close(code=1001, message=b"ground station stopping")

    # --- periodic work ---------------------------------------------------------------------

    async def _push_loop(self) -> None:
        """Encode the snapshot once and offer it to every client, when it changed."""
        pushed_revision, pushed_ns = -1, 0
        loop = asyncio.get_running_loop()
        period_s = 1.0 / PUSH_HZ
        tick = loop.time()
        while True:  # a fixed schedule: the work of one push does not lower the rate
            tick = max(tick + period_s, loop.time() - period_s)
            await asyncio.sleep(max(0.0, tick - loop.time()))
            now = self.clock_ns()
            moved = self.state.revision != pushed_revision
            if not self.clients or not (moved or now - pushed_ns >= KEEPALIVE_S * 1e9):
                continue
            text = self._encode(now)
            pushed_revision, pushed_ns = self.state.revision, now
            for client in self.clients:
                client.offer(text)

    async def _contour_loop(self) -> None:
        """Re-estimate the contour off the loop when new measurements came in."""
        done = -1
        while True:
            await asyncio.sleep(CONTOUR_PERIOD_S)
            mission = self.state.mission
            held = len(self.state.followed)
            if mission is None or mission.contour_cps <= 0.0 or held == done:
                continue
            measurements = list(self.state.followed)
            try:
                lines = await asyncio.to_thread(
                    estimate_contour, measurements, mission.roi, mission.contour_cps
                )
            except Exception:  # a bad estimate must not stop the live view; logged, counted
                self.errors += 1
                log.exception("dashboard contour estimate failed")
                continue
            done = held
            self.state.set_contour(lines, self.clock_ns())

    def _encode(self, now_ns: int) -> str:
        snapshot = self.state.snapshot(now_ns)
        snapshot["server"] = {
            "clients": len(self.clients),
            "dropped": sum(c.dropped for c in self.clients),
            "errors": self.errors,
        }
        if self.console is not None:
            snapshot["console"] = self.console.snapshot()
        return self._encoder.encode(snapshot).decode()

    # --- handlers --------------------------------------------------------------------------

    async def _index(self, _request: web.Request) -> web.StreamResponse:
        return web.FileResponse(STATIC_DIR / "index.html", headers={"Cache-Control": "no-store"})

    async def _api_state(self, _request: web.Request) -> web.Response:
        return web.Response(
            text=self._encode(self.clock_ns()),
            content_type="application/json",
            headers={"Cache-Control": "no-store"},
        )

    async def _websocket(self, request: web.Request) -> web.StreamResponse:
        if len(self.clients) >= MAX_CLIENTS:
            return web.Response(status=503, text=f"at most {MAX_CLIENTS} dashboard clients")
        ws = web.WebSocketResponse(heartbeat=10.0)
        await ws.prepare(request)
        client = _Client(ws)
        self.clients.add(client)
        client.offer(self._encode(self.clock_ns()))
        try:
            async with running(self._send(client)):
                async for message in ws:  # the page sends nothing; this waits for close
                    if message.type == WSMsgType.ERROR:
                        break
        finally:
            self.clients.discard(client)
        return ws

    async def _send(self, client: _Client) -> None:
        while not client.ws.closed:
            await client.wake.wait()
            client.wake.clear()
            text, client.pending = client.pending, None
            if text is None:
                continue
            try:
                await asyncio.wait_for(client.ws.send_str(text), SEND_TIMEOUT_S)
            except (TimeoutError, ConnectionError) as error:
                log.warning(
                    "dashboard client dropped",
                    extra={"fields": {"reason": type(error).__name__, "sent": client.sent}},
                )
                await client.ws.close(code=1008, message=b"too slow")
                return
            client.sent += 1

    async def _product_list(self, _request: web.Request) -> web.Response:
        return web.json_response(
            self.products(), headers={"Cache-Control": "no-store"}, dumps=_json_dumps
        )

    async def _product(self, request: web.Request) -> web.StreamResponse:
        path = self.product_path(request.match_info["name"])
        if path is None:
            raise web.HTTPNotFound(text="no such mission product")
        return web.FileResponse(path, headers={"Cache-Control": "no-store"})

    # --- products --------------------------------------------------------------------------

    def product_path(self, name: str) -> Path | None:
        """The file for a product `name`, or None: not a product name, absent, or outside."""
        if PRODUCT_NAME.fullmatch(name) is None:
            return None
        root = self.out_dir.resolve()
        path = (root / name).resolve()
        if not path.is_relative_to(root) or not path.is_file():
            return None
        return path

    def products(self) -> list[dict[str, Any]]:
        """The products present now, with their sizes (mission.mcap grows during the mission)."""
        root = self.out_dir.resolve()
        if not root.is_dir():
            return []
        candidates = [p for p in root.iterdir() if p.is_file()]
        spectra = root / "spectra"
        if spectra.is_dir():
            candidates += [p for p in spectra.iterdir() if p.is_file()]
        out = []
        for p in sorted(candidates):
            name = p.relative_to(root).as_posix()
            if self.product_path(name) is not None:
                out.append({"name": name, "bytes": p.stat().st_size, "url": f"/products/{name}"})
        return out


def _json_dumps(value: Any) -> str:
    return msgspec.json.encode(value).decode()


def check_bindable(host: str, port: int) -> None:
    """Raise `DashboardBindError` now if (host, port) cannot be bound (e.g. 8080 in use).

    Lets `radswarm ground` and `radswarm demo` fail at once with a clear message, before
    joining the mesh or starting a fleet. Port 0 always binds.
    """
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    with socket.socket(family, socket.SOCK_STREAM) as probe:
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as aiohttp binds
        try:
            probe.bind((host, port))
        except OSError as error:
            raise DashboardBindError(
                f"cannot serve the dashboard on {host}:{port}: {error.strerror or error}"
                " (choose another address with --http HOST:PORT; port 0 picks a free one)"
            ) from error


@dataclass(frozen=True)
class ConsoleOptions:
    """How `radswarm ground` opens the console (see docs/dashboard.md, "Access")."""

    operators: OperatorStore = field(default_factory=OperatorStore)
    ssl_context: ssl.SSLContext | None = None
    one_time_login: bool = False
    control: MissionControl | None = None
    """Mission control from the page; None: the dashboard only watches."""


@contextlib.asynccontextmanager
async def serve_dashboard(
    station: GroundStation, host: str, port: int, options: ConsoleOptions | None = None
) -> AsyncIterator[DashboardServer]:
    """The dashboard of `station` on (host, port), fed by its observer hooks, while inside."""
    options = options or ConsoleOptions()
    state = DashboardState(station.fleet, secure=station.key is not None)
    desk = None
    preflight = MeshPreflight(station.runtime, station.fleet)
    if options.control is not None:
        desk = MissionDesk(
            station, options.control, drones=lambda: _agents_up(state), preflight=preflight
        )
    console = Console(host, options.ssl_context is not None, options.operators, desk)
    server = DashboardServer(
        state, station.out_dir, host, port, console=console, ssl_context=options.ssl_context,
        one_time_login=options.one_time_login,
    )  # fmt: skip
    server.observe_message(keys.mission(station.fleet), station.mission)
    station.observers.append(server.observe_message)
    station.liveliness_observers.append(server.observe_liveliness)
    await server.start()
    try:
        if desk is None:
            yield server
        else:
            async with running(preflight.run()):  # the board and the start gate, live
                yield server
    finally:
        await server.stop()


def _agents_up(state: DashboardState) -> list[str]:
    return sorted(u for u, d in state.drones.items() if d.agent_alive)
