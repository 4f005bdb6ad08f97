"""The console's HTTP side: logins, the access policy, and the mission-control API.

Policy (`Console.middleware`, in front of every dashboard route):

- bound to loopback: anyone on this computer may view; bound to any other address: every route
  but the page, its static files and the login routes needs a session (401 otherwise);
- a login is refused (403) on a non-loopback address served without HTTPS: the password and
  the session cookie would cross the network in clear;
- every POST needs a session, its CSRF token in the `X-CSRF-Token` header, and an `Origin`
  (when the browser sends one) that is this server's; commands need the `operator` role — a
  `viewer` gets 403;
- failed logins are counted per client address and per name; past the limit, 429 with
  `Retry-After`. Every failure and refusal is logged with the address and counted.
"""

from __future__ import annotations

import asyncio
import ipaddress
import logging
import time
from collections import Counter
from collections.abc import Awaitable, Callable
from dataclasses import dataclass, field
from typing import Any
from urllib.parse import urlsplit

from aiohttp import web

from services.ground_station.console.control import ControlError
from services.ground_station.console.desk import MissionDesk
from services.ground_station.console.operators import MAX_PASSWORD_CHARS, OperatorStore
from services.ground_station.console.sessions import (
    ABSOLUTE_S,
    LoginLimiter,
    Session,
    SessionStore,
    csrf_ok,
)

log = logging.getLogger(__name__)

COOKIE = "radswarm_session"
CSRF_HEADER = "X-CSRF-Token"
OPEN_PATHS = ("/", "/api/session", "/api/login", "/login")
ACTIONS = ("start", "pause", "resume", "abort", "refine", "refine_end")
KDF_CONCURRENCY = 2
"""scrypt takes 32 MiB and is slow by design: at most this many checks at once, off the loop."""
Handler = Callable[[web.Request], Awaitable[web.StreamResponse]]
SESSION_KEY = web.RequestKey("session", object)


def is_loopback(host: str) -> bool:
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


