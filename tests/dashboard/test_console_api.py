"""The console's HTTP API on a free loopback port: logins, roles, CSRF, the failed-login limit,
HTTPS, the one-time login, and mission-control actions reaching the mission path and
`mission.mcap` with the operator's name."""

from __future__ import annotations

import asyncio
import datetime as dt
import itertools
import json
import ssl
from collections import Counter
from collections.abc import AsyncIterator
from dataclasses import dataclass
from pathlib import Path

import aiohttp
import pytest
import pytest_asyncio
from mcap.reader import make_reader

from services.ground_station.console.client import ConsoleClient, ConsoleError
from services.ground_station.console.control import MissionControl
from services.ground_station.console.operators import OperatorStore
from services.ground_station.console.routes import COOKIE
from services.ground_station.console.tls import pki_files, server_context
from services.ground_station.dashboard.server import ConsoleOptions, serve_dashboard
from services.ground_station.products import ProductOptions
from services.ground_station.service import GroundStation
from shared import keys, pki
from shared.messages import Mission
from tests.dashboard import fixtures as fx

PASSWORDS = {"alice": "alice-password", "victor": "victor-password"}
ALICE = {"name": "alice", "password": PASSWORDS["alice"]}


class _Runtime:
    def __init__(self) -> None:
        self.counters: Counter[str] = Counter()

    def count(self, name: str, n: int = 1) -> None:
        self.counters[name] += n

    async def get(self, _selector: str, _type: object, **_: object) -> list[object]:
        """No drone answers the console's preflight queries: every verdict is unknown."""
        return []


class _MissionServer:
    """Stands for `MissionServer`: what would go on `rs/{f}/mission`."""

    def __init__(self) -> None:
        self.put_missions: list[Mission] = []

    def put(self, mission: Mission | None = None) -> None:
        assert mission is not None
        self.put_missions.append(mission)


@pytest.fixture(scope="module")
def operators() -> OperatorStore:
    store = OperatorStore()
    store.add("alice", "operator", PASSWORDS["alice"])
    store.add("victor", "viewer", PASSWORDS["victor"])
    return store


@dataclass
class Console:
    url: str
    station: GroundStation
    mission_server: _MissionServer
    server: object


@pytest_asyncio.fixture
async def make_console(tmp_path: Path, operators: OperatorStore) -> AsyncIterator[object]:
    stations: list[GroundStation] = []

    async def make(host: str = "127.0.0.1", ssl_context: ssl.SSLContext | None = None,
                   one_time: bool = False) -> AsyncIterator[Console]:  # fmt: skip
        control = MissionControl(fx.mission(), staged=True)
        station = GroundStation(_Runtime(), control.current, tmp_path / f"out{len(stations)}",
                                ProductOptions())  # type: ignore[arg-type]  # fmt: skip
        stations.append(station)
        mission_server = _MissionServer()
        station.mission_server = mission_server  # type: ignore[assignment]
        options = ConsoleOptions(operators, ssl_context, one_time, control)
        async with serve_dashboard(station, host, 0, options) as server:
            server.observe_liveliness(keys.uas_alive(fx.FLEET, "uas0"), True)
            server.observe_liveliness(keys.uas_alive(fx.FLEET, "uas1"), True)
            url = server.url.replace("0.0.0.0", "127.0.0.1")
            yield Console(url, station, mission_server, server)

    yield make
    for station in stations:
        if not station.log._stream.closed:
            station.log.close()


def _client(**kwargs: object) -> aiohttp.ClientSession:
    """A client that keeps cookies of IP-address hosts, as browsers do."""
    return aiohttp.ClientSession(cookie_jar=aiohttp.CookieJar(unsafe=True), **kwargs)  # type: ignore[arg-type]


async def _login(http: aiohttp.ClientSession, url: str, name: str) -> dict:
    async with http.post(url + "api/login", json={"name": name, "password": PASSWORDS[name]}) as r:
        assert r.status == 200, await r.text()
        return await r.json()


