"""The console's access rules, pure: the password KDF, the operators file, sessions and their
expiry, CSRF tokens, one-time login tokens, the failed-login limiter."""

from __future__ import annotations

import base64
import json
import stat
from pathlib import Path

import pytest

from services.ground_station.console.operators import (
    OperatorError,
    OperatorStore,
    hash_password,
    verify_password,
)
from services.ground_station.console.sessions import (
    FAILURES_ALLOWED,
    LoginLimiter,
    SessionStore,
    csrf_ok,
)

S = 1_000_000_000
T0 = 1_700_000_000 * S

# RFC 7914 §12, the third scrypt test vector: P="pleaseletmein", S="SodiumChloride",
# N=16384, r=8, p=1, dkLen=64 — an independent check that the stored hash is standard scrypt.
RFC_KEY = bytes.fromhex(
    "7023bdcb3afd7348461c06cd81fd38ebfda8fbba904f8e3ea9b543f6545da1f2"
    "d5432955613f0fcf62d49705242a9af9e61e85dc0d651e40dfcf017b45575887"
)


def test_rfc7914_vector_verifies_through_the_stored_format() -> None:
    salt = base64.b64encode(b"SodiumChloride").decode()
    encoded = f"scrypt$16384$8$1${salt}${base64.b64encode(RFC_KEY).decode()}"
    assert verify_password("pleaseletmein", encoded)
    assert not verify_password("pleaseletmeim", encoded)


def test_hash_is_salted_parametrised_and_never_the_password() -> None:
    first, second = hash_password("correct horse"), hash_password("correct horse")
    assert first != second  # fresh salt each time
    assert "correct horse" not in first
    kind, n, r, p, salt, key = first.split("$")
    assert (kind, int(n), int(r), int(p)) == ("scrypt", 2**15, 8, 3)
    assert len(base64.b64decode(salt)) == 16 and len(base64.b64decode(key)) == 32
    assert verify_password("correct horse", first) and not verify_password("correct hors", first)


def test_short_and_huge_passwords_are_refused() -> None:
    with pytest.raises(OperatorError, match="at least 8"):
        hash_password("short")
    assert not verify_password("x" * 5000, hash_password("long enough"))


def test_operators_file_round_trip_is_private_and_validated(tmp_path: Path) -> None:
    path = tmp_path / "etc" / "operators.json"
    store = OperatorStore()
    store.add("alice", "operator", "alice-password")
    store.add("victor", "viewer", "victor-password")
    store.save(path)
    assert stat.S_IMODE(path.stat().st_mode) == 0o600
    assert "alice-password" not in path.read_text()
    loaded = OperatorStore.load(path)
    assert loaded.authenticate("alice", "alice-password").role == "operator"  # type: ignore[union-attr]
    assert loaded.authenticate("victor", "victor-password").role == "viewer"  # type: ignore[union-attr]
    assert loaded.authenticate("alice", "wrong-password") is None
    assert loaded.authenticate("mallory", "alice-password") is None
    with pytest.raises(OperatorError, match="exists"):
        loaded.add("alice", "viewer", "another-password")
    data = json.loads(path.read_text())
    data["operators"]["alice"]["role"] = "admin"
    path.write_text(json.dumps(data))
    with pytest.raises(OperatorError, match="operator 'alice': role must be one of"):
        OperatorStore.load(path)
    path.write_text("{not json")
    with pytest.raises(OperatorError, match="not JSON"):
        OperatorStore.load(path)
    with pytest.raises(OperatorError, match="operator name"):
        OperatorStore().add("../root", "operator", "password123")


def test_sessions_expire_when_idle_and_absolutely() -> None:
    store = SessionStore(idle_s=60, absolute_s=300)
    session = store.create("alice", "operator", T0)
    assert store.get(session.session_id, T0 + 59 * S) is session
    assert store.get(session.session_id, T0 + 118 * S) is session  # each request restarts idle
    assert store.get(session.session_id, T0 + 179 * S) is None  # 61 s idle
    kept = store.create("alice", "operator", T0)
    for t in range(50, 300, 50):
        assert store.get(kept.session_id, T0 + t * S) is kept
    assert store.get(kept.session_id, T0 + 300 * S) is None  # absolute limit, though active
    assert store.get("forged", T0) is None and store.get(None, T0) is None


def test_csrf_token_is_per_session_and_required() -> None:
    store = SessionStore()
    a, b = store.create("alice", "operator", T0), store.create("bob", "operator", T0)
    assert a.csrf_token != b.csrf_token and a.csrf_token != a.session_id
    assert csrf_ok(a, a.csrf_token)
    assert not csrf_ok(a, b.csrf_token) and not csrf_ok(a, None) and not csrf_ok(a, "")


def test_viewer_cannot_command() -> None:
    store = SessionStore()
    assert not store.create("victor", "viewer", T0).can_command()
    assert store.create("alice", "operator", T0).can_command()


def test_one_time_token_logs_in_once() -> None:
    store = SessionStore()
    token = store.issue_one_time("demo", "operator", T0)
    session = store.redeem(token, T0 + S)
    assert session is not None and session.operator == "demo" and session.can_command()
    assert store.redeem(token, T0 + 2 * S) is None  # spent
    assert store.redeem("guess", T0) is None
    late = store.issue_one_time("demo", "operator", T0)
    assert store.redeem(late, T0 + 25 * 3600 * S) is None  # expired unused


def test_failed_logins_lock_out_then_release() -> None:
    limiter = LoginLimiter(allowed=FAILURES_ALLOWED, window_s=300, lockout_s=60)
    keys = ("addr:10.0.0.9", "name:alice")
    for k in range(FAILURES_ALLOWED - 1):
        limiter.failed(keys, T0 + k * S)
        assert limiter.retry_after_s(keys, T0 + k * S) == 0.0
    limiter.failed(keys, T0 + 10 * S)
    assert limiter.retry_after_s(keys, T0 + 10 * S) == pytest.approx(60.0)
    # the name is locked from any address, the address for any name
    assert limiter.retry_after_s(("addr:10.0.0.7", "name:alice"), T0 + 11 * S) > 0
    assert limiter.retry_after_s(("addr:10.0.0.9", "name:bob"), T0 + 11 * S) > 0
    assert limiter.retry_after_s(keys, T0 + 70 * S) == 0.0
    # failures spread beyond the window do not add up
    spread = LoginLimiter(allowed=3, window_s=10, lockout_s=60)
    for k in range(6):
        spread.failed(("addr:x",), T0 + k * 20 * S)
    assert spread.retry_after_s(("addr:x",), T0 + 100 * S) == 0.0
