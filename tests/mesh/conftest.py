"""Hermetic mesh fixtures: a Python router on a free loopback port per test, peer processes."""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest
import zenoh

from shared.mesh.profiles import router_locators, test_router_config

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture
def router() -> Iterator[str]:
    """A router in this process on 127.0.0.1:<free port>; yields its endpoint."""
    session = zenoh.open(test_router_config())
    try:
        yield router_locators(session)[0]
    finally:
        session.close()


def spawn_peer(*args: str) -> subprocess.Popen[str]:
    """Start `tests/mesh/peer.py` in its own process (never fork after opening a session)."""
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    return subprocess.Popen(
        [sys.executable, "-m", "tests.mesh.peer", *args],
        cwd=REPO,
        env=env,
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def wait_for_line(process: subprocess.Popen[str], expected: str) -> None:
    """Block until the peer prints `expected` (or fail with its stderr)."""
    assert process.stdout is not None
    for line in process.stdout:
        if line.strip() == expected:
            return
    raise AssertionError(f"peer exited before {expected!r}: {process.stderr.read()}")