def _events(path: Path) -> list[dict]:
    with path.open("rb") as handle:
        return [
            json.loads(m.data)
            for _, c, m in make_reader(handle).iter_messages()
            if c.topic == "/events"
        ]


async def test_operator_flies_the_mission_through_the_mission_path(make_console) -> None:
    async for console in make_console():
        async with _client() as http:
            answer = await _login(http, console.url, "alice")
            csrf = {"X-CSRF-Token": answer["csrf_token"]}
            async with http.get(console.url + "api/session") as r:
                assert (await r.json())["operator"] == "alice"
            async with http.post(console.url + "api/mission/start", json={}, headers=csrf) as r:
                refused = await r.json()
                assert r.status == 428 and "unknown" in refused["error"]
                assert [b["uas_id"] for b in refused["blockers"]] == ["uas0", "uas1"]
            assert console.mission_server.put_missions == []  # a refusal puts nothing
            steps = [
                ("api/mission", {"altitude_m": 12.0}, "hold"),
                ("api/mission/start", {"override_reason": "no preflight yet"}, "contour"),
                ("api/mission/pause", {}, "hold"),
                ("api/mission/resume", {}, "contour"),
                ("api/uas/uas1/return", {}, "contour"),
                ("api/mission/abort", {"action": "rtl"}, "abort"),
            ]
            for path, body, mode in steps:
                async with http.post(console.url + path, json=body, headers=csrf) as r:
                    assert r.status == 200, (path, await r.text())
                    assert (await r.json())["event"]["mode"] == mode
            async with http.post(console.url + "api/uas/uas0/land", json={}, headers=csrf) as r:
                assert r.status == 409  # aborted: no recall any more
            async with http.post(console.url + "api/uas/uas9/land", json={}, headers=csrf) as r:
                assert r.status == 404  # no such drone up
            async with http.get(console.url + "api/state") as r:
                snapshot = await r.json()
        put = console.mission_server.put_missions
        assert [m.mode for m in put] == [mode for _, _, mode in steps]
        assert all(m.issued_by == "alice" for m in put)
        assert all(a.t_ns < b.t_ns for a, b in itertools.pairwise(put))
        assert put[-1].on_abort == "rtl" and put[-1].recall_of("uas1") == "rtl"
        assert put[0].altitude_m == 12.0
        assert snapshot["mission"]["mode"] == "abort"  # the dashboard follows the revisions
        assert snapshot["console"]["control"]["state"] == "aborted"
        assert snapshot["console"]["preflight"][0]["verdict"] == "unknown"
        assert "csrf" not in json.dumps(snapshot)  # the shared snapshot carries no secret
        console.station.log.close()
        events = [e for e in _events(console.station.log.path) if e["kind"] == "mission_control"]
        assert [e["action"] for e in events] == ["edit", "start", "pause", "resume", "return",
                                                 "abort"]  # fmt: skip
        assert {e["operator"] for e in events} == {"alice"}
        assert events[1]["override_reason"] == "no preflight yet"
        assert events[4]["uas_id"] == "uas1"


