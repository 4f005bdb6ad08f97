"""Operators of the ground station and their password hashes (`radswarm operator add`).

The file (`operators.json`, mode 0600) holds per operator a role and an scrypt hash — never
the password. scrypt is the memory-hard KDF in Python's standard library (OpenSSL's), RFC 7914;
the parameters follow OWASP's password-storage guidance (N=2^15, r=8, p=3: 32 MiB, about as
costly as its N=2^17, p=1 row) and are stored with each hash, so they can be raised later
without invalidating existing operators.
"""

from __future__ import annotations

import base64
import hashlib
import hmac
import json
import os
import re
import secrets
from dataclasses import dataclass
from pathlib import Path
from typing import Literal, get_args

Role = Literal["viewer", "operator"]
ROLES: tuple[str, ...] = get_args(Role)
SCRYPT_N = 2**15
SCRYPT_R = 8
SCRYPT_P = 3
SALT_BYTES = 16
KEY_BYTES = 32
MIN_PASSWORD_CHARS = 8
MAX_PASSWORD_CHARS = 1024
"""scrypt reads the whole password: an unbounded one from a login form costs unbounded time."""
NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.\-]{0,63}")
_MAXMEM = 256 * 1024 * 1024


class OperatorError(ValueError):
    """A bad operators file, name, role or password (the message names what and where)."""


def hash_password(password: str, *, n: int = SCRYPT_N, r: int = SCRYPT_R, p: int = SCRYPT_P) -> str:
    """`scrypt$N$r$p$salt$key` (base64) of `password` with a fresh random salt."""
    _check_password(password)
    salt = secrets.token_bytes(SALT_BYTES)
    key = _scrypt(password, salt, n, r, p)
    return "$".join(("scrypt", str(n), str(r), str(p), _b64(salt), _b64(key)))


def verify_password(password: str, encoded: str) -> bool:
    """True when `password` matches `encoded` (constant-time comparison of the keys)."""
    if not 0 < len(password) <= MAX_PASSWORD_CHARS:
        return False
    parts = encoded.split("$")
    if len(parts) != 6 or parts[0] != "scrypt":
        raise OperatorError(f"not an scrypt hash: {encoded[:16]!r}…")
    try:
        n, r, p = (int(v) for v in parts[1:4])
        salt = base64.b64decode(parts[4], validate=True)
        key = base64.b64decode(parts[5], validate=True)
    except ValueError as error:
        raise OperatorError(f"malformed scrypt hash: {error}") from error
    return hmac.compare_digest(_scrypt(password, salt, n, r, p, len(key)), key)


def _scrypt(password: str, salt: bytes, n: int, r: int, p: int, length: int = KEY_BYTES) -> bytes:
    return hashlib.scrypt(password.encode(), salt=salt, n=n, r=r, p=p, maxmem=_MAXMEM, dklen=length)


def _b64(data: bytes) -> str:
    return base64.b64encode(data).decode()


def _check_password(password: str) -> None:
    if len(password) < MIN_PASSWORD_CHARS:
        raise OperatorError(f"a password needs at least {MIN_PASSWORD_CHARS} characters")
    if len(password) > MAX_PASSWORD_CHARS:
        raise OperatorError(f"a password has at most {MAX_PASSWORD_CHARS} characters")


def check_name(name: str) -> str:
    """An operator name: letters, digits, `_`, `.`, `-`, at most 64, starting alphanumeric."""
    if NAME.fullmatch(name) is None:
        raise OperatorError(
            f"operator name {name!r}: letters, digits, '_', '.', '-' (at most 64, "
            "starting with a letter or digit)"
        )
    return name


@dataclass(frozen=True)
class Operator:
    name: str
    role: Role
    password_hash: str


class OperatorStore:
    """The operators file: `{"operators": {NAME: {"role", "password_hash"}}}`."""

    def __init__(self, operators: dict[str, Operator] | None = None) -> None:
        self.operators: dict[str, Operator] = dict(operators or {})

    @classmethod
    def load(cls, path: Path) -> OperatorStore:
        """Read and validate the file; every error names the file and the entry."""
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
        except OSError as error:
            raise OperatorError(f"{path}: {error.strerror or error}") from error
        except json.JSONDecodeError as error:
            raise OperatorError(f"{path}: not JSON: {error}") from error
        entries = data.get("operators") if isinstance(data, dict) else None
        if not isinstance(entries, dict):
            raise OperatorError(f'{path}: expected {{"operators": {{NAME: {{...}}}}}}')
        store = cls()
        for name, entry in entries.items():
            where = f"{path}: operator {name!r}"
            if not isinstance(entry, dict):
                raise OperatorError(f"{where}: expected an object")
            role, encoded = entry.get("role"), entry.get("password_hash")
            if role not in ROLES:
                raise OperatorError(f"{where}: role must be one of {', '.join(ROLES)}")
            if not isinstance(encoded, str) or not encoded.startswith("scrypt$"):
                raise OperatorError(f"{where}: password_hash must be an scrypt hash")
            try:
                check_name(name)
            except OperatorError as error:
                raise OperatorError(f"{path}: {error}") from None
            store.operators[name] = Operator(name, role, encoded)
        return store

    def save(self, path: Path) -> None:
        """Write atomically with mode 0600 (the hashes are not for other users to attack)."""
        data = {
            "operators": {
                o.name: {"role": o.role, "password_hash": o.password_hash}
                for o in sorted(self.operators.values(), key=lambda o: o.name)
            }
        }
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(path.name + ".tmp")
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
        with os.fdopen(fd, "w", encoding="utf-8") as handle:
            json.dump(data, handle, indent=1)
            handle.write("\n")
        tmp.replace(path)

    def add(self, name: str, role: str, password: str, *, replace: bool = False) -> Operator:
        check_name(name)
        if role not in ROLES:
            raise OperatorError(f"role must be one of {', '.join(ROLES)}, got {role!r}")
        if name in self.operators and not replace:
            raise OperatorError(f"operator {name!r} exists (use --replace to change it)")
        operator = Operator(name, role, hash_password(password))  # type: ignore[arg-type]
        self.operators[name] = operator
        return operator

    def remove(self, name: str) -> None:
        if self.operators.pop(name, None) is None:
            raise OperatorError(f"no operator {name!r}")

    def authenticate(self, name: str, password: str) -> Operator | None:
        """The operator if the password is right; None otherwise.

        An unknown name costs a hash as well, so the time taken does not tell which names exist.
        """
        operator = self.operators.get(name)
        if operator is None:
            verify_password(password, _DUMMY_HASH)
            return None
        return operator if verify_password(password, operator.password_hash) else None


_DUMMY_PARAMS = f"scrypt${SCRYPT_N}${SCRYPT_R}${SCRYPT_P}"
_DUMMY_HASH = f"{_DUMMY_PARAMS}${_b64(bytes(SALT_BYTES))}${_b64(bytes(KEY_BYTES))}"
