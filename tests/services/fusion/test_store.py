"""The durable fused store: append, range, restart recovery, torn WAL, bad files."""

from __future__ import annotations

import subprocess
import sys

import pytest

from services.fusion.align import FusionConfig, FusionEngine
from services.fusion.store import FusedStore, StoreError
from tests.nav_helpers import DATUM, T0_NS, UAS, make_batch, make_fix


def fused(n: int, first_seq: int = 0) -> list:
    engine = FusionEngine(FusionConfig(uas_id=UAS), DATUM, next_seq=first_seq)
    engine.on_fix(make_fix(T0_NS, (0.0, 0.0, 10.0)))
    engine.on_fix(make_fix(T0_NS + 10**10, (10.0, 0.0, 10.0)))
    return [engine.on_batch(make_batch(T0_NS + k * 10_000_000, seq=k)) for k in range(n)]


def test_append_range_and_reopen(tmp_path) -> None:
    path = tmp_path / "fused.db"
    ms = fused(50)
    with FusedStore(path) as store:
        assert store.last_seq is None
        for m in ms:
            store.append(m)
        assert store.range(10, 13) == ms[10:13]
    with FusedStore(path) as store:
        assert store.last_seq == 49 and store.first_seq() == 0
        assert store.range(0, 1000) == ms
        assert store.range(60, 70) == []


def test_append_only(tmp_path) -> None:
    with FusedStore(tmp_path / "f.db") as store:
        ms = fused(3)
        store.append(ms[1])
        with pytest.raises(StoreError, match="not after the last seq 1"):
            store.append(ms[0])
        assert store.counters["rejected_out_of_order"] == 1


def test_range_is_bounded(tmp_path) -> None:
    with FusedStore(tmp_path / "f.db", max_rows=5) as store:
        for m in fused(20):
            store.append(m)
        assert [m.seq for m in store.range(0, 20)] == [0, 1, 2, 3, 4]


_CRASH = """
import os, sys
sys.path.insert(0, {root!r})
from services.fusion.store import FusedStore
from tests.services.fusion.test_store import fused
store = FusedStore({path!r})
for m in fused(30):
    store.append(m)
os._exit(0)  # no close: the WAL is left un-checkpointed, as after a crash
"""


def test_crash_and_torn_wal_are_recovered(tmp_path) -> None:
    import os

    root = os.getcwd()
    path = tmp_path / "fused.db"
    subprocess.run(
        [sys.executable, "-c", _CRASH.format(root=root, path=str(path))], check=True, cwd=root
    )
    wal = path.with_name("fused.db-wal")
    assert wal.stat().st_size > 0
    with open(wal, "r+b") as f:  # tear the last frame
        f.truncate(wal.stat().st_size - 100)
    with FusedStore(path) as store:
        assert store.last_seq == 28  # the torn last commit is rolled back, the rest is intact
        assert [m.seq for m in store.range(0, 100)] == list(range(29))
        store.append(fused(30)[29])
        assert store.last_seq == 29


def test_not_a_database_is_a_clear_error(tmp_path) -> None:
    path = tmp_path / "junk.db"
    path.write_bytes(b"this is not sqlite" * 100)
    with pytest.raises(StoreError, match=r"junk\.db"):
        FusedStore(path)


def test_corrupt_row_is_skipped_and_counted(tmp_path) -> None:
    with FusedStore(tmp_path / "f.db") as store:
        for m in fused(3):
            store.append(m)
        store._db.execute("UPDATE fused SET payload = x'c1c1' WHERE seq = 1")
        assert [m.seq for m in store.range(0, 3)] == [0, 2]
        assert store.counters["corrupt_rows"] == 1 and store.last_corrupt_seq == 1