async def test_viewer_csrf_and_anonymous_commands_are_refused(make_console) -> None:
    async for console in make_console():
        async with _client() as anonymous:
            async with anonymous.get(console.url + "api/state") as r:
                assert r.status == 200  # loopback: watching needs no login
            async with anonymous.post(console.url + "api/mission/start", json={}) as r:
                assert r.status == 401
        async with _client() as http:
            viewer = await _login(http, console.url, "victor")
            csrf = {"X-CSRF-Token": viewer["csrf_token"]}
            async with http.post(console.url + "api/mission/start", json={}, headers=csrf) as r:
                assert r.status == 403 and "viewers cannot command" in (await r.json())["error"]
        async with _client() as http:
            answer = await _login(http, console.url, "alice")
            for headers in ({}, {"X-CSRF-Token": "forged"}):
                async with http.post(
                    console.url + "api/mission/start", json={"override_reason": "x"},
                    headers=headers,
                ) as r:  # fmt: skip
                    assert r.status == 403 and "CSRF" in (await r.json())["error"]
            cross = {"X-CSRF-Token": answer["csrf_token"], "Origin": "http://evil.example"}
            async with http.post(console.url + "api/mission/start", json={}, headers=cross) as r:
                assert r.status == 403
            async with http.post(console.url + "api/logout", json={},
                                 headers={"X-CSRF-Token": answer["csrf_token"]}) as r:  # fmt: skip
                assert r.status == 200
            async with http.post(console.url + "api/mission/pause", json={},
                                 headers={"X-CSRF-Token": answer["csrf_token"]}) as r:  # fmt: skip
                assert r.status == 401  # the session is gone
        assert console.mission_server.put_missions == []
        counters = console.server.console.counters  # type: ignore[attr-defined]
        assert counters["refused_role"] == 1 and counters["refused_csrf"] == 2
        assert counters["refused_origin"] == 1 and counters["refused_unauthenticated"] == 2


async def test_wrong_passwords_are_rate_limited_and_logged(
    make_console, caplog: pytest.LogCaptureFixture
) -> None:
    async for console in make_console():
        async with _client() as http:
            for _ in range(5):
                async with http.post(console.url + "api/login",
                                     json={**ALICE, "password": "guess-guess"}) as r:  # fmt: skip
                    assert r.status == 401
            async with http.post(console.url + "api/login",
                                 json=ALICE) as r:  # fmt: skip
                assert r.status == 429 and int(r.headers["Retry-After"]) >= 1
            async with http.post(console.url + "api/login", json=["not", "an", "object"]) as r:
                assert r.status == 400
        failures = [r for r in caplog.records if r.getMessage() == "login failed"]
        assert len(failures) == 5
        assert failures[0].fields == {"name": "alice", "remote": "127.0.0.1"}  # type: ignore[attr-defined]
        assert console.server.console.counters["login_limited"] == 1  # type: ignore[attr-defined]


async def test_non_loopback_bind_needs_login_and_refuses_it_without_https(make_console) -> None:
    async for console in make_console(host="0.0.0.0"):
        async with _client() as http:
            async with http.get(console.url) as r:
                assert r.status == 200  # the page (with its login form) loads
            for path in ("api/state", "ws", "products/"):
                async with http.get(console.url + path) as r:
                    assert r.status == 401, path
            async with http.get(console.url + "api/session") as r:
                info = await r.json()
                assert info["login_required"] and not info["login_allowed"]
            async with http.post(console.url + "api/login",
                                 json=ALICE) as r:  # fmt: skip
                assert r.status == 403 and "without HTTPS" in (await r.json())["error"]


async def test_https_with_a_fleet_pki_certificate(make_console, tmp_path: Path) -> None:
    now = dt.datetime.now(dt.UTC)
    pki.init_ca(tmp_path / "pki", "t", now=now)
    pki.issue(tmp_path / "pki", "ground", "gs", now=now, extra_sans=("127.0.0.1",))
    context = server_context(*pki_files(tmp_path / "pki", "ground-gs"))
    trust = ssl.create_default_context(cafile=tmp_path / "pki" / "ca.pem")
    async for console in make_console(host="0.0.0.0", ssl_context=context):
        assert console.url.startswith("https://")
        connector = aiohttp.TCPConnector(ssl=trust)
        async with _client(connector=connector) as http:
            async with http.post(console.url + "api/login",
                                 json=ALICE) as r:  # fmt: skip
                assert r.status == 200
                cookie = r.cookies[COOKIE]
                assert cookie["secure"] and cookie["httponly"] and cookie["samesite"] == "Strict"
            async with http.get(console.url + "api/state") as r:
                assert r.status == 200
        async with _client() as untrusting:
            with pytest.raises(aiohttp.ClientConnectorCertificateError):
                await untrusting.get(console.url + "api/session")
        # the client `radswarm mission` uses, trusting the fleet CA (--ca)
        client = ConsoleClient(console.url, ca=tmp_path / "pki" / "ca.pem")
        await asyncio.to_thread(client.login, "alice", PASSWORDS["alice"])
        answer = await asyncio.to_thread(
            client.post, "api/mission/start", {"override_reason": "test"}
        )
        assert answer["event"]["operator"] == "alice"
        with pytest.raises(ConsoleError, match="409: cannot start"):
            await asyncio.to_thread(client.post, "api/mission/start", {})
        with pytest.raises(ConsoleError, match="cannot reach the console"):
            await asyncio.to_thread(ConsoleClient(console.url).post, "api/login", ALICE)


