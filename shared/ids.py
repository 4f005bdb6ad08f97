"""Fleet, UAS and sensor identifiers: the one rule for what may appear inside a key chunk.

An id becomes one chunk of a Zenoh key expression. Characters that mean something to Zenoh
(`/` separates chunks, `*` and `**` are wildcards, `$*` is a sub-chunk wildcard, `#` and `?`
start fragments and selectors, a leading `@` makes a verbatim chunk) would let an id match
more than itself. So ids use a small whitelist: ASCII letters, digits, `_`, `-` and `.`, starting
with a letter or digit, at most 64 characters.
"""

from __future__ import annotations

import re

ID_MAX_LENGTH = 64
ID_PATTERN = r"^[A-Za-z0-9][A-Za-z0-9_.\-]{0,63}(?![\s\S])"
"""The id rule as one regex, for msgspec `Meta` and the JSON Schema. It ends with "no character
follows" rather than `$`, because Python's `$` also matches before a trailing newline
(`"u1\\n"` would pass); the lookahead means end of string in Python and ECMA-262 alike."""
_ID_RE = re.compile(ID_PATTERN)


class InvalidIdError(ValueError):
    """An id that cannot be a single, literal key chunk."""


def validate_id(value: str, what: str = "id") -> str:
    """Return `value` if it is a valid id, else raise `InvalidIdError` saying why."""
    if not isinstance(value, str):
        raise InvalidIdError(f"{what} must be a string, got {type(value).__name__}")
    if not value:
        raise InvalidIdError(f"{what} must not be empty")
    if len(value) > ID_MAX_LENGTH:
        raise InvalidIdError(f"{what} {value[:16]!r}… is {len(value)} characters (max 64)")
    if not _ID_RE.match(value):
        bad = sorted({c for c in value if not re.match(r"[A-Za-z0-9_.\-]", c)})
        reason = (
            f"characters {''.join(bad)!r} are not allowed"
            if bad
            else "must start with a letter or digit"
        )
        raise InvalidIdError(f"{what} {value!r}: {reason} (use letters, digits, '_', '-', '.')")
    return value


def sensor_id(kind: str, serial: str) -> str:
    """The sensor id `{kind}-{serial}`, with the serial reduced to id characters.

    Device serials come from hardware and may contain spaces or other characters; they are
    mapped to `_` so the same unit always gets the same id.
    """
    cleaned = re.sub(r"[^A-Za-z0-9_.\-]", "_", serial.strip()) or "unknown"
    return validate_id(f"{kind}-{cleaned}"[:ID_MAX_LENGTH], "sensor id")
