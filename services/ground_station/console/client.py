"""A small client of the console's HTTP API (for `radswarm mission` and scripts).

Standard library only: a cookie jar for the session, the CSRF token from the login answer in
the `X-CSRF-Token` header of every POST, and for HTTPS a CA to trust (the fleet's `ca.pem`).
"""

from __future__ import annotations

import http.cookiejar
import json
import ssl
import urllib.error
import urllib.request
from pathlib import Path
from typing import Any

TIMEOUT_S = 30.0


class ConsoleError(RuntimeError):
    """The console refused (`status` is its HTTP status) or could not be reached (0)."""

    def __init__(self, message: str, status: int = 0) -> None:
        super().__init__(message)
        self.status = status


class ConsoleClient:
    def __init__(self, url: str, ca: Path | None = None) -> None:
        self.url = url if url.endswith("/") else url + "/"
        handlers: list[urllib.request.BaseHandler] = [
            urllib.request.HTTPCookieProcessor(http.cookiejar.CookieJar())
        ]
        if ca is not None:
            handlers.append(
                urllib.request.HTTPSHandler(context=ssl.create_default_context(cafile=ca))
            )
        self._opener = urllib.request.build_opener(*handlers)
        self.csrf_token = ""

    def login(self, name: str, password: str) -> dict[str, Any]:
        answer = self.post("api/login", {"name": name, "password": password})
        self.csrf_token = str(answer.get("csrf_token", ""))
        return answer

    def post(self, path: str, body: dict[str, Any]) -> dict[str, Any]:
        """POST `body` as JSON to `path`; the answer, or `ConsoleError` naming the refusal."""
        data = json.dumps(body).encode()
        request = urllib.request.Request(self.url + path, data=data, method="POST")
        request.add_header("Content-Type", "application/json")
        if self.csrf_token:
            request.add_header("X-CSRF-Token", self.csrf_token)
        try:
            with self._opener.open(request, timeout=TIMEOUT_S) as response:
                return json.loads(response.read() or b"{}")
        except urllib.error.HTTPError as error:
            try:
                why = json.loads(error.read()).get("error", error.reason)
            except ValueError:
                why = error.reason
            raise ConsoleError(f"{self.url}{path}: {error.code}: {why}", error.code) from None
        except (urllib.error.URLError, OSError) as error:
            reason = getattr(error, "reason", error)
            raise ConsoleError(f"cannot reach the console at {self.url}: {reason}") from None
