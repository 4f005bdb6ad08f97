"""The drone's durable, append-only store of fused measurements: sqlite3 in WAL mode.

Why sqlite3 rather than a hand-made length-prefixed log: it is in the standard library, its WAL
commit is atomic (a torn last write is rolled back by sqlite's own recovery, not by our parser),
the `seq` primary key is a B-tree so a seq-range query for the history queryable is a single
index scan, and an operator can open the file with the `sqlite3` shell. The payload column holds
the exact msgpack bytes of the wire message, so what is served is what was fused.

Durability policy: `sync="normal"` (default) fsyncs at WAL checkpoints: an application crash
loses nothing committed, a power cut may lose the last commits but never corrupts the file.
`sync="full"` fsyncs every append (≈ one disk flush per measurement).
"""

from __future__ import annotations

import sqlite3
from pathlib import Path
from typing import Literal

import msgspec

from shared.messages import FusedMeasurement

_SCHEMA = """
CREATE TABLE IF NOT EXISTS fused (
    seq INTEGER PRIMARY KEY,
    t_ns INTEGER NOT NULL,
    sensor_id TEXT NOT NULL,
    payload BLOB NOT NULL
)
"""


class StoreError(RuntimeError):
    """The store file cannot be used (not a database, wrong schema, append out of order)."""


class FusedStore:
    """Append-only fused measurements keyed by `seq`; reopening recovers `last_seq`."""

    def __init__(
        self, path: str | Path, sync: Literal["normal", "full"] = "normal", max_rows: int = 10_000
    ) -> None:
        if sync not in ("normal", "full"):
            raise ValueError(f"store sync policy {sync!r}: use 'normal' or 'full'")
        self.path = Path(path)
        self.max_rows = max_rows
        self._encoder = msgspec.msgpack.Encoder()
        self._decoder = msgspec.msgpack.Decoder(FusedMeasurement)
        self.counters = {"appended": 0, "rejected_out_of_order": 0, "corrupt_rows": 0}
        try:
            self._db = sqlite3.connect(self.path, isolation_level=None, check_same_thread=False)
            self._db.execute("PRAGMA journal_mode=WAL")
            self._db.execute(f"PRAGMA synchronous={sync.upper()}")
            self._db.execute(_SCHEMA)
            row = self._db.execute("SELECT max(seq) FROM fused").fetchone()
        except sqlite3.DatabaseError as exc:
            raise StoreError(f"fused store {self.path}: {exc}") from exc
        self.last_seq: int | None = row[0]
        self.last_corrupt_seq: int | None = None

    def append(self, m: FusedMeasurement) -> None:
        """Commit one measurement; its seq must be above every stored seq (append-only)."""
        if self.last_seq is not None and m.seq <= self.last_seq:
            self.counters["rejected_out_of_order"] += 1
            raise StoreError(
                f"fused store {self.path}: seq {m.seq} is not after the last seq {self.last_seq}"
            )
        self._db.execute(
            "INSERT INTO fused (seq, t_ns, sensor_id, payload) VALUES (?, ?, ?, ?)",
            (m.seq, m.t_ns, m.sensor_id, self._encoder.encode(m)),
        )
        self.last_seq = m.seq
        self.counters["appended"] += 1

    def range(self, seq_lo: int, seq_hi: int) -> list[FusedMeasurement]:
        """Measurements with seq_lo <= seq < seq_hi, in seq order, at most `max_rows`.

        A row that no longer decodes (disk corruption) is skipped and counted in
        `counters["corrupt_rows"]`, so one bad sector does not make the history unservable.
        """
        rows = self._db.execute(
            "SELECT seq, payload FROM fused WHERE seq >= ? AND seq < ? ORDER BY seq LIMIT ?",
            (seq_lo, seq_hi, self.max_rows),
        ).fetchall()
        out: list[FusedMeasurement] = []
        for seq, payload in rows:
            try:
                out.append(self._decoder.decode(payload))
            except msgspec.DecodeError:
                self.counters["corrupt_rows"] += 1
                self.last_corrupt_seq = seq
        return out

    def first_seq(self) -> int | None:
        """The oldest stored seq (None when empty)."""
        return self._db.execute("SELECT min(seq) FROM fused").fetchone()[0]

    def close(self) -> None:
        """Checkpoint the WAL into the main file and close."""
        self._db.close()

    def __enter__(self) -> FusedStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
