"""The agent's replay gate on disk: the last swarm-command seq accepted per brain, kept across
restarts, so a command recorded before a restart cannot be replayed after it.

One small JSON file in the agent's state directory (`agent-{uas}-replay.json`), written
atomically (a temporary file in the same directory, fsync, rename: a crash leaves the old file
or the new one, never half of one) and at most once per `min_interval_s` while commands flow
(10 Hz of fsyncs would wear a flight computer's flash for nothing), plus once at shutdown.
The seqs accepted since the last write are covered on restart by the planner's floor (no
command issued before the agent started is accepted: `SetpointPlanner.restore`).

A file that cannot be read or does not validate is an error naming the file; the agent logs and
counts it and starts with the floor alone (it never crashes on its own state).
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Annotated, Literal

import msgspec
from msgspec import Meta

from shared.messages import Id, Seq, TimeNs

MAX_FILE_BYTES = 65536


class ReplayStateError(ValueError):
    """The replay file cannot be read or is not a replay state; the message names the file."""


class ReplayState(msgspec.Struct, forbid_unknown_fields=True, frozen=True):
    """What is persisted: per brain its last accepted seq, and the newest accepted `t_ns`."""

    version: Literal[1] = 1
    last_seqs: Annotated[dict[Id, Seq], Meta(max_length=64)] = msgspec.field(default_factory=dict)
    last_t_ns: TimeNs = 0


def replay_path(state_dir: str | Path, uas: str) -> Path:
    """Where the agent of `uas` keeps its replay state."""
    return Path(state_dir) / f"agent-{uas}-replay.json"


def load_state(path: Path) -> ReplayState | None:
    """The persisted state, or None when there is none yet (first start)."""
    try:
        with path.open("rb") as handle:
            data = handle.read(MAX_FILE_BYTES + 1)
    except FileNotFoundError:
        return None
    except OSError as error:
        raise ReplayStateError(f"{path}: cannot read: {error.strerror}") from error
    if len(data) > MAX_FILE_BYTES:
        raise ReplayStateError(f"{path}: larger than {MAX_FILE_BYTES} bytes")
    try:
        return msgspec.json.decode(data, type=ReplayState)
    except msgspec.DecodeError as error:
        raise ReplayStateError(f"{path}: {error}") from error


class ReplayFile:
    """Writes the state atomically, at a bounded rate (`min_interval_s`, monotonic seconds in)."""

    def __init__(self, path: Path, min_interval_s: float = 1.0) -> None:
        self.path = path
        self.min_interval_s = min_interval_s
        self.writes = 0
        self._last_write_s: float | None = None
        self._written: ReplayState | None = None

    def save_if_due(self, state: ReplayState, now_s: float) -> bool:
        """Write `state` if it changed and the last write is `min_interval_s` old."""
        if state == self._written:
            return False
        if self._last_write_s is not None and now_s - self._last_write_s < self.min_interval_s:
            return False
        self.save(state)
        self._last_write_s = now_s
        return True

    def save(self, state: ReplayState) -> None:
        """Write `state` now (temp file, fsync, rename); raises OSError."""
        if state == self._written:
            return
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=self.path.parent, prefix=f".{self.path.name}.")
        try:
            with os.fdopen(fd, "wb") as handle:
                handle.write(msgspec.json.encode(state))
                handle.flush()
                os.fsync(handle.fileno())
            os.replace(tmp, self.path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
        self._written = state
        self.writes += 1
