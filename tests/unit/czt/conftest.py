"""Fixtures for the CZT tests: short private directories (AF_UNIX paths are ≤ 107 bytes)."""

from __future__ import annotations

import tempfile
from collections.abc import Iterator
from pathlib import Path

import pytest


@pytest.fixture
def short_dir() -> Iterator[Path]:
    """A fresh directory under /tmp with a short path, removed afterwards."""
    with tempfile.TemporaryDirectory(prefix="czt-") as d:
        yield Path(d)
