"""The dashboard server on a free loopback port: page, API, WebSocket, products, bind errors."""

from __future__ import annotations

import json
import socket
from collections.abc import AsyncIterator
from pathlib import Path

import aiohttp
import pytest
import pytest_asyncio

from services.ground_station.dashboard.address import http_address, parse_http_address, url_of
from services.ground_station.dashboard.server import (
    DashboardBindError,
    DashboardServer,
    _Client,
    check_bindable,
)
from services.ground_station.dashboard.state import DashboardState
from shared import keys
from tests.dashboard import fixtures as fx
from tests.dashboard.fixtures import FLEET, T0_NS

CZT = "czt-GR1A-0001"


@pytest_asyncio.fixture
async def server(tmp_path: Path) -> AsyncIterator[DashboardServer]:
    out = tmp_path / "out"
    (out / "spectra").mkdir(parents=True)
    (out / "logs").mkdir()
    (out / "track.csv").write_text("t_s\n0\n")
    (out / "spectra" / "uas0_czt.n42").write_text("<n42/>")
    (out / "logs" / "ground-station.log").write_text("private\n")
    (out / "notes.txt").write_text("not a product\n")
    (tmp_path / "secret.txt").write_text("outside\n")
    (out / "spectra" / "evil.n42").symlink_to(tmp_path / "secret.txt")
    state = DashboardState(FLEET)
    dashboard = DashboardServer(state, out, "127.0.0.1", 0, clock_ns=lambda: T0_NS)
    dashboard.observe_message(keys.mission(FLEET), fx.mission())
    dashboard.observe_liveliness(keys.sensor_token(FLEET, "uas0", CZT), True)
    dashboard.observe_message(*fx.fix("uas0", 3.0, 4.0))
    await dashboard.start()
    try:
        yield dashboard
    finally:
        await dashboard.stop()


async def test_page_script_and_api_state(server: DashboardServer) -> None:
    async with aiohttp.ClientSession() as http:
        async with http.get(server.url) as page:
            assert page.status == 200 and "/static/app.js" in await page.text()
        async with http.get(server.url + "static/app.js") as script:
            assert script.status == 200 and "WebSocket" in await script.text()
        async with http.get(server.url + "static/") as listing:
            assert listing.status in (403, 404)  # no directory listing
        async with http.get(server.url + "api/state") as api:
            assert api.status == 200 and api.content_type == "application/json"
            state = await api.json()
    assert state["uas"][0]["id"] == "uas0"
    assert state["uas"][0]["position"]["east_m"] == 3.0
    assert state["uas"][0]["sensors"][0] == {**state["uas"][0]["sensors"][0], "plugged": True}


async def test_websocket_pushes_changes(server: DashboardServer) -> None:
    async with aiohttp.ClientSession() as http, http.ws_connect(server.url + "ws") as ws:
        first = json.loads((await ws.receive(timeout=5)).data)
        assert first["uas"][0]["position"]["north_m"] == 4.0
        server.observe_message(*fx.fix("uas0", 7.0, 8.0, seq=1))
        second = json.loads((await ws.receive(timeout=5)).data)
        assert second["revision"] > first["revision"]
        assert second["uas"][0]["position"]["east_m"] == 7.0
        assert second["server"]["clients"] == 1


async def test_products_lists_and_serves_only_station_files(server: DashboardServer) -> None:
    async with aiohttp.ClientSession() as http:
        async with http.get(server.url + "products/") as listing:
            names = [p["name"] for p in await listing.json()]
        assert names == ["spectra/uas0_czt.n42", "track.csv"]
        async with http.get(server.url + "products/track.csv") as track:
            assert track.status == 200 and await track.text() == "t_s\n0\n"
        for path in [
            "products/logs/ground-station.log",  # in --out, but not a product
            "products/notes.txt",
            "products/spectra/evil.n42",  # a product name that points outside
            "products/../secret.txt",
            "products/%2e%2e/secret.txt",
            "products/..%2fsecret.txt",
            "products/spectra/..%2f..%2fsecret.txt",
            "products//etc/passwd",
            "products/absent.csv",
        ]:
            async with http.get(server.url + path) as response:
                assert response.status == 404, path
                assert "outside" not in await response.text()
    assert server.product_path("../secret.txt") is None
    assert server.product_path("spectra/evil.n42") is None


async def test_a_taken_port_fails_clearly_naming_the_flag(tmp_path: Path) -> None:
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        with pytest.raises(DashboardBindError, match="--http"):
            check_bindable("127.0.0.1", port)
        dashboard = DashboardServer(DashboardState(FLEET), tmp_path, "127.0.0.1", port)
        with pytest.raises(DashboardBindError, match=f"127.0.0.1:{port}"):
            await dashboard.start()
    check_bindable("127.0.0.1", 0)


def test_a_slow_client_keeps_only_the_newest_snapshot() -> None:
    client = _Client(ws=None)  # type: ignore[arg-type]  # offer() does not touch the socket
    for k in range(5):
        client.offer(f"snapshot {k}")
    assert client.pending == "snapshot 4" and client.dropped == 4 and client.wake.is_set()


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("127.0.0.1:8080", ("127.0.0.1", 8080)),
        ("0.0.0.0:0", ("0.0.0.0", 0)),
        ("[::1]:9000", ("::1", 9000)),
    ],
)
def test_http_address(text: str, expected: tuple[str, int]) -> None:
    assert parse_http_address(text) == expected
    assert url_of(*expected).startswith("http://")


@pytest.mark.parametrize(
    "text", ["8080", "localhost:8080", "127.0.0.1:", "127.0.0.1:70000", ":8080", "127.0.0.1:-1"]
)
def test_bad_http_address(text: str) -> None:
    with pytest.raises(ValueError):
        parse_http_address(text)
    assert http_address("off") is None


async def test_a_stalled_client_does_not_hold_up_the_others(
    server: DashboardServer, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A client whose socket never drains: the others keep their updates, it is closed."""
    import asyncio

    from services.ground_station.dashboard import server as server_module

    monkeypatch.setattr(server_module, "SEND_TIMEOUT_S", 0.5)
    never = asyncio.Event()

    async def stalled_send(_text: str) -> None:
        await never.wait()

    async with aiohttp.ClientSession() as http, http.ws_connect(server.url + "ws") as slow_ws:
        await slow_ws.receive(timeout=5)  # the first snapshot went out before the stall
        (stalled,) = server.clients
        monkeypatch.setattr(stalled.ws, "send_str", stalled_send)
        async with http.ws_connect(server.url + "ws") as ws:
            received = 0
            for seq in range(1, 9):
                server.observe_message(*fx.fix("uas0", float(seq), 0.0, seq=seq))
                json.loads((await ws.receive(timeout=5)).data)
                received += 1
            assert received == 8
            assert stalled not in server.clients  # closed after SEND_TIMEOUT_S
            assert stalled.ws.closed