@dataclass
class Console:
    """Access to the dashboard and, with a `desk`, mission control from it."""

    host: str
    https: bool
    operators: OperatorStore = field(default_factory=OperatorStore)
    desk: MissionDesk | None = None
    sessions: SessionStore = field(default_factory=SessionStore)
    limiter: LoginLimiter = field(default_factory=LoginLimiter)
    clock_ns: Callable[[], int] = time.time_ns
    counters: Counter[str] = field(default_factory=Counter)

    def __post_init__(self) -> None:
        self.login_required = not is_loopback(self.host)
        self._kdf = asyncio.Semaphore(KDF_CONCURRENCY)

    @property
    def login_allowed(self) -> bool:
        return self.https or not self.login_required

    def one_time_login(self, operator: str = "demo") -> str:
        """A token for `GET /login?token=…` that opens one operator session."""
        return self.sessions.issue_one_time(operator, "operator", self.clock_ns())

    def routes(self, app: web.Application) -> None:
        app.middlewares.append(self.middleware)
        app.router.add_get("/api/session", self._session_info)
        app.router.add_post("/api/login", self._login)
        app.router.add_get("/login", self._login_with_token)
        app.router.add_post("/api/logout", self._logout)
        app.router.add_get("/api/mission", self._mission)
        app.router.add_post("/api/mission", self._edit)
        for action in ACTIONS:
            app.router.add_post(f"/api/mission/{action}", self._command(action))
        app.router.add_post("/api/uas/{uas}/return", self._recall("return"))
        app.router.add_post("/api/uas/{uas}/land", self._recall("land"))

    def snapshot(self) -> dict[str, Any]:
        """For the dashboard's state: the control state and the console's counters."""
        out: dict[str, Any] = {
            "login_required": self.login_required,
            "https": self.https,
            "counters": dict(sorted(self.counters.items())),
        }
        if self.desk is not None:
            out["control"] = self.desk.control.snapshot()
            out["preflight"] = [v.as_dict() for _, v in sorted(self.desk.verdicts().items())]
            out["events"] = list(self.desk.events)[-10:]
        return out

    # --- policy -------------------------------------------------------------------------

    @web.middleware
    async def middleware(self, request: web.Request, handler: Handler) -> web.StreamResponse:
        session = self.sessions.get(request.cookies.get(COOKIE), self.clock_ns())
        request[SESSION_KEY] = session
        path = request.path
        if request.method == "POST" and path != "/api/login":
            refusal = self._post_refusal(request, session)
            if refusal is not None:
                return refusal
        elif request.method == "POST" and not self._same_origin(request):
            return self._refuse(request, 403, "cross-origin request refused", "refused_origin")
        elif (
            self.login_required
            and session is None
            and path not in OPEN_PATHS
            and not path.startswith("/static/")
        ):
            return self._refuse(request, 401, "log in first", "refused_unauthenticated")
        return await handler(request)

    def _post_refusal(self, request: web.Request, session: Session | None) -> web.Response | None:
        if session is None:
            return self._refuse(request, 401, "log in first", "refused_unauthenticated")
        if not self._same_origin(request):
            return self._refuse(request, 403, "cross-origin request refused", "refused_origin")
        if not csrf_ok(session, request.headers.get(CSRF_HEADER)):
            return self._refuse(
                request, 403, f"CSRF token missing or wrong ({CSRF_HEADER})", "refused_csrf"
            )
        if request.path != "/api/logout" and not session.can_command():
            return self._refuse(
                request, 403, f"{session.operator} is a {session.role}: viewers cannot command",
                "refused_role",
            )  # fmt: skip
        return None

    def _same_origin(self, request: web.Request) -> bool:
        origin = request.headers.get("Origin")
        if origin is None:  # not a browser's cross-site request (curl, the CLI)
            return True
        return urlsplit(origin).netloc == request.host

    def _refuse(self, request: web.Request, status: int, text: str, counter: str) -> web.Response:
        self.counters[counter] += 1
        fields = {"path": request.path, "remote": request.remote, "status": status, "why": text}
        log.warning("console request refused", extra={"fields": fields})
        return web.json_response({"error": text}, status=status)

    # --- logins -------------------------------------------------------------------------

    async def _session_info(self, request: web.Request) -> web.Response:
        session: Session | None = request[SESSION_KEY]  # type: ignore[assignment]
        body: dict[str, Any] = {
            "operator": None,
            "role": None,
            "login_required": self.login_required,
            "login_allowed": self.login_allowed,
            "https": self.https,
            "mission_control": self.desk is not None,
        }
        if session is not None:
            body.update(operator=session.operator, role=session.role, csrf_token=session.csrf_token)
        return web.json_response(body, headers={"Cache-Control": "no-store"})

    async def _login(self, request: web.Request) -> web.Response:
        if not self.login_allowed:
            return self._refuse(
                request, 403,
                f"login refused: this console is served on {self.host} without HTTPS "
                "(the password would cross the network in clear); serve it with "
                "--tls-cert/--tls-key or the fleet PKI",
                "refused_plain_http",
            )  # fmt: skip
        body = await _json_body(request)
        if isinstance(body, web.Response):
            return body
        name, password = body.get("name"), body.get("password")
        if not isinstance(name, str) or not isinstance(password, str) or not name:
            return web.json_response({"error": "name and password (strings)"}, status=400)
        if len(password) > MAX_PASSWORD_CHARS or len(name) > 64:
            return web.json_response({"error": "name or password too long"}, status=400)
        keys = (f"addr:{request.remote}", f"name:{name}")
        wait_s = self.limiter.retry_after_s(keys, self.clock_ns())
        if wait_s > 0:
            response = self._refuse(
                request, 429, f"too many failed logins: retry in {wait_s:.0f} s", "login_limited"
            )
            response.headers["Retry-After"] = str(max(1, round(wait_s)))
            return response
        async with self._kdf:
            operator = await asyncio.to_thread(self.operators.authenticate, name, password)
        if operator is None:
            self.limiter.failed(keys, self.clock_ns())
            self.counters["login_failures"] += 1
            log.warning("login failed", extra={"fields": {"name": name, "remote": request.remote}})
            return web.json_response({"error": "wrong name or password"}, status=401)
        self.limiter.succeeded(keys)
        session = self.sessions.create(operator.name, operator.role, self.clock_ns())
        self.counters["logins"] += 1
        log.info(
            "login",
            extra={"fields": {"operator": operator.name, "role": operator.role,
                              "remote": request.remote}},
        )  # fmt: skip
        response = web.json_response(
            {"operator": session.operator, "role": session.role, "csrf_token": session.csrf_token}
        )
        self._set_cookie(response, session)
        return response

    async def _login_with_token(self, request: web.Request) -> web.StreamResponse:
        token = request.query.get("token", "")
        keys = (f"addr:{request.remote}",)
        if self.limiter.retry_after_s(keys, self.clock_ns()) > 0:
            return self._refuse(request, 429, "too many failed logins", "login_limited")
        session = self.sessions.redeem(token, self.clock_ns()) if self.login_allowed else None
        if session is None:
            self.limiter.failed(keys, self.clock_ns())
            self.counters["login_failures"] += 1
            log.warning("one-time login refused", extra={"fields": {"remote": request.remote}})
            return web.json_response(
                {"error": "this login link is spent, expired or wrong"}, status=401
            )
        self.counters["logins"] += 1
        log.info("login", extra={"fields": {"operator": session.operator, "one_time": True}})
        response = web.Response(status=303, headers={"Location": "/"})
        self._set_cookie(response, session)
        return response

    async def _logout(self, request: web.Request) -> web.Response:
        self.sessions.end(request.cookies.get(COOKIE))
        response = web.json_response({"operator": None})
        response.del_cookie(COOKIE, path="/")
        return response

    def _set_cookie(self, response: web.StreamResponse, session: Session) -> None:
        response.set_cookie(
            COOKIE, session.session_id, max_age=ABSOLUTE_S, path="/", httponly=True,
            samesite="Strict", secure=self.https,
        )  # fmt: skip

    # --- mission control ----------------------------------------------------------------

    async def _mission(self, _request: web.Request) -> web.Response:
        if self.desk is None:
            return web.json_response({"error": "no mission control here"}, status=404)
        return web.json_response(self.snapshot(), headers={"Cache-Control": "no-store"})

    async def _edit(self, request: web.Request) -> web.Response:
        return await self._act(request, "edit")

    def _command(self, action: str) -> Handler:
        async def handler(request: web.Request) -> web.Response:
            return await self._act(request, action)

        return handler

    def _recall(self, action: str) -> Handler:
        async def handler(request: web.Request) -> web.Response:
            return await self._act(request, action, uas_id=request.match_info["uas"])

        return handler

    async def _act(self, request: web.Request, action: str, **extra: Any) -> web.Response:
        if self.desk is None:
            return web.json_response({"error": "no mission control here"}, status=404)
        session: Session = request[SESSION_KEY]  # type: ignore[assignment]
        body = await _json_body(request, empty_ok=True)
        if isinstance(body, web.Response):
            return body
        try:
            event = self.desk.act(action, session.operator, {**body, **extra})
        except ControlError as error:
            self.counters["refused_actions"] += 1
            if "field" in error.detail:  # which input operators get wrong (a fixed set of names)
                self.counters[f"refused_field_{error.detail['field']}"] += 1
            return web.json_response({"error": str(error), **error.detail}, status=error.status)
        self.counters["actions"] += 1
        return web.json_response({"event": event, "control": self.desk.control.snapshot()})


async def _json_body(request: web.Request, empty_ok: bool = False) -> dict[str, Any] | web.Response:
    """The request's JSON object, or a 400 naming what is wrong with it."""
    if empty_ok and not request.can_read_body:
        return {}
    try:
        body = await request.json()
    except ValueError as error:
        return web.json_response({"error": f"the body is not JSON: {error}"}, status=400)
    if not isinstance(body, dict):
        return web.json_response({"error": "the body must be a JSON object"}, status=400)
    return body
