"""Logins: sessions that expire, their CSRF tokens, one-time login tokens, failed-login limits.

Pure: every call takes `now_ns`, nothing here reads a clock or does I/O. A session id is 32
random bytes (the browser holds it in an HttpOnly, SameSite=Strict cookie); each session has its
own CSRF token, which the page sends back in a header on every state-changing request — a
cross-site form or script can neither read it nor set the header. Sessions end after
`IDLE_S` without a request or `ABSOLUTE_S` after the login, whichever comes first.
"""

from __future__ import annotations

import hmac
import secrets
from collections import deque
from dataclasses import dataclass, field

from services.ground_station.console.operators import Role

IDLE_S = 30 * 60
ABSOLUTE_S = 12 * 3600
MAX_SESSIONS = 256
ONE_TIME_TOKEN_S = 24 * 3600
"""A demo's printed login URL works once, and not after a day unused."""
FAILURES_ALLOWED = 5
FAILURE_WINDOW_S = 300
LOCKOUT_S = 60
MAX_TRACKED = 4096
S = 1_000_000_000


@dataclass
class Session:
    session_id: str
    operator: str
    role: Role
    csrf_token: str
    created_ns: int
    last_ns: int

    def can_command(self) -> bool:
        return self.role == "operator"


@dataclass
class SessionStore:
    """Live sessions by id, bounded (the oldest goes when full), and one-time tokens."""

    idle_s: float = IDLE_S
    absolute_s: float = ABSOLUTE_S
    sessions: dict[str, Session] = field(default_factory=dict)
    one_time: dict[str, tuple[str, Role, int]] = field(default_factory=dict)
    """token → (operator name, role, expiry ns)."""

    def create(self, operator: str, role: Role, now_ns: int) -> Session:
        self.expire(now_ns)
        while len(self.sessions) >= MAX_SESSIONS:
            oldest = min(self.sessions.values(), key=lambda s: s.last_ns)
            del self.sessions[oldest.session_id]
        session = Session(
            secrets.token_urlsafe(32), operator, role, secrets.token_urlsafe(32), now_ns, now_ns
        )
        self.sessions[session.session_id] = session
        return session

    def get(self, session_id: str | None, now_ns: int) -> Session | None:
        """The live session for a cookie value (its idle timer restarts), else None."""
        if not session_id:
            return None
        session = self.sessions.get(session_id)
        if session is None:
            return None
        if self._expired(session, now_ns):
            del self.sessions[session_id]
            return None
        session.last_ns = now_ns
        return session

    def end(self, session_id: str | None) -> None:
        if session_id:
            self.sessions.pop(session_id, None)

    def expire(self, now_ns: int) -> None:
        for sid in [sid for sid, s in self.sessions.items() if self._expired(s, now_ns)]:
            del self.sessions[sid]
        for token in [t for t, (_, _, until) in self.one_time.items() if now_ns >= until]:
            del self.one_time[token]

    def _expired(self, session: Session, now_ns: int) -> bool:
        return (
            now_ns - session.last_ns >= self.idle_s * S
            or now_ns - session.created_ns >= self.absolute_s * S
        )

    def issue_one_time(self, operator: str, role: Role, now_ns: int) -> str:
        """A token that logs in once (`radswarm demo` prints it in the URL, as Jupyter does)."""
        token = secrets.token_urlsafe(32)
        self.one_time[token] = (operator, role, now_ns + ONE_TIME_TOKEN_S * S)
        return token

    def redeem(self, token: str, now_ns: int) -> Session | None:
        """A new session for a valid one-time token, which is spent; None otherwise."""
        self.expire(now_ns)
        for known in list(self.one_time):
            if hmac.compare_digest(known.encode(), token.encode()):
                operator, role, _ = self.one_time.pop(known)
                return self.create(operator, role, now_ns)
        return None


def csrf_ok(session: Session, sent: str | None) -> bool:
    """The request carries the session's CSRF token (constant-time comparison)."""
    return bool(sent) and hmac.compare_digest(session.csrf_token.encode(), str(sent).encode())


@dataclass
class LoginLimiter:
    """Failed logins per client address and per operator name: after `FAILURES_ALLOWED` within
    `FAILURE_WINDOW_S`, further attempts are refused for `LOCKOUT_S` (whether or not the password
    would be right), so a password cannot be guessed at the speed of the KDF."""

    allowed: int = FAILURES_ALLOWED
    window_s: float = FAILURE_WINDOW_S
    lockout_s: float = LOCKOUT_S
    failures: dict[str, deque[int]] = field(default_factory=dict)
    locked_until: dict[str, int] = field(default_factory=dict)

    def retry_after_s(self, keys: tuple[str, ...], now_ns: int) -> float:
        """Seconds until an attempt for these keys is allowed (0: allowed now)."""
        wait_ns = max((self.locked_until.get(k, 0) - now_ns for k in keys), default=0)
        return max(0.0, wait_ns / S)

    def failed(self, keys: tuple[str, ...], now_ns: int) -> None:
        if len(self.failures) >= MAX_TRACKED:  # bounded: drop what no longer counts
            self._forget_old(now_ns)
        for key in keys:
            recent = self.failures.setdefault(key, deque())
            recent.append(now_ns)
            while recent and now_ns - recent[0] > self.window_s * S:
                recent.popleft()
            if len(recent) >= self.allowed:
                self.locked_until[key] = now_ns + round(self.lockout_s * S)
                recent.clear()

    def succeeded(self, keys: tuple[str, ...]) -> None:
        for key in keys:
            self.failures.pop(key, None)

    def _forget_old(self, now_ns: int) -> None:
        window_ns = self.window_s * S
        for key in [k for k, d in self.failures.items() if not d or now_ns - d[-1] > window_ns]:
            del self.failures[key]
        for key in [k for k, until in self.locked_until.items() if until <= now_ns]:
            del self.locked_until[key]
        while len(self.failures) >= MAX_TRACKED:
            self.failures.pop(next(iter(self.failures)))