async def test_one_time_login_url_works_once(
    make_console, caplog: pytest.LogCaptureFixture
) -> None:
    caplog.set_level("INFO")
    async for console in make_console(one_time=True):
        record = next(r for r in caplog.records if r.getMessage() == "dashboard up")
        login_url = record.fields["login_url"]  # type: ignore[attr-defined]
        assert login_url.startswith(console.url + "login?token=")
        async with _client() as http:
            async with http.get(login_url, allow_redirects=False) as r:
                assert r.status == 303 and r.headers["Location"] == "/"
            async with http.get(console.url + "api/session") as r:
                info = await r.json()
                assert info["operator"] == "demo" and info["role"] == "operator"
        async with _client() as http, http.get(login_url) as r:
            assert r.status == 401  # spent


async def test_operator_starts_refine_legs_with_and_without_a_target(make_console) -> None:
    from shared.swarm.refine import RefineTarget

    async for console in make_console():
        desk = console.server.console.desk
        async with _client() as http:
            csrf = {"X-CSRF-Token": (await _login(http, console.url, "alice"))["csrf_token"]}

            async def post(path: str, body: dict, url=console.url, csrf=csrf) -> tuple[int, dict]:
                async with http.post(url + path, json=body, headers=csrf) as r:
                    return r.status, await r.json()

            assert (await post("api/mission/refine", {}))[0] == 409  # staged: not running
            await post("api/mission/start", {"override_reason": "no preflight yet"})
            status, body = await post("api/mission/refine", {})
            assert status == 409 and "no source estimate" in body["error"]
            desk.choose_refine = lambda: RefineTarget(26.0, 38.0, 3.5, "Cs137")
            status, body = await post("api/mission/refine", {})
            assert status == 200 and body["event"]["target_from"] == "estimate"
            assert body["control"]["refine"] == {
                "east_m": 26.0, "north_m": 38.0, "radius_m": 3.5, "channel": "Cs137",
            }  # fmt: skip
            given = {"east_m": 10.0, "north_m": 5.0, "radius_m": 4.0, "reason": "look here"}
            status, body = await post("api/mission/refine", given)
            assert status == 200 and body["event"]["target_from"] == "request"
            assert body["event"]["reason"] == "look here"
            for bad in ({"east_m": 1.0}, {**given, "radius_m": "4"}, {**given, "east_m": 98.0}):
                status, body = await post("api/mission/refine", bad)
                assert status == 400, body
            assert (await post("api/mission/refine_end", {}))[0] == 200
            assert (await post("api/mission/refine_end", {}))[0] == 409
        put = console.mission_server.put_missions
        assert [m.mode for m in put] == ["contour", "refine", "refine", "contour"]
        assert (put[1].refine_east_m, put[1].refine_radius_m, put[1].refine_channel) == (
            26.0, 3.5, "Cs137",
        )  # fmt: skip
        assert (put[2].refine_east_m, put[2].refine_north_m, put[2].refine_radius_m) == (10, 5, 4)
        console.station.log.close()
        events = [e for e in _events(console.station.log.path) if e["kind"] == "mission_control"]
        assert [e["action"] for e in events] == ["start", "refine", "refine", "refine_end"]
        assert events[2]["refine"]["east_m"] == 10.0
